"""Run every ``benchmarks/bench_*.py`` and write one markdown table of their figures: ``make bench``.

Each benchmark prints one flat JSON object as its last line of output. This script runs
them one after the other (each in its own process, one OpenBLAS thread, as the tests
run), and writes ``benchmarks/RESULTS.md``: the machine's description, then one table
with every figure of every benchmark, its ratios against peer libraries (keys with
``speedup`` or ``ratio``) marked. A benchmark that fails is listed with its
error and the others still run; the exit status is then 1.

    python benchmarks/collect_results.py                  # all, into benchmarks/RESULTS.md
    python benchmarks/collect_results.py --only bench_vision --out /tmp/r.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Keys whose values are ratios against a peer run in the same process.
RATIO_MARKERS = ("speedup", "ratio")


@dataclass(frozen=True)
class BenchResult:
    """One benchmark's output: its figures, or the error that stopped it."""

    name: str
    figures: dict[str, object]
    seconds: float
    error: str = ""


def machine_description() -> list[str]:
    """Lines that say what machine the figures come from."""
    cpu = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    memory = ""
    meminfo = Path("/proc/meminfo")
    if meminfo.is_file():
        total_kb = int(meminfo.read_text().split()[1])
        memory = f", {total_kb / 2**20:.1f} GiB RAM"
    try:
        import torch

        torch_version = str(torch.__version__)
    except ImportError:  # the benchmarks need it, but the description should not
        torch_version = "not installed"
    return [
        f"- CPU: {cpu}, {os.cpu_count()} logical cores{memory}",
        f"- OS: {platform.platform()}",
        f"- Python {platform.python_version()}, torch {torch_version}",
        f"- run: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
    ]


def run_benchmark(script: Path, timeout: float) -> BenchResult:
    """Run one benchmark script and parse the JSON object on its last output line."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    start = time.perf_counter()
    try:
        done = subprocess.run(
            [sys.executable, str(script)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return BenchResult(script.stem, {}, time.perf_counter() - start, f"timed out after {timeout:.0f} s")
    seconds = time.perf_counter() - start
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    if done.returncode != 0 or not lines:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return BenchResult(script.stem, {}, seconds, f"exit status {done.returncode}: {tail}")
    try:
        figures = json.loads(lines[-1])
    except json.JSONDecodeError as exc:
        return BenchResult(script.stem, {}, seconds, f"last line is not JSON ({exc})")
    if not isinstance(figures, dict):
        return BenchResult(script.stem, {}, seconds, "the JSON is not an object")
    return BenchResult(script.stem, figures, seconds)


def _value(value: object) -> str:
    """A figure as the table shows it: 4 significant digits, whole numbers from 1e3 to 1e6."""
    if isinstance(value, float):
        if 1e3 <= abs(value) < 1e6:
            return f"{value:.0f}"  # 58990, not 5.899e+04
        return f"{value:.4g}"
    return json.dumps(value) if isinstance(value, list | dict) else str(value)


def markdown(results: list[BenchResult]) -> str:
    """The RESULTS.md text."""
    lines = ["# Benchmark results", "", "Made by `make bench` (`benchmarks/collect_results.py`).", ""]
    lines += [*machine_description(), ""]
    lines += [
        "Ratios (bold) compare against a peer library or a second method timed in the same run,",
        "so they hold better than the absolute times on a shared machine.",
        "",
        "| benchmark | figure | value |",
        "|---|---|---|",
    ]
    for result in results:
        if result.error:
            lines.append(f"| {result.name} | error | {result.error} |")
            continue
        for key, value in result.figures.items():
            ratio = any(marker in key for marker in RATIO_MARKERS)
            text = _value(value)
            lines.append(f"| {result.name} | {'**' + key + '**' if ratio else key} | {text} |")
    lines += ["", "Run times: " + ", ".join(f"{r.name} {r.seconds:.0f} s" for r in results), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", type=Path, default=HERE, help="where the bench_*.py scripts are")
    parser.add_argument("--only", nargs="+", help="benchmark names to run (default all)")
    parser.add_argument("--out", type=Path, default=HERE / "RESULTS.md", help="markdown file to write")
    parser.add_argument("--timeout", type=float, default=1800.0, help="limit per benchmark [s]")
    args = parser.parse_args(argv)
    scripts = sorted(args.folder.glob("bench_*.py"))
    if args.only:
        scripts = [s for s in scripts if s.stem in args.only]
    if not scripts:
        parser.error(f"no bench_*.py scripts in {args.folder} match {args.only or 'any name'}")
    results = []
    for script in scripts:
        print(f"running {script.name} ...", flush=True)
        results.append(run_benchmark(script, args.timeout))
        print(f"  {results[-1].error or f'{len(results[-1].figures)} figures'} ({results[-1].seconds:.0f} s)")
    text = markdown(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    temporary = args.out.with_name(args.out.name + ".tmp")
    temporary.write_text(text)
    temporary.replace(args.out)  # atomic: a reader never sees half a table
    print(f"wrote {args.out}")
    return 1 if any(r.error for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
