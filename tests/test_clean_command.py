"""``tableclean clean`` and ``tableclean sweep`` on the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tableclean.cleaning_pipeline import random_table_scene
from tableclean.cli import main
from tableclean.sim import save_scene

from tiny_planners import tiny_ddmp_checkpoint, tiny_gmm_checkpoint

REPETITION_FIELDS = {
    "repetition",
    "m1_segmented_pct",
    "m1_visible_pct",
    "m1_true_pct",
    "m2_segmented_m",
    "m2_true_m",
    "lentils_fallen",
    "force_min_n",
    "force_max_n",
    "tracked_height_m",
    "in_contact",
    "tracking_error_mean_mm",
    "tracking_error_max_mm",
    "execution_error_max_mm",
    "clipped_points",
    "repeated_path",
    "duration_s",
    "seconds",
}


def test_clean_json_with_the_shipped_model_parses_and_m1_strictly_decreases(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / "scene.json"
    save_scene(random_table_scene(1, "marker", "right", -0.10), scene)
    out = tmp_path / "out"
    argv = ["clean", "--scene", str(scene), "--reps", "2", "--json", "--out", str(out)]
    assert main(argv) == 0  # models/gmm_hypotheses.pt
    report = json.loads(capsys.readouterr().out)
    assert report["task"] == "marker" and report["arm"] == "right" and report["table_height_m"] == -0.10
    assert report["repeat_when_clean"] is True
    reps = report["repetitions"]
    assert [r["repetition"] for r in reps] == [1, 2]
    assert all(set(r) == REPETITION_FIELDS for r in reps)
    assert 100.0 > reps[0]["m1_true_pct"] > reps[1]["m1_true_pct"]
    # the segmentation may see none of the faint ink after the first pass (0 % here)
    assert 100.0 > reps[0]["m1_segmented_pct"] >= reps[1]["m1_segmented_pct"]
    names = {Path(p).name for p in report["outputs"]}
    assert names == {"calibration_right.json", "rep_1.png", "rep_2.png", "metrics.png", "clean.json"}
    assert json.loads((out / "clean.json").read_text()) == report

    # the saved calibration is reused with --calibration, to the same result
    argv = [
        "clean",
        "--scene",
        str(scene),
        "--reps",
        "1",
        "--json",
        "--calibration",
        str(out / "calibration_right.json"),
    ]
    assert main([*argv, "--replan-when-clean"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["calibration"] == str(out / "calibration_right.json") and not again["repeat_when_clean"]
    assert again["repetitions"][0]["m1_true_pct"] == reps[0]["m1_true_pct"]


def test_clean_prints_one_line_per_repetition(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["clean", "--seed", "1", "--reps", "2", "--table-height", "-0.05"]
    assert main([*argv, "--checkpoint", str(tiny_gmm_checkpoint())]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("random marker scene, seed 1: marker, right arm, table at h_t = -0.050 m")
    assert lines[1].startswith("rep 1: m1 ") and lines[2].startswith("rep 2: m1 ")
    assert all(" N (100 % in contact) | tracking error " in line for line in lines[1:3])
    assert lines[3].startswith("mean ") and lines[3].endswith(" s per repetition")


def test_sweep_json_with_goal_and_tau(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["sweep", "--goal", "0.6", "0.3", "--tau", "2", "--json", "--out", str(tmp_path)]
    assert main([*argv, "--checkpoint", str(tiny_ddmp_checkpoint())]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["success"] is True
    assert report["dustpan_m"] == [0.6, 0.3] and report["tau"] == 2.0
    assert report["duration_s"] == pytest.approx(19.16)
    assert report["end_pose"][0] == pytest.approx(0.60, abs=3e-3)
    assert {Path(p).name for p in report["outputs"]} == {"sweep.png", "sweep_motion.png", "sweep.json"}
    assert "note:" not in captured.err  # 5 cm: inside what experiment paper2 tests


def test_sweep_notes_a_dustpan_moved_beyond_the_tested_range(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--goal", "0.7", "0.3", "--json", "--checkpoint", str(tiny_ddmp_checkpoint())]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)  # the JSON stays clean on stdout
    assert "note: the dustpan is 15 cm from the training pan" in captured.err
    assert "succeeds up to 6 cm" in captured.err


def test_sweep_prints_success_and_distance(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--checkpoint", str(tiny_ddmp_checkpoint())]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "SUCCESS: in the dustpan" in first and "cm from the pan centre" in first


@pytest.mark.parametrize("command", ["clean", "sweep"])
def test_missing_default_checkpoint_says_how_to_make_one(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # a plain install has no models/ folder beside the package
    from tableclean import cleaning_pipeline, sweep_pipeline

    monkeypatch.setattr(cleaning_pipeline, "DEFAULT_GMM_CHECKPOINT", tmp_path / "models" / "gmm_small.pt")
    monkeypatch.setattr(sweep_pipeline, "DEFAULT_DDMP_CHECKPOINT", tmp_path / "models" / "ddmp.pt")
    assert main([command]) == 2
    err = capsys.readouterr().err
    assert f"tableclean {command}: error: the default checkpoint {tmp_path / 'models'}" in err
    assert "tableclean train --planner" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["clean", "--scene", "{scene}"], "not valid JSON"),
        (["sweep", "--scene", "{scene}"], "not valid JSON"),
        (["clean", "--arm", "middle"], "arm must be one of right, left"),
        (["clean", "--robot", "kuka"], "Available: icub"),
        (["clean", "--table-height", "-0.3"], "outside what the iCub reaches"),
        (["clean", "--reps", "0"], "--reps must be >= 1"),
        (["sweep", "--tau", "0"], "tau must be a temporal scaling"),
        (["sweep", "--goal", "0.3", "0.3"], "outside the KUKA's reach band"),
    ],
)
def test_bad_input_gives_the_package_error(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / "bad.json"
    scene.write_text("{ not json", encoding="utf-8")
    checkpoint = tiny_gmm_checkpoint() if argv[0] == "clean" else tiny_ddmp_checkpoint()
    args = [a.replace("{scene}", str(scene)) for a in argv]
    assert main([*args, "--checkpoint", str(checkpoint)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"tableclean {argv[0]}: error: ")
    assert message in err


def test_clean_and_sweep_write_a_replay_with_html(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    clean_html, sweep_html = tmp_path / "clean.html", tmp_path / "sweep.html"
    argv = ["clean", "--seed", "1", "--reps", "1", "--json", "--html", str(clean_html)]
    assert main([*argv, "--checkpoint", str(tiny_gmm_checkpoint())]) == 0
    assert str(clean_html) in json.loads(capsys.readouterr().out)["outputs"]
    argv = ["sweep", "--json", "--html", str(sweep_html), "--checkpoint", str(tiny_ddmp_checkpoint())]
    assert main(argv) == 0
    assert str(sweep_html) in json.loads(capsys.readouterr().out)["outputs"]
    for html in (clean_html, sweep_html):
        text = html.read_text()
        assert "<html" in text[:1000].lower() and len(text) > 100_000  # the viewer and the scene inline
