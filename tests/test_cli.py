"""The ``tableclean`` command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tableclean.cli import main


def test_demo_places_every_tool_on_its_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--placement-only", "--json"]) == 0
    reports = json.loads(capsys.readouterr().out)
    assert [r["tool_frame"] for r in reports] == ["r_sponge", "l_sponge", "brush"]
    for report in reports:
        assert report["position_error_mm"] < 1.0
        assert report["tool_z_axis"][2] < -0.999  # palm-down / bristles-down
        assert report["tool_position_m"][2] == pytest.approx(report["target_m"][2], abs=1e-3)


def test_demo_prints_the_placements() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "tableclean", "demo", "--placement-only"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert "iCub left arm: l_sponge placed at" in run.stdout
    assert "KUKA LWR4+: brush placed at" in run.stdout


def test_demo_writes_the_report_the_figures_and_the_replay(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["demo", "--reps", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| marker | iCub left arm |" in out and "| sweep | KUKA LWR4+ |" in out
    report = (tmp_path / "report.md").read_text()
    assert "![rep_1](marker/rep_1.png)" in report and "![sweep](sweep/sweep.png)" in report
    for name in ("marker/rep_1.png", "lentils/metrics.png", "sweep/sweep.png", "marker/scene.json"):
        assert (tmp_path / name).stat().st_size > 500, name
    html = (tmp_path / "replay.html").read_text()
    assert "<html" in html[:1000].lower() and "three" in html.lower()
    results = json.loads((tmp_path / "results.json").read_text())
    assert [c["task"] for c in results["cleaning"]] == ["marker", "lentils"]
    assert isinstance(results["sweep"]["success"], bool)


def test_unreachable_height_is_a_clear_error_not_a_traceback(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["demo", "--placement-only", "--height", "5"]) == 2
    err = capsys.readouterr().err
    assert "did not reach" in err and "out of reach" in err


def test_bad_repetition_count_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--reps", "0"]) == 2
    assert "--reps must be >= 1" in capsys.readouterr().err
