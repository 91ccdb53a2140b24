"""`tableclean evaluate-planner`: paper 1's MAE table and paper 2's Table I, figures, JSON, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tableclean.cli import main
from tableclean.learning.demo_dataset import DemoDataset, SweepDemo, WipeDemo
from tableclean.learning.gmm_planner import GmmPlanner
from tableclean.learning.planner import load
from tableclean.learning.planner_evaluation import path_length, path_spread, summary_metrics

MODELS = Path(__file__).parents[1] / "models"


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("evaluate")
    made = {}
    for task, count in (("wipe", 6), ("sweep", 4)):
        made[task] = folder / f"{task}.h5"
        options = ["--task", task, "--count", str(count), "--seed", "7", "--out", str(made[task])]
        assert main(["generate", *options, "--workers", "1", "--no-progress"]) == 0
    return made


def test_gmm_evaluation_prints_paper1_mae_beside_the_baselines(
    sets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checkpoint = MODELS / "gmm_small.pt"
    args = ["evaluate-planner", "--checkpoint", str(checkpoint), "--data", str(sets["wipe"])]
    assert main([*args, "--out", str(tmp_path), "--examples", "2"]) == 0
    text = capsys.readouterr().out
    for row in ("train (", "test (", "mean training path on test", "teacher vs teacher, test scenes"):
        assert row in text
    assert (tmp_path / "gmm_examples.png").stat().st_size > 10_000
    assert main([*args, "--out", str(tmp_path), "--json", "--no-spread", "--examples", "0"]) == 0
    report = json.loads(capsys.readouterr().out)
    expected = summary_metrics(load(checkpoint), DemoDataset(sets["wipe"], WipeDemo))
    assert report["test_mae_cm"] == pytest.approx(100 * expected["test_mae_m"], abs=1e-3)
    assert report["train_mae_cm"] == pytest.approx(100 * expected["train_mae_m"], abs=1e-3)
    assert "teacher_spread_mae_cm" not in report and "figure" not in report
    with DemoDataset(sets["wipe"], WipeDemo) as dataset:
        planner = load(checkpoint)
        assert isinstance(planner, GmmPlanner)
        test = dataset.split("test")
        tasks = np.array(dataset.tasks())[test]
        frames = np.stack([dataset[int(i)].virtual_image for i in test])
        demos = np.stack([dataset[int(i)].trajectory for i in test])
    planned = planner.plan_many(frames).trajectory
    for task in set(tasks.tolist()):
        ratio = path_spread(planned[tasks == task]).sum() / path_spread(demos[tasks == task]).sum()
        assert report[f"test_{task}_spread_ratio"] == pytest.approx(ratio, abs=2e-3)
        ratio = path_length(planned[tasks == task]).sum() / path_length(demos[tasks == task]).sum()
        assert report[f"test_{task}_length_ratio"] == pytest.approx(ratio, abs=2e-3)
        gaps = [
            np.min(np.linalg.norm(d[:, None] - p[None], axis=2), axis=1)
            for p, d in zip(planned, demos, strict=True)
        ]
        rms = 100 * np.sqrt(np.mean([np.mean(g**2) for g in np.array(gaps)[tasks == task]]))
        assert report[f"test_{task}_uncovered_cm"] == pytest.approx(rms, abs=2e-3)
        assert report[f"test_{task}_uncovered_cm"] > 0.0
    assert "path spread about its centre, planned / demonstrated (test): " in text
    assert "path length, planned / demonstrated (test): " in text
    assert "demonstrated points' RMS distance to the nearest planned point (test): " in text


def test_teacher_spread_is_a_few_centimetres(
    sets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["evaluate-planner", "--checkpoint", str(MODELS / "gmm_small.pt"), "--data", str(sets["wipe"])]
    assert main([*args, "--out", str(tmp_path), "--json", "--examples", "0"]) == 0
    report = json.loads(capsys.readouterr().out)
    # two samples of the scripted teacher differ by a few cm (sim/wipe_teacher.py: 2.3 to 6.5 cm per scene)
    assert 1.0 < report["teacher_spread_distance_cm"] < 8.0
    assert report["teacher_spread_mae_cm"] < report["teacher_spread_distance_cm"]


def test_ddmp_evaluation_prints_table_i_and_the_forcing_figure(
    sets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checkpoint = MODELS / "ddmp.pt"
    args = [
        "evaluate-planner",
        "--checkpoint",
        str(checkpoint),
        "--data",
        str(sets["sweep"]),
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "Marker" in text and "Real objects" in text and "Accuracy [%]" in text
    assert "forcing terms vs TP-DMP (validation)" in text
    assert (tmp_path / "forcing_terms.png").stat().st_size > 10_000
    assert main([*args, "--json", "--no-real-objects"]) == 0
    report = json.loads(capsys.readouterr().out)
    expected = summary_metrics(load(checkpoint), DemoDataset(sets["sweep"], SweepDemo))
    assert report["test_marker_error_px"] == pytest.approx(
        [expected["test_error_h_px"], expected["test_error_v_px"]], abs=1e-3
    )
    assert "test_objects_error_px" not in report
    # eq. 5: accuracy = (1 - error / 200 px) x 100
    h, v = report["test_marker_error_px"]
    assert report["test_marker_accuracy_pct"] == pytest.approx([100 - h / 2, 100 - v / 2], abs=0.01)


def test_a_planner_with_the_wrong_kind_of_set_exits_2(
    sets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["evaluate-planner", "--checkpoint", str(MODELS / "ddmp.pt"), "--data", str(sets["wipe"])]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "sweep" in capsys.readouterr().err
    missing = ["evaluate-planner", "--checkpoint", str(tmp_path / "none.pt"), "--data", str(sets["wipe"])]
    assert main(missing) == 2
    assert "no such checkpoint" in capsys.readouterr().err
