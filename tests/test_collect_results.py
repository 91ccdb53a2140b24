"""``make bench``'s collector: runs each benchmark script and tabulates its JSON."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

COLLECTOR = Path(__file__).resolve().parents[1] / "benchmarks" / "collect_results.py"


def _bench(folder: Path, name: str, body: str) -> None:
    (folder / f"{name}.py").write_text(body)


def test_collector_tabulates_every_benchmark_and_marks_ratios(tmp_path: Path) -> None:
    _bench(
        tmp_path,
        "bench_fast",
        'import json\nprint("warming up")\nprint(json.dumps({"a_ms": 1.25, "a_speedup": 3.5}))\n',
    )
    _bench(tmp_path, "bench_other", 'import json\nprint(json.dumps({"b_count": 7}))\n')
    out = tmp_path / "RESULTS.md"
    done = subprocess.run(
        [sys.executable, str(COLLECTOR), "--folder", str(tmp_path), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    text = out.read_text()
    assert "| bench_fast | a_ms | 1.25 |" in text
    assert "| bench_fast | **a_speedup** | 3.5 |" in text
    assert "| bench_other | b_count | 7 |" in text
    assert "logical cores" in text  # the machine is described


def test_a_failing_benchmark_is_reported_and_fails_the_run(tmp_path: Path) -> None:
    _bench(tmp_path, "bench_broken", 'raise RuntimeError("no solver")\n')
    _bench(tmp_path, "bench_ok", 'import json\nprint(json.dumps({"x": 1}))\n')
    out = tmp_path / "RESULTS.md"
    done = subprocess.run(
        [sys.executable, str(COLLECTOR), "--folder", str(tmp_path), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 1
    text = out.read_text()
    assert "| bench_broken | error | exit status 1: RuntimeError: no solver |" in text
    assert "| bench_ok | x | 1 |" in text
