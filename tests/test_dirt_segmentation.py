"""RGB dirt segmentation of virtual images: area and centroid, robust to lighting."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tableclean.errors import ImageFormatError
from tableclean.robots import ICubArmModel
from tableclean.sim import PlanarRenderer, TableTexture
from tableclean.vision import VIRTUAL_FRAME, DirtSegmenter


@pytest.fixture(scope="module")
def scene() -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """A virtual image of the table with a red stain of known area and centroid."""
    ws = ICubArmModel("right").workspace
    texture = TableTexture.plain(ws, seed=4)
    image = texture.image.copy()
    centre_texel = (260, 330)  # (column, row) -> x = -0.22, y = 0.01
    cv2.ellipse(image, centre_texel, (60, 35), 20.0, 0, 360, (150, 30, 40), -1)
    stain = np.all(image == (150, 30, 40), axis=2)
    area_m2 = float(stain.sum()) * 1e-6  # the drawn texels, 1 mm^2 each
    rows, cols = np.nonzero(stain)
    centre_m = np.array(
        [ws.table_x[0] + (rows.mean() + 0.5) * 1e-3, ws.table_y[0] + (cols.mean() + 0.5) * 1e-3]
    )
    renderer = PlanarRenderer(TableTexture(image, texture.x_min, texture.y_min), -0.10)
    return renderer.render_virtual(), renderer.table_mask_virtual(), area_m2, centre_m


def test_known_stain_area_and_centroid_are_measured(
    scene: tuple[np.ndarray, np.ndarray, float, np.ndarray],
) -> None:
    virtual, table, area, centre = scene
    result = DirtSegmenter().segment(virtual, table)
    assert result.dirty_area == pytest.approx(area, rel=0.03)
    table_area = table.sum() / VIRTUAL_FRAME.pixels_per_metre**2
    assert result.dirty_fraction == pytest.approx(area / table_area, rel=0.03)
    assert np.linalg.norm(result.centroid_m - centre) < 0.005
    np.testing.assert_allclose(VIRTUAL_FRAME.pixels_to_table(result.centroid_px), result.centroid_m)


@pytest.mark.parametrize(
    ("gain", "tint"), [(0.6, (1.0, 1.0, 1.0)), (1.15, (1.05, 0.95, 0.85)), (0.8, (0.9, 1.0, 1.1))]
)
def test_segmentation_survives_lighting_changes(
    scene: tuple[np.ndarray, np.ndarray, float, np.ndarray], gain: float, tint: tuple[float, float, float]
) -> None:
    virtual, table, area, centre = scene
    lit = np.clip(virtual.astype(float) * gain * np.array(tint), 0, 255).astype(np.uint8)
    result = DirtSegmenter().segment(lit, table)
    assert result.dirty_area == pytest.approx(area, rel=0.03)
    assert np.linalg.norm(result.centroid_m - centre) < 0.005


def test_a_clean_table_has_no_dirt() -> None:
    renderer = PlanarRenderer(TableTexture.plain(ICubArmModel("right").workspace, seed=5), -0.10)
    result = DirtSegmenter().segment(renderer.render_virtual(), renderer.table_mask_virtual())
    assert result.dirty_fraction < 0.002 and result.dirty_area < 1e-4


def test_default_table_mask_is_what_the_camera_sees() -> None:
    image = np.zeros((240, 320, 3), np.uint8)
    image[100:200, 100:200] = (200, 180, 150)
    image[140:150, 140:150] = (20, 20, 20)
    result = DirtSegmenter().segment(image)
    assert result.table_mask.sum() == 100 * 100 and result.mask.sum() == 100
    np.testing.assert_allclose(result.centroid_px, [144.5, 144.5])


def test_bad_images_are_rejected() -> None:
    seg = DirtSegmenter()
    with pytest.raises(ImageFormatError, match="320 x 240"):
        seg.segment(np.zeros((100, 100, 3), np.uint8))
    with pytest.raises(ImageFormatError, match="uint8"):
        seg.segment(np.zeros((240, 320, 3)))  # type: ignore[arg-type]
    with pytest.raises(ImageFormatError, match="empty"):
        seg.segment(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ImageFormatError, match="table_mask"):
        seg.segment(np.full((240, 320, 3), 99, np.uint8), np.ones((10, 10), bool))
