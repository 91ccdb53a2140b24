"""The scripted iCub teachers: paths in reach, human-like variability, stain coverage, lentil drags."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tableclean.errors import SimulationError
from tableclean.sim import TableWorld, random_lentil_scene, random_marker_scene, world_metrics
from tableclean.sim.cleaning_physics import SpongePath
from tableclean.sim.scene import LentilSet, TableScene
from tableclean.sim.wipe_teacher import (
    GATHERED_RADIUS,
    TEACHER_POINTS,
    TeacherConfig,
    demonstrate,
    lentil_drag,
    marker_wipe,
    reach_band,
)


def _mean_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(a - b, axis=1)))


@pytest.mark.parametrize("arm", ["right", "left"])
def test_teacher_paths_have_200_points_inside_the_reach_band(arm: str) -> None:
    (x0, x1), (y0, y1) = reach_band(arm)
    for seed in range(6):
        for scene in (random_marker_scene(seed, arm), random_lentil_scene(seed, arm)):
            path = demonstrate(scene, np.random.default_rng(seed))
            assert path.points.shape == (TEACHER_POINTS, 2)
            assert np.isfinite(path.points).all()
            assert (path.points[:, 0] >= x0).all() and (path.points[:, 0] <= x1).all()
            assert (path.points[:, 1] >= y0).all() and (path.points[:, 1] <= y1).all()
            assert 0.5 < path.duration < 30.0
            assert path.strokes >= 1


def test_a_second_teacher_sample_on_the_same_scene_differs_by_a_few_centimetres() -> None:
    distances = []
    for seed in range(20):
        scene = random_marker_scene(seed)
        a = marker_wipe(scene, np.random.default_rng([seed, 1]))
        b = marker_wipe(scene, np.random.default_rng([seed, 2]))
        distances.append(_mean_distance(a.points, b.points))
    mean = float(np.mean(distances))
    assert 0.02 < mean < 0.07, f"mean point distance {100 * mean:.1f} cm"


def test_the_mean_of_a_habitual_teachers_wipes_still_cleans_and_the_mean_of_random_orders_does_not() -> None:
    """Why the shipped GMM's teacher has a habit (``reverse_probability`` 0).

    GMR's path is a conditional mean. A teacher that starts at either end and steps to
    either side at random averages into a short stroke at the stain's centre, so even a
    perfect regressor of those demos would clean poorly; the mean of a habitual teacher's
    demos cleans almost like one demo.
    """

    def one_pass_m1(config: TeacherConfig) -> float:
        left = []
        for seed in range(8):
            scene = random_marker_scene(seed)
            paths = [marker_wipe(scene, np.random.default_rng([seed, k]), config).points for k in range(24)]
            world = TableWorld.from_scene(scene)
            mean = np.mean(paths, axis=0)
            world.wipe(SpongePath(mean, np.full(len(mean), 6.0)))
            metrics = world_metrics(world).marker
            assert metrics is not None
            left.append(metrics.m1)
        return float(np.mean(left))

    varied, habitual = one_pass_m1(TeacherConfig()), one_pass_m1(TeacherConfig(reverse_probability=0.0))
    assert habitual < 15.0 and varied > habitual + 10.0, f"m1 {varied:.1f} % vs {habitual:.1f} %"


def test_a_fixed_axis_sign_points_every_stroke_axis_to_plus_x() -> None:
    """The SVD's sign of the stain's long axis is not the shape's: without ``fixed_axis_sign``
    the habitual teacher's stroke axis points to -x on some scenes and +x on others, so its
    wipes start at either end and similar images get opposite paths. With it, every axis
    points to +x (a wipe starts at the stain's end of lesser x); where the SVD agreed, it is
    the very same demonstration, elsewhere the same strokes in another order."""
    nominal = TeacherConfig(variability=0.0, reverse_probability=0.0)
    fixed = replace(nominal, fixed_axis_sign=True)
    minus_x = 0
    for seed in range(24):
        scene = random_marker_scene(seed)
        default = marker_wipe(scene, np.random.default_rng(seed), nominal)
        path = marker_wipe(scene, np.random.default_rng(seed), fixed)
        assert np.cos(path.direction) >= 0.0
        if np.cos(default.direction) >= 0.0:
            np.testing.assert_array_equal(path.points, default.points)
        else:
            minus_x += 1
            assert abs(np.sin(path.direction - default.direction)) < 1e-9  # the axis, reversed
        m1 = []
        for points in (default.points, path.points):
            world = TableWorld.from_scene(scene)
            world.wipe(SpongePath(points, np.full(len(points), 6.0)))
            metrics = world_metrics(world).marker
            assert metrics is not None
            m1.append(metrics.m1)
        assert abs(m1[0] - m1[1]) < 5.0, m1
    assert 4 < minus_x < 20, minus_x


def test_without_extra_strokes_the_mean_of_the_demos_keeps_their_strokes() -> None:
    """Random extra strokes shift every turn in time, so the mean of such demos (what GMR
    regresses to) loses much of the back-and-forth; with ``extra_strokes`` 0 the count is the
    fewest that cover the stain at the drawn overlap, and the mean keeps most of a demo's extent."""

    def extent(points: np.ndarray) -> float:
        return float(np.sqrt(((points - points.mean(axis=0)) ** 2).sum(axis=1).mean()))

    habit = TeacherConfig(reverse_probability=0.0, fixed_axis_sign=True)
    kept: dict[int, float] = {}
    for extra in (2, 0):
        config = replace(habit, extra_strokes=extra)
        ratios = []
        for seed in range(8):
            scene = random_marker_scene(seed)
            paths = [marker_wipe(scene, np.random.default_rng([seed, k]), config) for k in range(20)]
            mean = np.mean([p.points for p in paths], axis=0)
            ratios.append(extent(mean) / np.mean([extent(p.points) for p in paths]))
        kept[extra] = float(np.mean(ratios))
    assert kept[0] > 0.8 and kept[2] < kept[0] - 0.15, kept


def test_zero_variability_gives_the_same_demonstration_every_time() -> None:
    nominal = TeacherConfig(variability=0.0)
    for make, scene in ((marker_wipe, random_marker_scene(3)), (lentil_drag, random_lentil_scene(3))):
        a = make(scene, np.random.default_rng(1), nominal)
        b = make(scene, np.random.default_rng(2), nominal)
        np.testing.assert_array_equal(a.points, b.points)
        assert a.duration == b.duration
        # and more variability spreads the samples more
        low = [
            _mean_distance(
                make(scene, np.random.default_rng(k), TeacherConfig(variability=0.3)).points, a.points
            )
            for k in range(5)
        ]
        high = [_mean_distance(make(scene, np.random.default_rng(k)).points, a.points) for k in range(5)]
        assert np.mean(low) < np.mean(high)


def test_marker_wipe_covers_the_stain_with_back_and_forth_strokes() -> None:
    for seed in range(8):
        scene = random_marker_scene(seed)
        path = marker_wipe(scene, np.random.default_rng(seed))
        assert path.strokes >= 2
        ink = np.vstack([s.points_array() for s in scene.strokes])
        # every ink vertex lies within the sponge's half swath (3 cm) of the path, with 1 cm of slack
        nearest = np.min(np.linalg.norm(ink[:, None, :] - path.points[None, :, :], axis=2), axis=1)
        assert nearest.max() < 0.04, f"seed {seed}: ink {100 * nearest.max():.1f} cm from the path"
        # the strokes reverse: the velocity along the stroke axis changes sign at least once per stroke
        axis = np.array([np.cos(path.direction), np.sin(path.direction)])
        along = np.sign(np.diff(path.points @ axis))
        along = along[along != 0]
        assert np.count_nonzero(np.diff(along)) >= path.strokes - 1


def test_the_hand_slows_down_in_the_turns() -> None:
    for seed in range(4):
        path = marker_wipe(
            random_marker_scene(seed), np.random.default_rng(0), TeacherConfig(variability=0.0)
        )
        velocity = np.diff(path.points, axis=0)
        step = np.linalg.norm(velocity, axis=1)  # distance per time step [m]
        heading = np.unwrap(np.arctan2(velocity[:, 1], velocity[:, 0]))
        curvature = np.abs(np.diff(heading)) / step[1:]
        inner = slice(20, -20)  # away from the start and end ramps
        k, s = curvature[inner], step[1:][inner]
        turns, straights = s[k > np.quantile(k, 0.9)], s[k < np.quantile(k, 0.3)]
        assert turns.mean() < 0.95 * straights.mean(), f"seed {seed}"


def test_a_one_pass_lentil_drag_moves_the_cluster_toward_corner_o() -> None:
    for seed in range(5):
        scene = random_lentil_scene(seed)
        world = TableWorld.from_scene(scene)
        before = world_metrics(world).lentils
        path = lentil_drag(scene, np.random.default_rng(seed))
        # the drag heads to the corner: its end is nearer o than its start
        o = np.asarray(scene.corner_o)
        assert np.linalg.norm(path.points[-1] - o) < np.linalg.norm(path.points[0] - o) - 0.05
        world.wipe(SpongePath(path.points, np.full(TEACHER_POINTS, 6.0)))
        after = world_metrics(world).lentils
        assert before is not None and after is not None
        assert after.m2 < before.m2 - 0.03, f"seed {seed}: m2 {before.m2:.3f} -> {after.m2:.3f} m"
        # it stops before the lentils ahead of the sponge fall off (but for a few, spread sideways)
        assert after.n_fallen <= 0.1 * (after.n_on_table + after.n_fallen)


def test_a_teacher_with_a_lentil_habit_drags_in_one_stroke_that_still_gathers() -> None:
    """``lentil_strokes=1``: never two strokes, also where the default teacher uses two."""
    habit = TeacherConfig(lentil_strokes=1)
    default_two = 0
    for seed in range(12):
        scene = random_lentil_scene(seed)
        default_two += lentil_drag(scene, np.random.default_rng(seed)).strokes == 2
        path = lentil_drag(scene, np.random.default_rng(seed), habit)
        assert path.strokes == 1
        world = TableWorld.from_scene(scene)
        before = world_metrics(world).lentils
        world.wipe(SpongePath(path.points, np.full(TEACHER_POINTS, 6.0)))
        after = world_metrics(world).lentils
        assert before is not None and after is not None
        assert after.m2 < before.m2 - 0.02, f"seed {seed}: m2 {before.m2:.3f} -> {after.m2:.3f} m"
    assert default_two >= 3  # the scenes hold drags the default teacher makes in two strokes
    with pytest.raises(SimulationError, match="lentil_strokes"):
        TeacherConfig(lentil_strokes=3)


def test_a_teacher_without_a_lentil_shortfall_drags_to_the_end_and_varies_as_before() -> None:
    """``lentil_shortfall=0``: the same random draws, but no drag stops short of its end (the
    one-stroke teacher of the shipped models; a two-stroke loop may fit where it did not)."""
    habit = TeacherConfig(lentil_strokes=1)
    gained = []
    for seed in range(12):
        scene = random_lentil_scene(seed)
        default = lentil_drag(scene, np.random.default_rng(seed), habit)
        to_end = lentil_drag(scene, np.random.default_rng(seed), replace(habit, lentil_shortfall=0.0))
        assert to_end.direction == default.direction and to_end.strokes == default.strokes
        np.testing.assert_allclose(to_end.points[0], default.points[0], atol=2e-3)  # jitter aside
        e_u = np.array([np.cos(default.direction), np.sin(default.direction)])
        gained.append(float((to_end.points[-1] - default.points[-1]) @ e_u))
    # the default stops 0 to 2 cm short (1 cm on average), less where the band clips both ends
    assert min(gained) > -2e-3 and 4e-3 < float(np.mean(gained)) < 0.016, gained
    with pytest.raises(SimulationError, match="lentil_shortfall"):
        TeacherConfig(lentil_shortfall=-0.01)
    with pytest.raises(SimulationError, match=r"lentil_shortfall must be at most 0\.1 m"):
        TeacherConfig(lentil_shortfall=0.5)


def _with_lentils(scene: TableScene, centers: np.ndarray) -> TableScene:
    lentils = scene.lentil_sets[0]
    return replace(scene, dirt=(LentilSet(tuple(map(tuple, centers)), lentils.radius, lentils.color),))


def _swept(path: np.ndarray, points: np.ndarray, half_width: float) -> np.ndarray:
    """Which points lie within ``half_width`` of the path's polyline."""
    a, ab = path[:-1], np.diff(path, axis=0)
    rel = points[:, None, :] - a[None]
    t = np.clip(np.sum(rel * ab, axis=2) / np.maximum(np.sum(ab**2, axis=1), 1e-12), 0.0, 1.0)
    gap = rel - t[:, :, None] * ab[None]
    return np.min(np.linalg.norm(gap, axis=2), axis=1) < half_width


def test_a_follow_up_drag_leaves_the_corner_pile_and_sweeps_the_heavier_of_two_far_groups() -> None:
    """Lentils within GATHERED_RADIUS of o stay; of two far groups 13 cm apart across the drag
    (wider than its two strokes), it sweeps the one farther from o, and brings the centroid in."""
    scene = random_lentil_scene(0)
    o = np.asarray(scene.corner_o)
    inward = np.array([-1.0, -1.0 if scene.arm == "right" else 1.0])
    rng = np.random.default_rng(0)
    pile = o + inward * 0.025 + rng.normal(0.0, 0.004, (40, 2))
    near = o + inward * np.array([0.22, 0.03]) + rng.normal(0.0, 0.006, (15, 2))
    far = o + inward * np.array([0.20, 0.20]) + rng.normal(0.0, 0.006, (15, 2))
    assert np.all(np.linalg.norm(pile - o, axis=1) < GATHERED_RADIUS)
    dragged = _with_lentils(scene, np.vstack([pile, near, far]))
    path = lentil_drag(dragged, np.random.default_rng(0), TeacherConfig(variability=0.0)).points
    half = TeacherConfig().sponge_width / 2
    assert _swept(path, far, half).mean() > 0.9  # the heavier group, farther from o
    assert _swept(path, near, half).mean() < 0.2  # the other is left for the next repetition
    # the drag starts behind the far group, not at the pile, and ends by the corner
    assert np.linalg.norm(path[0] - o) > np.linalg.norm(far.mean(axis=0) - o)
    assert np.linalg.norm(path[-1] - o) < 0.08
    world = TableWorld.from_scene(dragged)
    before = world_metrics(world).lentils
    world.wipe(SpongePath(path, np.full(TEACHER_POINTS, 6.0)))
    after = world_metrics(world).lentils
    assert before is not None and after is not None
    assert after.m2 < before.m2 - 0.02, f"m2 {before.m2:.3f} -> {after.m2:.3f} m"


@pytest.mark.parametrize("arm", ["right", "left"])
def test_a_pile_in_the_corner_is_pushed_into_it_not_dragged_out(arm: str) -> None:
    """Every lentil within GATHERED_RADIUS of o, their centroid nearer o than the hand's stop:
    the drag heads for o and the pile stays in the corner. The shipped sets' teacher
    (``gathered_to_corner=False``) headed for the stop, behind the pile, and dragged it out."""
    scene = random_lentil_scene(0, arm)
    o = np.asarray(scene.corner_o)
    inward = np.array([-1.0, -1.0 if arm == "right" else 1.0])
    for offset in (0.02, 0.025):
        pile = o + inward * offset + np.random.default_rng(1).normal(0.0, 0.004, (40, 2))
        assert np.all(np.linalg.norm(pile - o, axis=1) < GATHERED_RADIUS)
        gathered = _with_lentils(scene, pile)
        m2 = {}
        for to_corner in (True, False):
            config = TeacherConfig(variability=0.0, lentil_strokes=1, gathered_to_corner=to_corner)
            path = lentil_drag(gathered, np.random.default_rng(0), config).points
            world = TableWorld.from_scene(gathered)
            before = world_metrics(world).lentils
            world.wipe(SpongePath(path, np.full(TEACHER_POINTS, 6.0)))
            after = world_metrics(world).lentils
            assert before is not None and after is not None
            m2[to_corner] = (before.m2, after.m2, float(np.linalg.norm(path[-1] - o)))
        before_m2, after_m2, end = m2[True]
        assert after_m2 <= before_m2 + 2e-3, f"{offset}: m2 {before_m2:.3f} -> {after_m2:.3f} m"
        assert end < 0.08  # the hand ends by the corner
        assert m2[False][1] > before_m2 + 0.01 and m2[False][2] > 0.3  # the old teacher: out


def test_teachers_refuse_scenes_without_their_dirt_and_bad_configs() -> None:
    with pytest.raises(SimulationError, match="marker strokes"):
        marker_wipe(random_lentil_scene(0), np.random.default_rng(0))
    with pytest.raises(SimulationError, match="lentils"):
        lentil_drag(random_marker_scene(0), np.random.default_rng(0))
    with pytest.raises(SimulationError, match="variability"):
        TeacherConfig(variability=-0.5)
    with pytest.raises(SimulationError, match="speed"):
        TeacherConfig(speed=(0.3, 0.1))
    with pytest.raises(SimulationError, match="arm"):
        reach_band("middle")
