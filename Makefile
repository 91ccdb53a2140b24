# The two commands of the README: `make demo` and `make test`.
# Both create .venv on first use and reuse it afterwards; the packages are
# reinstalled into it only when pyproject.toml changes.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.tableclean-installed
PKG_DIRS := tableclean robots vision learning control sim
LINT_DIRS := $(PKG_DIRS) examples benchmarks tests

.PHONY: demo test bench lint typecheck pytest venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=24"
	# The CPU wheel of torch 2.13.0 lies on these machines; install it first so
	# that the package's torch range is already met and nothing else is pulled.
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(VENV)/bin/tableclean demo

test: lint typecheck pytest

# every benchmarks/bench_*.py, one after the other, into benchmarks/RESULTS.md
bench: $(STAMP)
	$(PY) benchmarks/collect_results.py

lint: $(STAMP)
	$(VENV)/bin/ruff check $(LINT_DIRS)
	$(VENV)/bin/ruff format --check $(LINT_DIRS)

# mypy cannot follow setuptools' editable import hook, so it checks a link
# tree that mirrors the installed layout (robots/ -> tableclean/robots, ...).
typecheck: $(STAMP)
	rm -rf build/typecheck
	mkdir -p build/typecheck/tableclean
	for f in tableclean/*; do ln -s "$(CURDIR)/$$f" build/typecheck/tableclean/; done
	for p in robots vision learning control sim; do ln -s "$(CURDIR)/$$p" "build/typecheck/tableclean/$$p"; done
	$(VENV)/bin/mypy

pytest: $(STAMP)
	# one BLAS thread per process: the tests (and workers) already use both cores
	OPENBLAS_NUM_THREADS=1 $(VENV)/bin/pytest

clean:
	rm -rf build $(VENV) *.egg-info .mypy_cache .pytest_cache .ruff_cache
