"""Paper 2's evaluation (``tableclean.sweep_experiment``) with the shipped Deep-DMP planner."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tableclean.errors import CheckpointError, ExperimentError, OutputPathError
from tableclean.learning.planner import Planner
from tableclean.sim.cleaning_physics import BrushPath, sweep, trash_outline
from tableclean.sim.scene import SweepScene, TrashObject
from tableclean.sim.scene_generators import DEFAULT_DUSTPAN, SweepSettings, random_sweep_scene
from tableclean.sim.sweep_rendering import project_table_points, render_sweep_image
from tableclean.sim.sweep_teacher import default_teacher
from tableclean.sweep_experiment import (
    CONDITIONS,
    METHODS,
    ExperimentConfig,
    HandDisturbance,
    _execute,
    _Method,
    _push,
    add_experiment_paper2_arguments,
    closed_loop_motion,
    draw_hand,
    make_trial,
    random_hand,
    run_experiment,
    run_experiment_paper2,
    wilson_interval,
)
from tableclean.sweep_pipeline import SweepPipeline, load_ddmp_planner


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_experiment_paper2_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.fixture(scope="module")
def planner() -> Planner[Any]:
    return load_ddmp_planner(None)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paper2")
    assert run_experiment_paper2(_args("--quick", "--out", str(out), "--seed", "3")) == 0
    return out


def test_quick_run_writes_the_documented_json_table_and_figures(quick_run: Path) -> None:
    report = json.loads((quick_run / "results.json").read_text())
    assert report["experiment"] == "paper2" and report["seed"] == 3 and report["trials"] == 2
    assert list(report["conditions"]) == list(CONDITIONS)
    # the shipped default is recorded relative to the repository, the same on every clone
    assert report["checkpoint"] == "models/ddmp.pt" and len(report["checkpoint_sha256"]) == 64
    for name, entry in report["conditions"].items():
        assert entry["description"] and entry["closed_loop"] == (
            name in ("closed_loop", "hand_in_image", "hand_drag")
        )
        for method in METHODS:
            stats = entry[method]
            assert stats["trials"] == 2 and 0 <= stats["successes"] <= 2
            assert stats["rate"] == pytest.approx(stats["successes"] / 2)
            low, high = stats["ci95"]
            assert 0.0 <= low <= stats["rate"] <= high <= 1.0
            assert len(stats["trials_detail"]) == 2
            distances = [t["final_distance_m"] for t in stats["trials_detail"]]
            assert stats["mean_final_distance_m"] == pytest.approx(np.mean(distances), abs=1e-4)
            assert (stats["meets_target"] is None) == (entry["target_rate"] is None)
    assert report["conditions"]["training"]["target_rate"] == 0.95
    assert report["conditions"]["unseen_object"]["ddmp"]["trials_detail"][0]["shape"] == "star"
    # the teacher put 200 of 200 training-region objects into the pan when it was written
    assert report["conditions"]["training"]["teacher"]["successes"] == 2
    # and the shipped planner both of its seeded training-region trials (24 of 24 in the full run)
    assert report["conditions"]["training"]["ddmp"]["successes"] == 2
    table = (quick_run / "results.md").read_text()
    for name in CONDITIONS:
        for method in METHODS:
            assert f"| {name} | {method} | " in table
    assert ">= 95 %" in table and ">= 80 %" in table and ">= 90 %" in table
    for figure in ("start_positions", "goal_change", "tau", "disturbance", "success_rates"):
        data = (quick_run / f"fig_{figure}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert not list(quick_run.glob(".*.tmp"))  # atomic writes leave no temporary files


def test_the_same_seed_reproduces_the_run_and_another_seed_changes_it(planner: Planner[Any]) -> None:
    def run(seed: int, conditions: tuple[str, ...] = ("hand_drag", "training")) -> list[Any]:
        config = ExperimentConfig(trials=1, seed=seed, conditions=conditions, replan_every=240, keep_frames=0)
        return list(run_experiment(planner, config).results)

    first, again, other = run(0), run(0), run(1, ("training",))
    assert [r.condition for r in first] == ["training", "training", "hand_drag", "hand_drag"]
    for a, b in zip(first, again, strict=True):
        assert {**a.summary(), "seconds": 0} == {**b.summary(), "seconds": 0}
        np.testing.assert_array_equal(a.planned, b.planned)
        np.testing.assert_array_equal(a.trash_path, b.trash_path)
    assert not np.allclose(first[0].start, other[0].start)


def test_training_region_conditions_share_their_scenes() -> None:
    base = make_trial("training", 4, 7).scene
    for condition in ("goal_change", "tau_2", "closed_loop", "hand_drag"):
        assert make_trial(condition, 4, 7).scene == base
    assert make_trial("extrapolation", 4, 7).scene != base
    assert make_trial("goal_change", 4, 7).config.goal is not None
    assert make_trial("tau_0.5", 4, 7).config.tau == 0.5


def test_bad_trial_counts_seeds_and_conditions_are_refused_with_the_valid_range() -> None:
    for trials in (0, -3, True, 2.5, 10**6):
        with pytest.raises(ExperimentError, match="trials"):
            ExperimentConfig(trials=trials)  # type: ignore[arg-type]
    with pytest.raises(ExperimentError, match="seed"):
        ExperimentConfig(seed=-1)
    with pytest.raises(ExperimentError, match="available: training, extrapolation"):
        ExperimentConfig(conditions=("training", "moon"))
    with pytest.raises(ExperimentError, match="trials must be an integer >= 1; got 0"):
        run_experiment_paper2(_args("--trials", "0"))


def test_a_missing_checkpoint_is_refused_before_any_sweep(tmp_path: Path) -> None:
    missing = tmp_path / "nope.pt"
    with pytest.raises(CheckpointError, match=r"nope\.pt"):
        run_experiment_paper2(_args("--quick", "--checkpoint", str(missing), "--out", str(tmp_path / "o")))
    assert not (tmp_path / "o").exists()


def test_an_out_path_that_is_a_file_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(OutputPathError, match="is a file; give a folder"):
        run_experiment_paper2(_args("--quick", "--out", str(target)))


def test_wilson_interval_matches_published_values() -> None:
    # Newcombe (1998), Table I: 81/263 -> 0.2553-0.3662; and the closed forms at k = 0 and k = n
    np.testing.assert_allclose(wilson_interval(81, 263), (0.2553, 0.3662), atol=1e-4)
    np.testing.assert_allclose(wilson_interval(0, 10), (0.0, 0.2775), atol=1e-4)
    np.testing.assert_allclose(wilson_interval(10, 10), (0.7225, 1.0), atol=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_the_star_is_a_new_shape_that_renders_and_is_pushed_into_the_pan() -> None:
    scene = random_sweep_scene(5, settings=SweepSettings(shapes=("star",)))
    assert scene.trash.shape == "star" and scene.trash.size[0] == scene.trash.size[1]
    assert "star" not in SweepSettings().shapes  # the training sets never draw it
    outline = trash_outline(scene.trash)
    assert outline.shape == (10, 2)
    np.testing.assert_allclose(
        np.abs(outline).max(axis=0), np.asarray(scene.trash.size) / 2 * [1, np.sin(0.4 * np.pi)]
    )
    area = 0.5 * abs(
        np.sum(outline[:, 0] * np.roll(outline[:, 1], -1) - np.roll(outline[:, 0], -1) * outline[:, 1])
    )
    disc_area = np.pi * (scene.trash.size[0] / 2) ** 2
    assert 0.35 * disc_area < area < 0.7 * disc_area  # notched: well below the disc's area
    # in the image: star-coloured pixels where the star is
    star = SweepScene(
        trash=TrashObject("star", (0.07, 0.07), (0.55, -0.05), (30, 70, 200)), dustpan=DEFAULT_DUSTPAN
    )
    image = render_sweep_image(star).astype(int)
    col, row = np.round(project_table_points(star, (0.55, -0.05))).astype(int)
    assert image[row, col, 2] > image[row, col, 0] + 80  # blue at its centre
    # a straight push along +y carries it into the pan
    x = 0.55
    poses = np.column_stack([np.full(200, x), np.linspace(-0.13, 0.27, 200), np.full(200, np.pi / 2)])
    assert sweep(star, BrushPath(poses)).success


def test_the_hand_drags_the_object_by_its_shift_and_shows_in_the_image() -> None:
    scene = random_sweep_scene(2)
    hand = random_hand(np.random.default_rng(0), scene, drag=True)
    shift = np.asarray(hand.drag)
    assert 0.03 <= np.hypot(*shift) <= 0.06
    np.testing.assert_allclose(hand.object_shift(0.0), 0.0)
    np.testing.assert_allclose(hand.object_shift(0.5), shift)
    assert hand.tip(0.0) is None and hand.tip(0.9) is None
    release = hand.tip(hand.times[2])
    assert release is not None
    np.testing.assert_allclose(release, np.asarray(hand.waypoints[2]))
    # a brush far from the object: the object moves by the hand's shift alone
    n = 480
    away = np.column_stack([np.full(n, 0.45), np.full(n, -0.28), np.full(n, np.pi / 2)])
    moved = _push(scene, away, np.ones(n, dtype=bool), hand, n)
    np.testing.assert_allclose(moved.final, np.asarray(scene.trash.position) + shift, atol=1e-9)
    still = _push(
        scene, away, np.ones(n, dtype=bool), HandDisturbance((0.0, 0.1, 0.2, 0.3), ((0.9, 0.0),) * 4), n
    )
    np.testing.assert_allclose(still.final, scene.trash.position)
    image = render_sweep_image(scene)
    tip = hand.tip(0.2)
    assert tip is not None
    with_hand = draw_hand(image, scene, tip)
    col, row = np.round(project_table_points(scene, tip + np.array([0.07, 0.0]))).astype(int)  # the palm
    assert np.abs(with_hand[row, col].astype(int) - [222, 170, 140]).max() < 60
    assert (with_hand != image).any(axis=2).sum() > 200


def test_one_replan_equals_the_open_loop_pipeline_and_execution_matches_it(planner: Planner[Any]) -> None:
    trial = make_trial("training", 0, 0)
    pipeline = SweepPipeline(trial.scene, planner)
    outcome = pipeline.run()
    method = _Method("ddmp", planner, default_teacher())  # type: ignore[arg-type]
    planned, frames = closed_loop_motion(pipeline, method, None, replan_every=479, keep_frames=True)
    np.testing.assert_allclose(planned, outcome.planned, atol=1e-12)
    assert len(frames) == 1 and frames[0][0] == 0.0
    np.testing.assert_allclose(frames[0][2], outcome.object_px, atol=1e-9)
    executed, push = _execute(pipeline, outcome.planned, None)
    np.testing.assert_allclose(executed, outcome.executed, atol=1e-9)
    np.testing.assert_allclose(push.final, outcome.final_position, atol=1e-9)
    assert push.success == outcome.success
