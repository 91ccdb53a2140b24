"""Tests of the cleaning physics: ink wear, lentil pushing, sweeping, determinism, speed."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import SimulationError
from tableclean.sim.cleaning_physics import (
    BrushPath,
    InkGrid,
    LentilParticles,
    SpongeConfig,
    SpongePath,
    TableWorld,
    push_lentils,
    sweep,
    trash_outline,
    wipe_dose,
    wipe_ink,
)
from tableclean.sim.ground_truth_metrics import lentil_metrics
from tableclean.sim.scene import (
    Dustpan,
    LentilSet,
    MarkerStroke,
    SweepScene,
    TableScene,
    TrashObject,
    default_icub_table,
)
from tableclean.sim.scene_generators import random_lentil_scene, random_marker_scene

F0 = SpongeConfig().f0
TARGET_FORCE = 6.0  # the tracker's target [N]


def stain_grid() -> InkGrid:
    """A short marker stroke around (-0.30, 0.10)."""
    scene = TableScene(dirt=(MarkerStroke(((-0.31, 0.09), (-0.29, 0.11)), 0.004, (0, 0, 0)),))
    return InkGrid.from_scene(scene)


def line(start: tuple[float, float], end: tuple[float, float], n: int = 200) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(start) + (np.asarray(end) - np.asarray(start)) * s


def pass_over_stain(force: float, n: int = 200, x: float = -0.30) -> SpongePath:
    """A straight pass along y across the stain, from 8 cm before it to 8 cm after it."""
    return SpongePath(line((x, 0.02), (x, 0.18), n), np.full(n, force))


def removed(before: InkGrid, after: InkGrid) -> float:
    return 1.0 - after.ink.sum() / before.ink.sum()


# --------------------------------------------------------------------------- ink


def test_ink_grid_covers_the_table_at_1_mm_and_holds_the_stroke() -> None:
    grid = stain_grid()
    assert grid.ink.shape == (500, 500) and grid.resolution == 0.001
    # 2.83 cm long, 4 mm wide stroke with round caps: 1.26e-4 m^2 of ink
    assert grid.ink.sum() * grid.cell_area == pytest.approx(0.02828 * 0.004 + math.pi * 0.002**2, rel=0.03)
    xs, ys = grid.cell_centers()
    i, j = np.unravel_index(np.argmax(grid.ink), grid.ink.shape)
    assert abs(xs[i] + 0.30) < 0.012 and abs(ys[j] - 0.10) < 0.012
    assert set(np.unique(grid.color_index)) == {-1, 0}


def test_a_pass_at_the_target_force_removes_most_of_the_stain() -> None:
    grid = stain_grid()
    fraction = removed(grid, wipe_ink(grid, pass_over_stain(TARGET_FORCE)))
    assert fraction > 0.7
    assert fraction == pytest.approx(1.0 - math.exp(-TARGET_FORCE / F0), abs=1e-6)  # the documented law


def test_repeated_passes_remove_more() -> None:
    grid = stain_grid()
    once = wipe_ink(grid, pass_over_stain(TARGET_FORCE))
    twice = wipe_ink(once, pass_over_stain(TARGET_FORCE))
    back_and_forth = SpongePath(
        np.vstack([pass_over_stain(6.0).positions, pass_over_stain(6.0).positions[::-1]]), np.full(400, 6.0)
    )
    assert removed(grid, twice) > removed(grid, once) + 0.1
    assert removed(grid, twice) == pytest.approx(1.0 - math.exp(-2 * TARGET_FORCE / F0), abs=1e-6)
    assert removed(grid, wipe_ink(grid, back_and_forth)) == pytest.approx(removed(grid, twice), abs=1e-6)


def test_a_pass_that_misses_the_stain_removes_nothing() -> None:
    grid = stain_grid()
    after = wipe_ink(grid, pass_over_stain(TARGET_FORCE, x=-0.40))  # 10 cm away, footprint 6 cm wide
    np.testing.assert_array_equal(after.ink, grid.ink)


def test_zero_force_removes_nothing() -> None:
    grid = stain_grid()
    np.testing.assert_array_equal(wipe_ink(grid, pass_over_stain(0.0)).ink, grid.ink)


def test_a_sponge_pressed_without_sliding_removes_nothing() -> None:
    grid = stain_grid()
    still = SpongePath(np.tile([-0.30, 0.10], (100, 1)), np.full(100, 10.0))
    np.testing.assert_array_equal(wipe_ink(grid, still).ink, grid.ink)


def test_removal_does_not_depend_on_the_sampling_rate() -> None:
    grid = stain_grid()
    coarse = removed(grid, wipe_ink(grid, pass_over_stain(TARGET_FORCE, n=12)))
    fine = removed(grid, wipe_ink(grid, pass_over_stain(TARGET_FORCE, n=480)))
    assert coarse == pytest.approx(fine, abs=1e-9)


def test_a_curved_pass_wears_like_a_straight_one() -> None:
    grid = stain_grid()
    t = np.linspace(-0.6, 0.6, 300)
    arc = np.column_stack(
        [-0.30 + 0.25 * (1 - np.cos(t)) - 0.25 * (1 - np.cos(0.0)), 0.10 + 0.25 * np.sin(t)]
    )
    fraction = removed(grid, wipe_ink(grid, SpongePath(arc, np.full(300, TARGET_FORCE))))
    assert fraction == pytest.approx(1.0 - math.exp(-TARGET_FORCE / F0), abs=0.02)


@settings(max_examples=25, deadline=None)
@given(f1=st.floats(0.1, 10.0), f2=st.floats(0.1, 10.0), offset=st.floats(-0.03, 0.03))
def test_removal_grows_with_force_and_ink_stays_in_0_1(f1: float, f2: float, offset: float) -> None:
    grid = stain_grid()
    lo, hi = sorted((f1, f2))
    a = wipe_ink(grid, pass_over_stain(lo, x=-0.30 + offset))
    b = wipe_ink(grid, pass_over_stain(hi, x=-0.30 + offset))
    assert removed(grid, a) <= removed(grid, b) + 1e-12
    for after in (a, b):
        assert (after.ink >= 0).all() and (after.ink <= grid.ink + 1e-15).all()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32))
def test_any_path_only_ever_removes_ink(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = InkGrid.from_scene(random_marker_scene(seed))
    path = np.cumsum(rng.normal(0.0, 0.01, (150, 2)), axis=0) + np.array([-0.33, 0.12])
    forces = np.clip(rng.normal(5.0, 4.0, 150), 0.0, None)
    dose = wipe_dose(grid, SpongePath(path, forces))
    assert (dose >= 0).all() and np.isfinite(dose).all()
    assert (dose[grid.ink == 0] == 0).all()


def test_sponge_path_from_a_tracked_trajectory_keeps_the_wipe_and_the_lift() -> None:
    class Tracked(NamedTuple):
        tool_positions: np.ndarray
        normal_forces: np.ndarray
        wipe_start: int
        lift_end: int

        @property
        def on_table(self) -> slice:
            return slice(self.wipe_start, self.lift_end)

    pos = np.column_stack([line((-0.3, 0.0), (-0.3, 0.2), 50), np.full(50, -0.015)])
    force = np.full(50, 5.0)
    force[:10] = force[45:] = 0.0  # approach and descent, then the motion home
    path = SpongePath.from_tracked(Tracked(pos, force, 10, 45))
    assert path.positions.shape == (35, 2) and (path.normal_forces == 5.0).all()
    whole = SpongePath.from_tracked(Tracked(pos, force, 10, 45), on_table_only=False)
    assert whole.positions.shape == (50, 2)


@pytest.mark.parametrize(
    ("positions", "forces", "match"),
    [
        (np.zeros((5, 4)), np.zeros(5), "positions"),
        (np.zeros((5, 2)), np.zeros(4), "normal_forces"),
        (np.zeros((5, 2)), -np.ones(5), ">= 0"),
        (np.full((5, 2), np.nan), np.zeros(5), "finite"),
    ],
)
def test_bad_sponge_paths_are_refused(positions: np.ndarray, forces: np.ndarray, match: str) -> None:
    with pytest.raises(SimulationError, match=match):
        SpongePath(positions, forces)


# --------------------------------------------------------------------------- lentils


def lentil_world(seed: int = 3) -> tuple[TableWorld, np.ndarray]:
    scene = random_lentil_scene(seed)
    return TableWorld.from_scene(scene), scene.lentil_sets[0].centers_array()


def test_a_drag_toward_the_corner_reduces_m2() -> None:
    world, centers = lentil_world()
    corner = np.array(world.initial_scene.corner_o)
    before = lentil_metrics(world.lentils, world.initial_scene.corner_o)
    c = centers.mean(axis=0)
    direction = (corner - c) / np.linalg.norm(corner - c)
    path = line(tuple(c - 0.07 * direction), tuple(c + 0.5 * np.linalg.norm(corner - c) * direction))
    world.wipe(SpongePath(path, np.full(len(path), TARGET_FORCE)))
    after = lentil_metrics(world.lentils, world.initial_scene.corner_o)
    assert after.m2 < before.m2 - 0.08
    assert after.n_fallen == 0


def test_lentils_pushed_off_the_table_edge_are_counted() -> None:
    world, centers = lentil_world()
    c = centers.mean(axis=0)
    path = line((c[0], c[1] - 0.07), (c[0], 0.27))  # the right edge is y = 0.25
    report = world.wipe(SpongePath(path, np.full(len(path), TARGET_FORCE)))
    (state,) = world.lentils
    assert report.n_pushed_off == state.n_fallen > 0
    assert state.on_table.sum() + state.n_fallen == len(centers)
    fallen = state.positions[~state.on_table]
    assert (fallen[:, 1] > 0.25).all()
    remaining = world.scene().lentil_sets
    assert len(remaining[0].centers) == state.on_table.sum()


def test_pushed_lentils_ride_on_the_leading_edge() -> None:
    table = default_icub_table()
    particles = LentilParticles(
        np.array([[-0.30, 0.05 + 0.005 * k] for k in range(3)]), np.ones(3, bool), 0.0035, (1, 2, 3)
    )
    path = SpongePath(line((-0.30, -0.05), (-0.30, 0.15)), np.full(200, TARGET_FORCE))
    config = SpongeConfig(slip_length=1e9, lateral_spread=0.0)  # no slip: pure bulldozer
    after = push_lentils(particles, path, table, np.random.default_rng(0), config)
    # the leading edge ends at y = 0.15 + depth / 2; pushed discs touch it
    np.testing.assert_allclose(after.positions[:, 1], 0.15 + config.depth / 2 + 0.0035, atol=1e-9)
    np.testing.assert_allclose(after.positions[:, 0], -0.30, atol=1e-12)


def test_lifted_sponge_and_distant_sponge_move_no_lentil() -> None:
    world, centers = lentil_world()
    c = centers.mean(axis=0)
    world.wipe(SpongePath(line(tuple(c - 0.1), tuple(c + 0.1)), np.zeros(200)))
    world.wipe(SpongePath(line((-0.5, -0.2), (-0.5, 0.0)), np.full(200, TARGET_FORCE)))
    np.testing.assert_array_equal(world.lentils[0].positions, centers)


def test_lentils_the_sponge_lands_on_stay_under_it() -> None:
    table = default_icub_table()
    particles = LentilParticles(np.array([[-0.30, 0.10]]), np.ones(1, bool), 0.0035, (1, 2, 3))
    path = SpongePath(line((-0.30, 0.09), (-0.30, 0.11)), np.full(200, TARGET_FORCE))  # a 2 cm slide
    after = push_lentils(particles, path, table, np.random.default_rng(0))
    np.testing.assert_array_equal(after.positions, particles.positions)


def test_lentil_physics_is_deterministic_for_a_seed() -> None:
    def run(seed: int) -> np.ndarray:
        scene = random_lentil_scene(3)
        world = TableWorld.from_scene(replace(scene, seed=seed))
        c = scene.lentil_sets[0].centers_array().mean(axis=0)
        world.wipe(SpongePath(line((c[0], c[1] - 0.07), (c[0] + 0.05, 0.22)), np.full(200, TARGET_FORCE)))
        return world.lentils[0].positions

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


# --------------------------------------------------------------------------- sweep


def sweep_scene(shape: str, start: tuple[float, float] = (0.55, -0.05)) -> SweepScene:
    return SweepScene(
        trash=TrashObject(shape, (0.05, 0.04), start, (200, 30, 30), 0.4),
        dustpan=Dustpan((0.55, 0.30), yaw=math.pi / 2, depth=0.12, width=0.20),
    )


def brush_line(start: tuple[float, float], end: tuple[float, float], n: int = 300) -> BrushPath:
    xy = line(start, end, n)
    heading = math.atan2(end[1] - start[1], end[0] - start[0])
    return BrushPath(np.column_stack([xy, np.full(n, heading)]))


@pytest.mark.parametrize("shape", ["disc", "box", "triangle"])
def test_a_sweep_aimed_at_the_dustpan_succeeds(shape: str) -> None:
    result = sweep(sweep_scene(shape), brush_line((0.55, -0.15), (0.55, 0.28)))
    assert result.success and not result.fell_off
    assert result.distance_to_dustpan < 0.06
    assert result.scene is not None and result.scene.trash.position == tuple(result.final_position)


@pytest.mark.parametrize("shape", ["disc", "box", "triangle"])
def test_a_sweep_aimed_away_from_the_dustpan_fails(shape: str) -> None:
    result = sweep(sweep_scene(shape), brush_line((0.55, 0.05), (0.55, -0.25)))
    assert not result.success
    assert result.final_position[1] < -0.2  # it was pushed, the other way
    assert result.distance_to_dustpan > 0.4


def test_a_sweep_that_passes_beside_the_object_leaves_it() -> None:
    scene = sweep_scene("box")
    result = sweep(scene, brush_line((0.45, -0.15), (0.45, 0.28)))  # 10 cm aside, blade 10 cm long
    np.testing.assert_array_equal(result.final_position, scene.trash.position)
    assert not result.success


def test_a_lifted_brush_or_one_landing_on_the_object_does_not_push() -> None:
    scene = sweep_scene("disc")
    path = brush_line((0.55, -0.15), (0.55, 0.28))
    lifted = BrushPath(path.poses, np.zeros(len(path.poses), dtype=bool))
    on_top = brush_line((0.55, -0.05), (0.55, 0.28))  # lands on the centre
    for p in (lifted, on_top):
        np.testing.assert_array_equal(sweep(scene, p).final_position, scene.trash.position)


def test_pushing_along_the_blade_normal_only() -> None:
    scene = SweepScene(
        trash=TrashObject("disc", (0.05, 0.05), (0.55, -0.05), (200, 30, 30)),
        dustpan=Dustpan((0.55, 0.30), yaw=math.pi / 2),
    )
    # yaw along +y, but the brush moves diagonally: only the y component pushes
    xy = line((0.50, -0.15), (0.60, 0.10), 300)
    result = sweep(scene, BrushPath(np.column_stack([xy, np.full(300, math.pi / 2)])))
    assert result.final_position[0] == pytest.approx(0.55)
    assert result.final_position[1] == pytest.approx(0.10 + 0.025)  # blade front + radius


def test_an_object_pushed_off_the_table_falls() -> None:
    result = sweep(sweep_scene("box"), brush_line((0.55, 0.0), (0.55, -0.45)))
    assert result.fell_off and not result.success and result.scene is None


@settings(max_examples=20, deadline=None)
@given(x=st.floats(0.48, 0.62), y=st.floats(-0.12, 0.02), shape=st.sampled_from(["disc", "box", "triangle"]))
def test_a_straight_sweep_from_behind_any_training_start_succeeds(x: float, y: float, shape: str) -> None:
    result = sweep(sweep_scene(shape, (x, y)), brush_line((x, y - 0.08), (x, 0.28)))
    assert result.success


def test_trash_outlines_are_convex_and_counter_clockwise() -> None:
    for shape in ("disc", "box", "triangle"):
        v = trash_outline(TrashObject(shape, (0.06, 0.04), (0.5, 0.0), (1, 2, 3)))
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        assert (cross > 0).all()
        assert np.abs(v).max(axis=0) == pytest.approx([0.03, 0.02])


def test_bad_brush_paths_are_refused() -> None:
    with pytest.raises(SimulationError, match="poses"):
        BrushPath(np.zeros((5, 2)))
    with pytest.raises(SimulationError, match="in_contact"):
        BrushPath(np.zeros((5, 3)), np.ones(5))  # type: ignore[arg-type]


def test_table_world_runs_both_kinds_of_dirt_and_reports_removed_ink() -> None:
    marker = random_marker_scene(4)
    lentils = random_lentil_scene(4)
    scene = TableScene(dirt=marker.dirt + lentils.dirt, seed=1)
    world = TableWorld.from_scene(scene)
    pts = np.vstack([s.points_array() for s in scene.strokes])
    c = pts.mean(axis=0)
    report = world.wipe(
        SpongePath(line((c[0], c[1] - 0.08), (c[0], c[1] + 0.08)), np.full(200, TARGET_FORCE))
    )
    assert report.ink_removed > 0
    assert report.ink_removed == pytest.approx(
        (world.initial_ink.ink.sum() - world.ink.ink.sum()) * world.ink.cell_area
    )
    assert isinstance(world.scene().lentil_sets[0], LentilSet)
