"""Tests of the sweep camera: where the object is drawn, the crop, lighting, noise, input checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from tableclean.errors import SimulationError
from tableclean.sim.scene import CameraPose, FiducialMarker, Lighting, SweepScene, TrashObject
from tableclean.sim.scene_generators import DEFAULT_DUSTPAN, random_sweep_scene
from tableclean.sim.sweep_rendering import (
    CROP_COLUMNS,
    IMAGE_SIDE,
    SweepRenderConfig,
    frame_to_image_px,
    object_pixel,
    project_table_points,
    render_sweep_frame,
    render_sweep_image,
)

QUIET = SweepRenderConfig(noise_sigma=0.0)


def scene_with(
    shape: str,
    position: tuple[float, float],
    marker: bool = False,
    color: tuple[int, int, int] = (30, 70, 200),
) -> SweepScene:
    trash = TrashObject(shape, (0.06, 0.06), position, color, yaw=0.3)
    return SweepScene(trash=trash, dustpan=DEFAULT_DUSTPAN, marker=FiducialMarker() if marker else None)


def colour_centroid(
    image: NDArray[np.uint8], rgb: tuple[int, int, int], tolerance: float = 60.0
) -> NDArray[np.float64]:
    """(column, row) centroid of the pixels within ``tolerance`` of ``rgb``, weighted by closeness."""
    distance = np.linalg.norm(image.astype(float) - np.asarray(rgb, dtype=float), axis=2)
    weight = np.clip(1.0 - distance / tolerance, 0.0, None)
    rows, cols = np.mgrid[: image.shape[0], : image.shape[1]]
    return np.array([(weight * cols).sum(), (weight * rows).sum()]) / weight.sum()


@pytest.mark.parametrize("shape", ["disc", "box"])
@pytest.mark.parametrize(
    "position", [(0.48, -0.12), (0.62, 0.02), (0.55, -0.05), (0.44, -0.20), (0.66, 0.10)]
)
def test_rendered_object_lies_at_its_projected_pixel(shape: str, position: tuple[float, float]) -> None:
    scene = scene_with(shape, position)
    image = render_sweep_image(scene, config=QUIET)
    np.testing.assert_allclose(colour_centroid(image, scene.trash.color), object_pixel(scene), atol=0.6)


def test_an_object_moved_during_a_sweep_is_drawn_where_it_is_now() -> None:
    scene = scene_with("disc", (0.55, -0.05))
    now = np.array([0.52, 0.18])
    view = render_sweep_frame(scene, object_position=now, config=QUIET)
    np.testing.assert_allclose(view.object_px, project_table_points(scene, now))
    np.testing.assert_allclose(colour_centroid(view.image, scene.trash.color), view.object_px, atol=0.6)
    assert np.linalg.norm(view.object_px - object_pixel(scene)) > 20.0


def test_the_marker_is_drawn_at_its_place_on_the_object() -> None:
    scene = scene_with("box", (0.55, -0.05), marker=True, color=(230, 200, 30))
    scene = replace(scene, marker=FiducialMarker(size=0.025, offset=(0.008, -0.006)))
    yaw = scene.trash.yaw
    rotated = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]) @ [0.008, -0.006]
    np.testing.assert_allclose(
        object_pixel(scene), project_table_points(scene, scene.trash.position + rotated)
    )
    view = render_sweep_frame(scene, config=QUIET)
    bare = render_sweep_frame(replace(scene, marker=None), config=QUIET)
    # The marker's pixels: its black cells and white quiet zone change the yellow box.
    changed = np.abs(view.frame.astype(float) - bare.frame.astype(float)).sum(axis=2) > 60
    rows, cols = np.nonzero(changed)
    marker_px = frame_to_image_px(np.column_stack([cols, rows]))
    assert len(rows) > 20
    np.testing.assert_allclose(marker_px.mean(axis=0), view.object_px, atol=0.7)
    # The square with its quiet zone reaches 0.94 side from its centre; 1.2 allows the blur.
    assert np.linalg.norm(marker_px - view.object_px, axis=1).max() < 1.2 * view.marker_size_px
    assert 3.0 < view.marker_size_px < 8.0  # 2.5 cm about 1.6 m away, in the 200 px image


def test_the_image_is_the_right_480_columns_of_the_frame_resized() -> None:
    # An object at the table's -y edge is in the frame's left 160 columns: cropped away.
    scene = scene_with("disc", (0.55, -0.36), color=(200, 30, 30))
    view = render_sweep_frame(scene, config=QUIET)
    assert view.frame.shape == (480, 640, 3) and view.frame.dtype == np.uint8
    assert view.image.shape == (IMAGE_SIDE, IMAGE_SIDE, 3) and view.image.dtype == np.uint8
    red_in_frame = colour_centroid(view.frame, scene.trash.color)
    assert red_in_frame[0] < CROP_COLUMNS[0] - 10
    distance = np.linalg.norm(view.image.astype(float) - np.asarray(scene.trash.color, dtype=float), axis=2)
    assert distance.min() > 60.0
    assert object_pixel(scene)[0] < 0.0  # its image pixel lies left of the image
    # The crop's centre maps to the image centre, and its left edge to the image's left edge.
    np.testing.assert_allclose(
        frame_to_image_px([[399.5, 239.5], [159.5, -0.5]]), [[99.5, 99.5], [-0.5, -0.5]]
    )
    left_edge = view.frame[:, CROP_COLUMNS[0] : CROP_COLUMNS[0] + 12].astype(float).mean(axis=(0, 1))
    np.testing.assert_allclose(view.image[:, :5].astype(float).mean(axis=(0, 1)), left_edge, atol=6.0)


def test_lighting_scales_the_frame() -> None:
    scene = scene_with("disc", (0.55, -0.05))
    bright = render_sweep_frame(scene, config=QUIET).frame.astype(float)
    dim = render_sweep_frame(replace(scene, lighting=Lighting(gain=0.5)), config=QUIET).frame.astype(float)
    np.testing.assert_allclose(dim, np.round(0.5 * bright), atol=1.0)
    red = render_sweep_frame(replace(scene, lighting=Lighting(tint=(1.0, 0.5, 0.5))), config=QUIET).frame
    assert red[..., 0].mean() > 1.7 * red[..., 1].mean()


def test_noise_is_seeded_by_the_scene() -> None:
    scene = random_sweep_scene(11)
    first, again = render_sweep_image(scene), render_sweep_image(scene)
    np.testing.assert_array_equal(first, again)
    other = render_sweep_frame(replace(scene, seed=scene.seed + 1)).frame
    noise = other.astype(float) - render_sweep_frame(scene).frame.astype(float)
    assert 1.5 < noise.std() < 4.0  # two frames of sigma 2 differ by sigma 2 sqrt(2)


def test_a_camera_of_another_size_is_refused() -> None:
    scene = replace(random_sweep_scene(0), camera=CameraPose(width=320, height=240))
    with pytest.raises(SimulationError, match="640 x 480"):
        render_sweep_image(scene)
    with pytest.raises(SimulationError, match="object_position"):
        render_sweep_image(random_sweep_scene(0), object_position=np.array([0.5, np.nan]))
