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
    assert results["sweep"]["success"] is True  # the demo's seeded sweep lands in the dustpan


def test_unreachable_height_is_a_clear_error_not_a_traceback(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["demo", "--placement-only", "--height", "5"]) == 2
    err = capsys.readouterr().err
    assert "--height: table height 5.0 m is outside what the iCub reaches" in err
    assert main(["demo", "--placement-only", "--height", "nan"]) == 2
    assert "--height: table height nan m" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate", "--q", "0,0,0"], "--q describes the views given with --image, and there is no"),
        (["calibrate", "--markers", "{folder}/m.json"], "--markers describes the views given with --image"),
        (["clean", "--view", "--port", "70000", "--out", "{folder}/o"], "must be an integer in [1, 65485]"),
        (["sweep", "--view", "--port", "0"], "--port must be an integer"),
        (["view", "--live", "--hold", "-1"], "--hold must be a number of seconds >= 0; got -1.0"),
        (["view", "--live", "--hold", "nan"], "--hold must be a number of seconds >= 0; got nan"),
        (["clean", "--scene", "{marker}", "--task", "lentils"], "--task: only sets the random scene"),
        (["clean", "--scene", "{marker}", "--table-height", "-0.15"], "--table-height: only sets"),
        (["sweep", "--scene", "{camera_under}"], "expected a camera at least 0.1 m above"),
        (["train", "--data", "{folder}/none.h5", "--out", "{folder}/o"], "none.h5: no such file"),
        (["sweep", "--checkpoint", "{folder}/text.pt"], "text.pt: not a checkpoint (not the zip archive"),
    ],
)  # fmt: skip
def test_options_that_cannot_work_are_refused_before_anything_is_written(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tableclean.cleaning_pipeline import random_table_scene
    from tableclean.sim.scene import save_scene, scene_to_json
    from tableclean.sim.scene_generators import random_sweep_scene

    inputs = tmp_path / "inputs"
    inputs.mkdir()
    save_scene(random_table_scene(0, "marker", "right", -0.10), inputs / "marker.json")
    under = json.loads(scene_to_json(random_sweep_scene(0)))
    under["camera"]["position"] = [0.55, 0.0, -1.0]  # under the table, looking up at it
    (inputs / "under.json").write_text(json.dumps(under))
    (inputs / "text.pt").write_text("hello\n")
    names = {
        "{folder}": str(inputs),
        "{marker}": str(inputs / "marker.json"),
        "{camera_under}": str(inputs / "under.json"),
    }
    before = sorted(p.name for p in inputs.iterdir())
    for key, value in names.items():
        argv = [a.replace(key, value) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tableclean {argv[0]}: error: ") and message in err, err
    assert sorted(p.name for p in inputs.iterdir()) == before


def test_a_negative_calibration_seed_is_an_option_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["calibrate", "--seed", "-1"])
    assert "--seed: expected an integer >= 0; got -1" in capsys.readouterr().err


def test_bad_repetition_count_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--reps", "0"]) == 2
    assert "--reps must be >= 1" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["clean", "--out", "{file}"], "--out {file} is a file; give a folder"),
        (["sweep", "--out", "{file}/sub"], "--out {file}/sub would be a folder under {file}, which is a"),
        (["clean", "--html", "{folder}"], "--html {folder} is a folder; give a file name"),
        (["view", "--html", "{file}/replay.html"], "--html {file}/replay.html: its folder {file} is a file"),
        (["demo", "--out", "{file}"], "--out {file} is a file"),
        (["experiment", "paper1", "--quick", "--out", "{file}"], "--out {file} is a file"),
        (["experiment", "paper1", "--heights", "-0.1", "0.5"], "table height 0.5 m is outside what the iCub"),
        (["experiment", "paper2", "--quick", "--out", "{file}"], "--out {file} is a file"),
        (
            ["evaluate-planner", "--checkpoint", "models/ddmp.pt", "--data", "x.h5", "--out", "{file}"],
            "--out {file} is a file",
        ),
    ],
)
def test_an_output_path_that_cannot_be_written_is_refused_before_the_run(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = tmp_path / "results.txt"
    file.write_text("kept\n")
    names = {"{file}": str(file), "{folder}": str(tmp_path)}
    for key, value in names.items():
        argv = [a.replace(key, value) for a in argv]
        message = message.replace(key, value)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tableclean {argv[0]}: error: ") and message in err
    assert file.read_text() == "kept\n" and sorted(tmp_path.iterdir()) == [file]


def test_an_os_error_met_on_the_way_is_a_message_not_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    assert main(["calibrate", "--arm", "left", "--out", str(blocker / "calibration.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tableclean calibrate: error: ") and "check the path and its permissions" in err
    assert f"{blocker} is a file, not a folder" in err
    assert "Traceback" not in err


def test_an_interrupted_command_says_so_without_a_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import tableclean.cli

    def interrupted(args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(tableclean.cli, "run_sweep", interrupted)
    assert main(["sweep"]) == 130
    err = capsys.readouterr().err
    assert err.startswith("tableclean sweep: interrupted; every file written so far is complete")
