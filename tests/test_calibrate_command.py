"""``tableclean calibrate``: the simulated run, a run on an image, and bad input with no file written."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from tableclean.cli import main
from tableclean.robots import ICubArmModel
from tableclean.sim import CalibrationWorld, KinematicErrors
from tableclean.vision import TableCalibration, TableMarkers


def test_calibrate_left_arm_prints_errors_and_writes_the_files(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "tableclean", "calibrate", "--arm", "left", "--table-height", "-0.10"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr
    match = re.search(r"marker error: (\d+\.\d) px -> (\d+\.\d) px", run.stdout)
    assert match, run.stdout
    before, after = float(match.group(1)), float(match.group(2))
    assert before > 3.0 and after < 1.0
    calibration = TableCalibration.load(tmp_path / "out" / "calibration_left.json")
    assert calibration.arm == "left" and calibration.table_height == -0.10
    assert (tmp_path / "out" / "calibration_left.png").stat().st_size > 10_000


def test_calibrate_json_report_and_custom_paths(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cal.json"
    args = ["calibrate", "--arm", "right", "--table-height", "-0.05", "--views", "2", "--check", "3"]
    assert main([*args, "--out", str(out), "--png", str(tmp_path / "fig.png"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["views"] == 2 and report["error_after_px"] < 1.0 < 3.0 < report["error_before_px"]
    assert report["other_postures_error_px"][1] < 1.5
    assert out.exists() and (tmp_path / "fig.png").exists()


def render_marked_table(tmp_path: Path, markers: TableMarkers | None = None) -> tuple[Path, Path]:
    """A robot image of the marked table (error-free) and the marker positions file."""
    robot = ICubArmModel("right")
    world = CalibrationWorld(robot, -0.10, errors=KinematicErrors.none(), markers=markers)
    image = tmp_path / "table.png"
    cv2.imwrite(str(image), cv2.cvtColor(world.capture(robot.neutral()), cv2.COLOR_RGB2BGR))
    positions = tmp_path / "markers.json"
    centres = np.column_stack([world.markers.centres, np.full(len(world.markers), -0.10)])
    positions.write_text(json.dumps({"ids": list(world.markers.ids), "positions_m": centres.tolist()}))
    return image, positions


def test_calibrate_from_an_image_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    image, positions = render_marked_table(tmp_path)
    q = ",".join(str(v) for v in np.rad2deg(ICubArmModel("right").neutral()))
    out = tmp_path / "c.json"
    code = main(
        ["calibrate", "--image", str(image), "--q", q, "--markers", str(positions), "--out", str(out)]
    )
    assert code == 0
    printed = re.search(r"marker error: ([0-9.]+) px -> ([0-9.]+) px", capsys.readouterr().out)
    assert printed is not None
    calibration = TableCalibration.load(out)
    # the scene has no kinematic errors: G stays near the identity and the markers land on their pixels
    assert float(printed.group(2)) < 1.0 and calibration.mean_error_after < 1.0
    assert float(printed.group(1)) == pytest.approx(calibration.mean_error_before, abs=0.05)


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("three markers", "found 3 of the measured markers"),
        ("collinear", "collinear"),
        ("wrong size", "320 x 240"),
        ("not an image", "cannot read the image"),
        ("table not in view", "covers 0.0 %"),
    ],
)
def test_bad_input_is_a_clear_error_and_writes_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, match: str
) -> None:
    markers = None
    if case == "three markers":
        markers = TableMarkers((0, 1, 2), np.array([[-0.4, 0.05], [-0.4, 0.2], [-0.25, 0.1]]))
    if case == "collinear":
        markers = TableMarkers(
            (0, 1, 2, 3), np.array([[-0.44, 0.06], [-0.38, 0.10], [-0.32, 0.14], [-0.26, 0.18]])
        )
    image, positions = render_marked_table(tmp_path, markers)
    if case == "wrong size":
        cv2.imwrite(str(image), np.zeros((480, 640, 3), np.uint8))
    if case == "not an image":
        image.write_text("not a png")
    args = [
        "calibrate",
        "--image",
        str(image),
        "--markers",
        str(positions),
        "--out",
        str(tmp_path / "o" / "c.json"),
    ]
    if case == "table not in view":
        args += ["--head", "neck_pitch=30,eyes_tilt=15"]  # looking up
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("tableclean calibrate: error:") and re.search(match, err), err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args", [["--views", "0"], ["--check", "-1"], ["--arm", "middle"]])
def test_bad_options_are_rejected_by_the_parser(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", *args, "--out", str(tmp_path / "c.json")])
    assert exc.value.code == 2 and f"argument {args[0]}:" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()


def test_unknown_head_joint_is_a_clear_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["calibrate", "--head", "neck_twist=3", "--out", str(tmp_path / "c.json")]) == 2
    assert "neck_twist" in capsys.readouterr().err and not (tmp_path / "c.json").exists()
