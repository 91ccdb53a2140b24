"""Paper 2's sweep (``tableclean.sweep_pipeline``) with a tiny trained Deep-DMP planner."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tableclean.errors import CheckpointError, OutOfReachError, SceneError, TrajectoryInputError
from tableclean.learning.planner import Planner, load
from tableclean.sim import random_marker_scene, save_scene
from tableclean.sim.scene_generators import in_training_region
from tableclean.sweep_pipeline import (
    SweepConfig,
    SweepOutcome,
    SweepPipeline,
    load_ddmp_planner,
    load_sweep_scene,
    random_sweep_start,
    write_sweep_outputs,
)

from tiny_planners import tiny_ddmp_checkpoint, tiny_gmm_checkpoint


@pytest.fixture(scope="module")
def planner() -> Planner[Any]:
    return load_ddmp_planner(tiny_ddmp_checkpoint())


@pytest.fixture(scope="module")
def default_sweep(planner: Planner[Any]) -> SweepOutcome:
    return SweepPipeline(random_sweep_start(0), planner).run()


def test_sweep_of_a_training_region_start_ends_in_the_dustpan(default_sweep: SweepOutcome) -> None:
    scene = default_sweep.scene
    assert in_training_region(np.array([scene.trash.position]))[0]
    assert default_sweep.success and not default_sweep.fell_off
    assert default_sweep.final_distance < scene.dustpan.depth / 2
    # the trash travelled from its start into the pan, about 37 cm along +y
    assert default_sweep.final_position[1] - scene.trash.position[1] > 0.3
    assert default_sweep.tracking_error_max < 2e-3


def test_goal_change_moves_the_end_point_with_the_dustpan(
    planner: Planner[Any], default_sweep: SweepOutcome
) -> None:
    moved = SweepPipeline(random_sweep_start(0), planner, SweepConfig(goal=(0.60, 0.30))).run()
    np.testing.assert_allclose(moved.dustpan, [0.60, 0.30])
    np.testing.assert_allclose(moved.dmp_goal[:2] - default_sweep.dmp_goal[:2], [0.05, 0.0], atol=1e-12)
    shift = moved.executed[-1, :2] - default_sweep.executed[-1, :2]
    np.testing.assert_allclose(shift, [0.05, 0.0], atol=3e-3)
    assert moved.success


def test_tau_two_doubles_the_motion_time_on_the_same_path(
    planner: Planner[Any], default_sweep: SweepOutcome
) -> None:
    slow = SweepPipeline(random_sweep_start(0), planner, SweepConfig(tau=2.0)).run()
    assert slow.duration == pytest.approx(2 * default_sweep.duration, rel=1e-12)
    assert slow.executed_duration == pytest.approx(2 * default_sweep.executed_duration, rel=1e-9)
    np.testing.assert_allclose(slow.planned, default_sweep.planned, atol=1e-9)
    assert slow.success


def test_outputs_are_written(default_sweep: SweepOutcome, tmp_path: Path) -> None:
    files = write_sweep_outputs(default_sweep, tmp_path)
    assert [f.name for f in files] == ["sweep.png", "sweep_motion.png"]
    assert all(f.stat().st_size > 1000 for f in files)
    summary = default_sweep.summary()
    assert summary["success"] is True and summary["tau"] == 1.0


def test_bad_goal_tau_and_planner_are_refused(planner: Planner[Any]) -> None:
    scene = random_sweep_start(0)
    with pytest.raises(SceneError, match="off the table"):
        SweepPipeline(scene, planner, SweepConfig(goal=(0.6, 0.5)))
    with pytest.raises(OutOfReachError, match="reach band"):
        SweepPipeline(scene, planner, SweepConfig(goal=(0.30, 0.30)))
    with pytest.raises(TrajectoryInputError, match="tau"):
        SweepConfig(tau=10.0)
    with pytest.raises(CheckpointError, match="needs a ddmp planner"):
        SweepPipeline(scene, load(tiny_gmm_checkpoint()))


def test_missing_checkpoint_and_wrong_scene_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="tableclean train --planner ddmp"):
        load_ddmp_planner(tmp_path / "none.pt")
    table = tmp_path / "table.json"
    save_scene(random_marker_scene(0), table)
    with pytest.raises(SceneError, match="tableclean clean"):
        load_sweep_scene(table)
