"""Every example runs headless in its quick mode."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs_in_quick_mode(script: Path, tmp_path: Path) -> None:
    args = [sys.executable, str(script), "--quick"]
    if "--plot" in script.read_text():
        args += ["--plot", str(tmp_path / "figure.png")]
    run = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip()
    if "--plot" in args:
        assert (tmp_path / "figure.png").stat().st_size > 1000
