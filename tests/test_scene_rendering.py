"""Rendering a table scene: the robot camera through the true kinematics, the ground-truth virtual image."""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import cv2
import numpy as np
import pytest

from tableclean.errors import SimulationError
from tableclean.robots import ICubArmModel
from tableclean.sim import CalibrationWorld, PlanarRenderer, RenderSettings, SpongePath, TableWorld
from tableclean.sim.scene import Distractor, LentilSet, Lighting, MarkerStroke, RobotErrors, TableScene
from tableclean.sim.scene_rendering import SceneRenderer, SceneRenderSettings, scene_kinematic_errors
from tableclean.vision import MarkerView, PinholeCamera, VirtualCamera, calibrate_table

DEG = np.pi / 180
#: Errors of the camera only (head mounting and intrinsics): G (eq. 4) can remove them
#: entirely. Errors of the hand (torso, arm) also move the marker positions the hand
#: measures, so G registers the image to the hand's belief instead of the truth.
CAMERA_ERRORS = RobotErrors(
    {"neck_pitch": 2.5 * DEG, "neck_yaw": -1.5 * DEG, "eyes_tilt": 1.0 * DEG},
    fx_scale=0.97,
    fy_scale=1.02,
    cx_shift=-3.0,
    cy_shift=2.0,
)
ERASER = Distractor("rectangle", (-0.30, -0.15), (0.05, 0.12), (220, 225, 240), 0.3)
SHIRT = Distractor("ellipse", (-0.50, 0.38), (0.30, 0.20), (190, 20, 30), 0.1)  # beside the table


def stain_scene(errors: RobotErrors = CAMERA_ERRORS, lighting: Lighting | None = None) -> TableScene:
    """A thick blue zig-zag (2 cm strokes) and 80 lentils, an eraser on the table and a shirt beside it."""
    xs = np.linspace(-0.36, -0.28, 7)
    zig = tuple((float(x), 0.06 if i % 2 == 0 else 0.16) for i, x in enumerate(xs))
    rng = np.random.default_rng(1)
    centres = np.array([-0.42, 0.02]) + rng.normal(0.0, 0.012, (80, 2))
    return TableScene(
        dirt=(
            MarkerStroke(zig, 0.02, (25, 45, 170)),
            LentilSet(tuple(map(tuple, centres.tolist())), 0.0035, (125, 105, 45)),
        ),
        distractors=(ERASER, SHIRT),
        lighting=lighting or Lighting(),
        kinematic_errors=errors,
        seed=5,
    )


class Calibrated(NamedTuple):
    model: ICubArmModel
    G: np.ndarray


@pytest.fixture(scope="module")
def model() -> ICubArmModel:
    return ICubArmModel("right")


def calibrate_g(model: ICubArmModel, errors: RobotErrors, height: float) -> np.ndarray:
    """(3, 3) G for ``errors``, calibrated as ``tableclean calibrate`` does (markers, hand, 3 views)."""
    world = CalibrationWorld(model, height, errors=scene_kinematic_errors(errors), seed=1)
    measured = world.measure_markers()
    positions = dict(zip(measured.ids, measured.positions, strict=True))
    qs = [model.neutral(), *world.postures(2, seed=1, spread=0.5)]
    views = [MarkerView(q, world.capture(q)) for q in qs]
    return calibrate_table(VirtualCamera(model, PinholeCamera(), height), views, positions).G


@pytest.fixture(scope="module")
def calibrated(model: ICubArmModel) -> Calibrated:
    return Calibrated(model, calibrate_g(model, CAMERA_ERRORS, stain_scene().table.height))


@pytest.fixture(scope="module")
def renderer(model: ICubArmModel) -> SceneRenderer:
    return SceneRenderer(stain_scene(), model=model)


def table_mae(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int))[mask].mean())


def test_warped_robot_image_matches_the_ground_truth_once_g_corrects_the_errors(
    renderer: SceneRenderer, calibrated: Calibrated
) -> None:
    # The floor of this comparison, measured without any error (eq. 1 alone): 2.6 RGB levels
    # (sensor noise of sigma 2, and the 1 mm grain and the ink's edges resampled twice). G,
    # fitted on six markers in the arm's half of the table, is no better than its markers'
    # 0.2 px of detection noise away from them: fitted without any error it gives 5.2 levels,
    # with this scene's camera errors 5.6 (4.9 over the arm's half), against 63 without G.
    # The bound is 6 levels (2.4 % of the range).
    q = calibrated.model.neutral()
    h = renderer.scene.table.height
    truth = renderer.ground_truth_virtual()
    image = renderer.robot_image(q)
    corrected = VirtualCamera(calibrated.model, PinholeCamera(), h, G=calibrated.G)
    uncorrected = VirtualCamera(calibrated.model, PinholeCamera(), h)
    mask = corrected.remap_maps(q).valid & renderer.table_mask_virtual(2.0)
    assert mask.sum() > 10_000  # most of the table is in view
    mae_g = table_mae(corrected.warp(image, q), truth, mask)
    mae_h = table_mae(uncorrected.warp(image, q), truth, mask)
    assert mae_g < 6.0
    assert mae_h > 3 * mae_g  # the errors are visible without G


def test_camera_projection_matches_the_planar_renderer(model: ICubArmModel) -> None:
    """Without noise or lighting, the homography path samples what the ray tracer samples."""
    scene = replace(stain_scene(RobotErrors()), distractors=())
    ours = SceneRenderer(scene, model=model, settings=SceneRenderSettings(noise_sigma=0.0))
    reference = PlanarRenderer(ours.table_texture(), scene.table.height, RenderSettings())
    q = model.neutral()
    T = model.camera_pose(q, "right")
    expected = reference.render_camera(T, PinholeCamera())
    got = ours.robot_image(q)
    floor = np.all(expected == RenderSettings().floor_rgb, axis=2)
    # The table edges in view are antialiased differently by the two renderers: leave out
    # the pixel beside the floor.
    edge = cv2.dilate(floor.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    diff = np.abs(got.astype(int) - expected.astype(int))[~edge]
    assert (~floor).mean() > 0.5
    assert diff.mean() < 0.5 and np.percentile(diff, 99.9) <= 8


def test_images_are_deterministic_for_a_seed(model: ICubArmModel, renderer: SceneRenderer) -> None:
    q = model.neutral()
    a = renderer.robot_image(q)
    assert a.shape == (240, 320, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, renderer.robot_image(q))
    np.testing.assert_array_equal(a, SceneRenderer(renderer.scene, model=model).robot_image(q))
    b = renderer.robot_image(q, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(b, renderer.robot_image(q, rng=np.random.default_rng(7)))
    noise = b.astype(int) - a.astype(int)
    assert 1.0 < noise.std() < 4.0  # two independent sigma-2 fields differ by ~2.8
    other = SceneRenderer(replace(renderer.scene, seed=6), model=model)
    assert not np.array_equal(other.robot_image(q), a)


def test_rendering_reflects_cleaning(model: ICubArmModel) -> None:
    scene = replace(stain_scene(), dirt=stain_scene().dirt[:1])
    renderer = SceneRenderer(scene, model=model)
    world = TableWorld.from_scene(scene)
    before = renderer.ground_truth_virtual(world)
    before_texture = renderer.table_texture(world)
    assert renderer.table_texture(world) is before_texture  # cached per world state
    q = model.neutral()
    robot_before = renderer.robot_image(q, world)
    # Two broadside passes at 6 N along the stain (the sponge is 6 cm wide, the stain 10 cm).
    path = np.array([[-0.38, 0.08], [-0.26, 0.08], [-0.26, 0.14], [-0.38, 0.14]])
    world.wipe(SpongePath(path, np.full(len(path), 6.0)))
    after = renderer.ground_truth_virtual(world)
    assert renderer.table_texture(world) is not before_texture

    def blue(image: np.ndarray) -> int:
        return int((image[..., 2].astype(int) - image[..., 0] > 60).sum())

    assert blue(after) < 0.3 * blue(before)
    assert blue(renderer.robot_image(q, world)) < 0.3 * blue(robot_before)
    # The scene as given is still the state before cleaning.
    np.testing.assert_array_equal(renderer.ground_truth_virtual(), before)


def test_a_coarser_ink_grid_is_resampled_onto_the_texture(model: ICubArmModel) -> None:
    scene = replace(stain_scene(), dirt=stain_scene().dirt[:1])
    renderer = SceneRenderer(scene, model=model)

    def blue(world: TableWorld) -> int:
        image = renderer.table_texture(world).image.astype(int)
        return int((image[..., 2] - image[..., 0] > 60).sum())

    fine, coarse = blue(TableWorld.from_scene(scene)), blue(TableWorld.from_scene(scene, resolution=0.002))
    assert fine > 5000 and coarse == pytest.approx(fine, rel=0.05)


def test_moved_lentils_are_drawn_where_the_physics_put_them(model: ICubArmModel) -> None:
    scene = replace(stain_scene(), dirt=stain_scene().dirt[1:])
    renderer = SceneRenderer(scene, model=model)
    world = TableWorld.from_scene(scene)
    drag = np.array([[-0.47, 0.02], [-0.26, 0.02]])  # from behind the cluster toward the robot
    world.wipe(SpongePath(drag, np.full(2, 6.0)))
    texture = renderer.table_texture(world)
    drawn = np.all(np.abs(texture.image.astype(int) - (125, 105, 45)) < 30, axis=2)
    # Where the texels should be lentil: within a radius of a particle still on the table.
    moved = world.lentils[0]
    on = moved.positions[moved.on_table]
    rows, cols = np.mgrid[0 : texture.image.shape[0], 0 : texture.image.shape[1]]
    x = texture.x_min + (rows + 0.5) * texture.texel_size
    y = texture.y_min + (cols + 0.5) * texture.texel_size
    inner, outer = np.zeros_like(drawn), np.zeros_like(drawn)
    for px, py in on:
        d2 = (x - px) ** 2 + (y - py) ** 2
        inner |= d2 < (moved.radius - 5e-4) ** 2  # a texel inside the disc, less the antialiased rim
        outer |= d2 < (moved.radius + 1e-3) ** 2
    assert inner.sum() > 800
    assert (inner & ~drawn).sum() == 0 and (drawn & ~outer).sum() == 0
    assert on[:, 0].mean() > -0.42 + 0.05  # the drag moved them 5 cm or more toward +x


def test_lighting_and_distractors_are_drawn(model: ICubArmModel) -> None:
    dim = SceneRenderer(stain_scene(lighting=Lighting(0.7, (1.1, 1.0, 0.9))), model=model)
    virtual = dim.ground_truth_virtual()
    table = dim.table_mask_virtual(2.0)
    expected = 0.7 * np.array([1.1, 1.0, 0.9]) * np.array(dim.scene.table.color)
    np.testing.assert_allclose(np.median(virtual[table], axis=0), expected, atol=3.0)
    # The shirt beside the table's edge is in the virtual image at its place, lit; not on the table.
    col, row = dim.frame.table_to_pixels(SHIRT.center).round().astype(int)
    np.testing.assert_allclose(virtual[row, col], 0.7 * np.array([1.1, 1.0, 0.9]) * SHIRT.color, atol=2.0)
    # The eraser is in the table's albedo texture.
    tex = dim.table_texture()
    c, r = tex.table_to_texels(ERASER.center).round().astype(int)
    np.testing.assert_array_equal(tex.image[r, c], ERASER.color)


def test_rays_above_the_horizon_see_the_wall(model: ICubArmModel) -> None:
    scene = stain_scene(RobotErrors())
    head_up = ICubArmModel("right", {"neck_pitch": 0.0, "eyes_tilt": 0.0})
    image = SceneRenderer(scene, model=head_up, settings=SceneRenderSettings(noise_sigma=0.0)).robot_image(
        head_up.neutral()
    )
    wall = np.all(image == SceneRenderSettings().wall_rgb, axis=2)
    assert wall[:40].mean() > 0.9 and wall[-40:].mean() < 0.1


def test_bad_inputs_are_rejected(model: ICubArmModel, renderer: SceneRenderer) -> None:
    other = TableWorld.from_scene(replace(renderer.scene, seed=9))
    with pytest.raises(SimulationError, match="another scene"):
        renderer.robot_image(model.neutral(), other)
    with pytest.raises(SimulationError, match="TableScene"):
        SceneRenderer("scene", model=model)  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="left arm"):
        SceneRenderer(replace(renderer.scene, arm="left"), model=model)
    with pytest.raises(SimulationError, match="noise_sigma"):
        SceneRenderSettings(noise_sigma=-1.0)
    with pytest.raises(SimulationError, match="floor_rgb"):
        SceneRenderSettings(floor_rgb=(0, 0, 300))
    with pytest.raises(SimulationError, match="neck_twist"):
        SceneRenderer(
            replace(renderer.scene, kinematic_errors=RobotErrors({"neck_twist": 0.01})), model=model
        )
