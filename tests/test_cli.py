"""The ``tableclean`` command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tableclean.cli import main


def test_demo_places_every_tool_on_its_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--json"]) == 0
    reports = json.loads(capsys.readouterr().out)
    assert [r["tool_frame"] for r in reports] == ["r_sponge", "l_sponge", "brush"]
    for report in reports:
        assert report["position_error_mm"] < 1.0
        assert report["tool_z_axis"][2] < -0.999  # palm-down / bristles-down
        assert report["tool_position_m"][2] == pytest.approx(report["target_m"][2], abs=1e-3)


def test_demo_prints_the_loaded_robots_and_the_sponge_pose() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "tableclean", "demo", "--arms", "left"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert "iCub left arm: 10 free joints" in run.stdout
    assert "l_sponge placed on the table at" in run.stdout
    assert "KUKA LWR4+: 7 free joints" in run.stdout


def test_unreachable_height_is_a_clear_error_not_a_traceback(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["demo", "--arms", "right", "--height", "5"]) == 2
    err = capsys.readouterr().err
    assert "did not reach" in err and "out of reach" in err


def test_unknown_arm_is_rejected_by_the_parser() -> None:
    with pytest.raises(SystemExit):
        main(["demo", "--arms", "middle"])
