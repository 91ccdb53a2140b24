"""Tests of the random scene generators: determinism, placement in reach, mirrors, regions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import SimulationError
from tableclean.robots.icub import ICUB_REACH_X, ICUB_REACH_Y
from tableclean.robots.kuka_lwr import KUKA_WORKSPACE
from tableclean.sim.scene import (
    LentilSet,
    MarkerStroke,
    RobotErrors,
    TableScene,
    scene_from_json,
    scene_to_json,
)
from tableclean.sim.scene_generators import (
    LENTIL_COLORS,
    MARKER_COLORS,
    SWEEP_START_BAND,
    SWEEP_TRAINING_REGION,
    MarkerSettings,
    in_training_region,
    random_lentil_scene,
    random_marker_scene,
    random_sweep_scene,
)


def dirt_points(scene: TableScene) -> np.ndarray:
    parts = [d.points_array() if isinstance(d, MarkerStroke) else d.centers_array() for d in scene.dirt]
    return np.vstack(parts)


def in_band(xy: np.ndarray, arm: str) -> bool:
    (x0, x1), (y0, y1) = ICUB_REACH_X, ICUB_REACH_Y[arm]
    eps = 1e-12
    return bool(
        (
            (xy[:, 0] >= x0 - eps) & (xy[:, 0] <= x1 + eps) & (xy[:, 1] >= y0 - eps) & (xy[:, 1] <= y1 + eps)
        ).all()
    )


@pytest.mark.parametrize("make", [random_marker_scene, random_lentil_scene, random_sweep_scene])
def test_same_seed_gives_the_same_scene_and_another_seed_another(make: object) -> None:
    assert callable(make)
    assert make(3) == make(3)
    assert make(np.random.default_rng(3)) == make(3)
    assert make(3) != make(4)


def test_marker_scribbles_cluster_in_one_spot_in_the_right_arm_band() -> None:
    defaults = MarkerSettings()
    colors: set[tuple[int, int, int]] = set()
    for seed in range(30):
        scene = random_marker_scene(seed)
        strokes = scene.strokes
        assert defaults.n_strokes[0] <= len(strokes) <= defaults.n_strokes[1]
        assert scene.lentil_sets == () and scene.arm == "right"
        pts = dirt_points(scene)
        assert in_band(pts, "right")
        # clustered: every point within the largest spot radius of the points' bounding-box centre
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        assert np.linalg.norm(pts - centre, axis=1).max() <= defaults.spot_radius[1] * np.sqrt(2) + 1e-9
        for s in strokes:
            assert s.color in MARKER_COLORS
            assert defaults.width[0] <= s.width <= defaults.width[1]
            steps = np.linalg.norm(np.diff(s.points_array(), axis=0), axis=1)
            assert steps.max() < 0.01  # smooth: vertices a few millimetres apart
        colors |= {s.color for s in strokes}
    assert len(colors) >= 3


def test_lentil_clusters_hold_40_to_150_lentils_of_3_to_4_mm_in_reach() -> None:
    counts = []
    for seed in range(30):
        scene = random_lentil_scene(seed)
        (lentils,) = scene.lentil_sets
        assert isinstance(lentils, LentilSet)
        counts.append(len(lentils.centers))
        assert 0.003 <= lentils.radius <= 0.004
        assert lentils.color in LENTIL_COLORS
        xy = lentils.centers_array()
        assert in_band(xy, "right")
        assert np.linalg.norm(xy - xy.mean(axis=0), axis=1).mean() < 0.06  # a blob, not scattered
    assert min(counts) >= 40 and max(counts) <= 150 and len(set(counts)) > 10


@pytest.mark.parametrize("make", [random_marker_scene, random_lentil_scene])
def test_left_arm_scene_is_the_mirror_image_of_the_right_one(make: object) -> None:
    assert callable(make)
    right, left = make(5, arm="right"), make(5, arm="left")
    assert left.arm == "left"
    mirrored = dirt_points(right) * np.array([1.0, -1.0])
    np.testing.assert_array_equal(dirt_points(left), mirrored)
    assert in_band(dirt_points(left), "left")
    assert [d.center[1] for d in left.distractors] == [-d.center[1] for d in right.distractors]


def test_generators_pass_through_height_and_errors_and_draw_distractors() -> None:
    errors = RobotErrors({"torso_pitch": 0.02}, fx_scale=1.02)
    scene = random_marker_scene(1, table_height=-0.10, kinematic_errors=errors)
    assert scene.table.height == -0.10 and scene.kinematic_errors == errors
    shapes = {d.shape for seed in range(40) for d in random_lentil_scene(seed).distractors}
    assert shapes == {"rectangle", "ellipse"}


def test_sweep_training_starts_lie_in_the_training_region() -> None:
    starts = np.array([random_sweep_scene(seed).trash.position for seed in range(60)])
    assert in_training_region(starts).all()
    (x0, x1), (y0, y1) = SWEEP_TRAINING_REGION
    assert starts[:, 0].min() < x0 + 0.03 and starts[:, 0].max() > x1 - 0.03  # it fills the region
    assert starts[:, 1].min() < y0 + 0.03 and starts[:, 1].max() > y1 - 0.03


def test_sweep_test_starts_lie_outside_the_training_region_and_in_reach() -> None:
    scenes = [random_sweep_scene(seed, region="test") for seed in range(60)]
    starts = np.array([s.trash.position for s in scenes])
    assert not in_training_region(starts).any()
    (bx0, bx1), (by0, by1) = SWEEP_START_BAND
    assert (
        (starts[:, 0] >= bx0) & (starts[:, 0] <= bx1) & (starts[:, 1] >= by0) & (starts[:, 1] <= by1)
    ).all()
    ws = KUKA_WORKSPACE
    assert ws.reach_x[0] <= bx0 and bx1 <= ws.reach_x[1] and ws.reach_y[0] <= by0 and by1 <= ws.reach_y[1]


def test_sweep_scenes_vary_shape_and_colour_and_carry_the_marker_on_request() -> None:
    scenes = [random_sweep_scene(seed) for seed in range(30)]
    assert {s.trash.shape for s in scenes} == {"disc", "box", "triangle"}
    assert len({s.trash.color for s in scenes}) >= 4
    assert all(s.marker is not None for s in scenes)
    assert random_sweep_scene(0, with_marker=False).marker is None
    discs = [s.trash for s in scenes if s.trash.shape == "disc"]
    assert all(d.size[0] == d.size[1] for d in discs)


def test_bad_generator_arguments_are_refused() -> None:
    with pytest.raises(SimulationError, match="seed"):
        random_marker_scene(-1)
    with pytest.raises(SimulationError, match="arm"):
        random_lentil_scene(0, arm="both")
    with pytest.raises(SimulationError, match="region"):
        random_sweep_scene(0, region="val")  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="n_strokes"):
        MarkerSettings(n_strokes=(3, 1))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32), arm=st.sampled_from(["right", "left"]))
def test_every_generated_table_scene_is_valid_json_and_in_reach(seed: int, arm: str) -> None:
    for scene in (random_marker_scene(seed, arm=arm), random_lentil_scene(seed, arm=arm)):
        assert scene_from_json(scene_to_json(scene)) == scene
        assert in_band(dirt_points(scene), arm)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32), region=st.sampled_from(["train", "test"]))
def test_every_generated_sweep_scene_is_valid_json(seed: int, region: str) -> None:
    scene = random_sweep_scene(seed, region=region)  # type: ignore[arg-type]
    assert scene_from_json(scene_to_json(scene)) == scene
    assert bool(in_training_region(np.array([scene.trash.position]))[0]) == (region == "train")
