"""Tests of the Deep-DMP sweep motions: determinism, valid fields, teacher and data-set consistency."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tableclean.errors import SimulationError
from tableclean.learning.demo_dataset import DatasetWriter, DemoDataset, SweepDemo
from tableclean.learning.dmp import DmpConfig, rollout
from tableclean.sim.scene import SweepScene, scene_from_json
from tableclean.sim.scene_generators import in_training_region
from tableclean.sim.sweep_demos import SWEEP_SETTINGS, demo_seed, make_sweep_demo, make_sweep_demos
from tableclean.sim.sweep_rendering import object_pixel
from tableclean.sim.sweep_teacher import execute_sweep

SEED = 12


@pytest.fixture(scope="module")
def demos() -> list[SweepDemo]:
    return make_sweep_demos(10, SEED)


def _same(a: SweepDemo, b: SweepDemo) -> bool:
    arrays_a, arrays_b = a.arrays(), b.arrays()
    return a.attributes() == b.attributes() and all(
        np.array_equal(arrays_a[k], arrays_b[k]) for k in arrays_a
    )


def test_make_sweep_demos_is_deterministic(demos: list[SweepDemo]) -> None:
    again = make_sweep_demos(10, SEED)
    assert all(_same(a, b) for a, b in zip(demos, again, strict=True))
    other = make_sweep_demos(1, SEED + 1)
    assert not _same(demos[0], other[0])


def test_motions_can_be_made_alone_and_in_pieces(demos: list[SweepDemo]) -> None:
    assert _same(make_sweep_demo(SEED, 7), demos[7])
    piece = make_sweep_demos(2, SEED, first=8)
    assert _same(piece[0], demos[8]) and _same(piece[1], demos[9])
    assert len({d.seed for d in demos}) == len(demos)
    assert demos[3].seed == demo_seed(SEED, 3)


def test_the_fields_are_valid(demos: list[SweepDemo]) -> None:
    for demo in demos:
        scene = scene_from_json(demo.scene_json)
        assert isinstance(scene, SweepScene) and scene.marker is not None
        assert demo.image.shape == (200, 200, 3) and demo.image.dtype == np.uint8
        assert demo.image.std() > 10.0  # table, floor, dustpan and object, not a blank image
        assert demo.clock[0] == 1.0 and np.all(np.diff(demo.clock) < 0) and demo.clock[-1] > 0.0
        assert demo.forcing_terms.shape == (480, 3) and np.isfinite(demo.forcing_terms).all()
        # Task parameters: the marker centre on the table [m] (at the object's centre here).
        np.testing.assert_allclose(demo.task_parameters, scene.trash.position)
        assert in_training_region(demo.task_parameters[None])[0]
        np.testing.assert_allclose(demo.object_px, object_pixel(scene))
        assert np.all((demo.object_px >= 0.0) & (demo.object_px <= 199.0))
        assert 2.0 < demo.marker_size_px < 10.0


def test_the_stored_forcing_terms_roll_out_into_a_successful_sweep(demos: list[SweepDemo]) -> None:
    teacher = SWEEP_SETTINGS["teacher"]
    assert isinstance(teacher, dict)
    dmp = DmpConfig(stiffness=teacher["dmp"]["stiffness"], s_end=teacher["dmp"]["s_end"])
    for demo in demos[:4]:
        # What a Deep-DMP does with predicted forcing terms: paper 2 eq. 2 from home to goal.
        path = rollout(
            demo.forcing_terms,
            teacher["home_pose"],
            teacher["goal_pose"],
            teacher["tau_s"],
            teacher["dt_s"],
            dmp,
        )
        scene = scene_from_json(demo.scene_json)
        assert isinstance(scene, SweepScene)
        assert execute_sweep(scene, path.x).success


def test_the_motions_round_trip_through_a_data_set(demos: list[SweepDemo], tmp_path: Path) -> None:
    out = tmp_path / "sweep.h5"
    with DatasetWriter(out, SweepDemo, settings=SWEEP_SETTINGS, seed=SEED) as writer:
        writer.append_batch(demos[:3])
    loaded = DemoDataset(out, SweepDemo)
    assert len(loaded) == 3
    assert _same(loaded[2], demos[2])
    assert loaded.settings == json.loads(json.dumps(SWEEP_SETTINGS))


def test_bad_arguments_are_refused() -> None:
    for count, seed in ((-1, 0), (2, -3), (1.5, 0), (True, 0)):
        with pytest.raises(SimulationError):
            make_sweep_demos(count, seed)  # type: ignore[arg-type]
    assert make_sweep_demos(0, 0) == []
