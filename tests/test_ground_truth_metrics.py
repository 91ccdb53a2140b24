"""Tests of the ground-truth metrics: m1 (paper 1 eq. 8), m2 (eq. 9), fallen counts, sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tableclean.errors import SimulationError
from tableclean.sim.cleaning_physics import (
    BrushPath,
    InkGrid,
    LentilParticles,
    SpongePath,
    TableWorld,
    sweep,
)
from tableclean.sim.ground_truth_metrics import (
    dirty_area,
    lentil_metrics,
    m1_percent,
    m2_distance,
    marker_metrics,
    sweep_metrics,
    world_metrics,
)
from tableclean.sim.scene import Dustpan, MarkerStroke, SweepScene, TableScene, TrashObject
from tableclean.sim.scene_generators import random_lentil_scene, random_marker_scene


def particles(points: list[tuple[float, float]], on: list[bool]) -> LentilParticles:
    return LentilParticles(np.array(points), np.array(on), 0.0035, (1, 2, 3))


def test_m1_is_100_percent_before_cleaning_and_follows_eq_8() -> None:
    world = TableWorld.from_scene(random_marker_scene(0))
    metrics = world_metrics(world)
    assert metrics.marker is not None and metrics.lentils is None
    assert metrics.marker.m1 == 100.0
    assert m1_percent(4.0, 1.0) == 25.0


def test_m1_falls_after_a_wipe_and_the_threshold_counts_cells() -> None:
    scene = TableScene(dirt=(MarkerStroke(((-0.31, 0.10), (-0.29, 0.10)), 0.004, (0, 0, 0)),))
    world = TableWorld.from_scene(scene)
    s = np.linspace(0.0, 1.0, 100)[:, None]
    path = np.array([-0.30, 0.02]) + s * np.array([0.0, 0.16])
    world.wipe(SpongePath(path, np.full(100, 6.0)))
    weighted = world_metrics(world).marker
    assert weighted is not None
    assert weighted.m1 == pytest.approx(100.0 * math.exp(-6.0 / 4.0), abs=1e-6)
    # 22 % of the ink left in every cell: a segmentation that needs half the ink sees none
    counted = world_metrics(world, threshold=0.5).marker
    assert counted is not None
    assert (counted.m1, counted.area) == (0.0, 0.0)
    assert counted.initial_area == pytest.approx(dirty_area(world.initial_ink, 0.5))
    assert dirty_area(world.initial_ink, 0.5) == pytest.approx(0.02 * 0.004 + math.pi * 0.002**2, rel=0.05)


def test_m1_needs_dirt_before_cleaning_and_grids_of_one_table() -> None:
    with pytest.raises(SimulationError, match="> 0"):
        m1_percent(0.0, 0.0)
    empty = InkGrid.from_scene(TableScene())
    with pytest.raises(SimulationError):
        marker_metrics(empty, empty)
    coarse = InkGrid.from_scene(random_marker_scene(0), resolution=0.002)
    with pytest.raises(SimulationError, match="shape"):
        marker_metrics(InkGrid.from_scene(random_marker_scene(0)), coarse)
    with pytest.raises(SimulationError, match="threshold"):
        dirty_area(coarse, 1.5)


def test_m2_is_the_centroid_distance_to_the_corner_eq_9() -> None:
    assert m2_distance(np.array([-0.35, -0.15]), (-0.05, 0.25)) == pytest.approx(0.5)  # 0.3, 0.4, 0.5
    sets = [
        particles([(-0.15, 0.25), (-0.05, 0.15)], [True, True]),
        particles([(-0.10, 0.20), (0.5, 0.5)], [True, False]),
    ]
    m = lentil_metrics(sets, (-0.05, 0.25))
    np.testing.assert_allclose(m.centroid, [-0.10, 0.20])  # the fallen particle is not counted
    assert m.m2 == pytest.approx(math.hypot(0.05, 0.05))
    assert (m.n_on_table, m.n_fallen) == (3, 1)


def test_m2_is_nan_when_every_lentil_fell_off() -> None:
    m = lentil_metrics([particles([(0.5, 0.5)], [False])], (-0.05, 0.25))
    assert math.isnan(m.m2) and m.n_on_table == 0 and m.n_fallen == 1
    with pytest.raises(SimulationError, match="lentil set"):
        lentil_metrics([], (-0.05, 0.25))


def test_world_metrics_report_lentils_before_cleaning() -> None:
    scene = random_lentil_scene(2)
    m = world_metrics(TableWorld.from_scene(scene)).lentils
    assert m is not None
    centers = scene.lentil_sets[0].centers_array()
    assert m.m2 == pytest.approx(float(np.linalg.norm(centers.mean(axis=0) - np.array(scene.corner_o))))
    assert m.n_fallen == 0 and m.n_on_table == len(centers)


def test_sweep_metrics_report_success_and_final_distance() -> None:
    scene = SweepScene(
        trash=TrashObject("disc", (0.05, 0.05), (0.55, 0.0), (200, 30, 30)),
        dustpan=Dustpan((0.55, 0.30), yaw=math.pi / 2),
    )
    y = np.linspace(-0.1, 0.28, 200)
    result = sweep(scene, BrushPath(np.column_stack([np.full(200, 0.55), y, np.full(200, math.pi / 2)])))
    metrics = sweep_metrics(result)
    assert metrics.success
    assert metrics.distance_to_dustpan == pytest.approx(abs(0.28 + 0.025 - 0.30))
