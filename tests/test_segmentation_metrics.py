"""Paper 1's m1 and m2 by RGB segmentation of the virtual image, beside the simulator's ground truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_scene_rendering import CAMERA_ERRORS, calibrate_g, stain_scene

from tableclean.errors import ImageFormatError, SimulationError
from tableclean.robots import ICubArmModel
from tableclean.sim import SpongePath, TableWorld, world_metrics
from tableclean.sim.scene import Lighting, MarkerStroke, TableScene
from tableclean.sim.scene_rendering import SceneRenderer
from tableclean.sim.segmentation_metrics import (
    SegmentationMetrics,
    compare_with_ground_truth,
    observe_virtual,
    report_metrics,
    visible_ink_threshold,
)
from tableclean.vision import DirtSegmenter, PinholeCamera, VirtualCamera

LIGHTS = [Lighting(), Lighting(0.7, (1.1, 1.0, 0.9)), Lighting(1.25, (0.9, 1.0, 1.1))]


@pytest.fixture(scope="module")
def model() -> ICubArmModel:
    return ICubArmModel("right")


@pytest.fixture(scope="module")
def corrected(model: ICubArmModel) -> VirtualCamera:
    """The robot's virtual camera with G calibrated for the scene's camera errors (eq. 4)."""
    height = stain_scene().table.height
    return VirtualCamera(model, PinholeCamera(), height, G=calibrate_g(model, CAMERA_ERRORS, height))


@pytest.mark.parametrize("light", LIGHTS, ids=["white", "dim-warm", "bright-cool"])
@pytest.mark.parametrize("through_camera", [False, True], ids=["ground-truth", "robot-camera-G"])
def test_known_area_and_centroid_are_measured_under_lighting_and_distractors(
    model: ICubArmModel, corrected: VirtualCamera, light: Lighting, through_camera: bool
) -> None:
    # The scene holds an eraser on the table and a red shirt beside it; the
    # stain's area is known from its rasterised ink, the lentils' centroid from the particles.
    scene = stain_scene(lighting=light)
    renderer = SceneRenderer(scene, model=model)
    world = TableWorld.from_scene(scene)
    image = observe_virtual(renderer, world, virtual_camera=corrected if through_camera else None)
    measured = SegmentationMetrics(scene, image).measure(image)
    truth = world_metrics(world)
    assert truth.marker is not None and truth.lentils is not None
    assert measured.marker_area == pytest.approx(truth.marker.area, rel=0.03)
    assert measured.m1 == pytest.approx(100.0)
    assert np.linalg.norm(measured.lentil_centroid - truth.lentils.centroid) < 0.005
    assert measured.m2 == pytest.approx(truth.lentils.m2, abs=0.005)


def test_m1_follows_the_ground_truth_as_the_stain_is_wiped(
    model: ICubArmModel, corrected: VirtualCamera
) -> None:
    scene = replace(stain_scene(), dirt=stain_scene().dirt[:1])
    renderer = SceneRenderer(scene, model=model)
    world = TableWorld.from_scene(scene)
    first = report_metrics(renderer, world, virtual_camera=corrected)
    assert first.segmented.m1 == pytest.approx(100.0) and first.ground_truth.marker is not None
    # Two passes at 8 N (86 % of the ink under the sponge removed), one over each half of the
    # stain. (At 6 N the 22 % left is at the segmenter's threshold over the darker grain.)
    m1 = []
    for line in ([[-0.38, 0.08], [-0.26, 0.08]], [[-0.26, 0.14], [-0.38, 0.14]]):
        world.wipe(SpongePath(np.array(line), np.full(2, 8.0)))
        comparison = report_metrics(renderer, world, virtual_camera=corrected)
        m1.append(comparison.segmented.m1)
        # Beside the ground truth of the ink the segmenter can see (visible_ink_threshold).
        assert abs(comparison.m1_error) < 5.0
    assert 30.0 < m1[0] < 70.0 and m1[1] < 5.0
    # The ink-weighted truth keeps the faint ink left (14 % of it) that no segmentation sees.
    marker = world_metrics(world).marker
    assert marker is not None and marker.m1 > m1[1] + 10.0


def test_a_drag_toward_the_corner_reduces_segmented_m2(model: ICubArmModel) -> None:
    scene = replace(stain_scene(), dirt=stain_scene().dirt[1:])
    renderer = SceneRenderer(scene, model=model)
    world = TableWorld.from_scene(scene)
    before = report_metrics(renderer, world)
    # From behind the cluster toward the corner o = (-0.20, 0.25), the lentils ahead of the
    # sponge on over the edge.
    drag = np.array([[-0.47, -0.01], [-0.21, 0.24]])
    world.wipe(SpongePath(drag, np.full(2, 6.0)))
    after = report_metrics(renderer, world)
    assert after.segmented.m2 < before.segmented.m2 - 0.1
    assert after.ground_truth.lentils is not None and after.ground_truth.lentils.n_fallen > 0
    # Lentils piled against the edge, inside the 3 px (12.5 mm) the segmentation leaves out, are
    # missing from the segmented centroid.
    assert abs(after.m2_error) < 0.015 and after.centroid_error < 0.015
    assert np.isnan(after.m1_error)  # no marker in this scene


def test_visible_ink_threshold_is_where_the_segmenter_starts_to_see_ink() -> None:
    scene = TableScene(dirt=(MarkerStroke(((-0.3, 0.0), (-0.3, 0.1)), 0.02, (25, 25, 30)),))
    a = visible_ink_threshold(scene)
    table = np.asarray(scene.table.color, float)
    ink = np.asarray(scene.strokes[0].color, float)
    segmenter = DirtSegmenter()
    for amount, seen in ((a * 1.05, True), (a * 0.95, False)):
        image = np.tile(table, (240, 320, 1))
        image[100:130, 100:140] = (1 - amount) * table + amount * ink
        result = segmenter.segment(np.rint(image).astype(np.uint8), table_rgb=table)
        assert bool(result.mask.sum() >= 1100) == seen
    assert 0.2 < a < 0.4  # black ink on a light top: a third of the ink is the limit


def test_bad_inputs_are_rejected(model: ICubArmModel) -> None:
    scene = stain_scene()
    renderer = SceneRenderer(scene, model=model)
    image = renderer.ground_truth_virtual()
    metrics = SegmentationMetrics(scene, image)
    with pytest.raises(ImageFormatError, match="320 x 240"):
        metrics.measure(image[:100])
    with pytest.raises(ImageFormatError, match="no table pixel"):
        metrics.measure(np.zeros_like(image))
    clean = replace(scene, dirt=scene.dirt[1:])
    with pytest.raises(SimulationError, match="marker strokes"):
        visible_ink_threshold(clean)
    blank = SceneRenderer(replace(clean, dirt=()), model=model).ground_truth_virtual()
    with pytest.raises(SimulationError, match="m1"):
        SegmentationMetrics(scene, blank)
    with pytest.raises(SimulationError, match="TableScene"):
        SegmentationMetrics("scene", image)  # type: ignore[arg-type]
    world = TableWorld.from_scene(scene)
    comparison = compare_with_ground_truth(metrics.measure(image), world)
    assert abs(comparison.marker_area_error) < 0.03
