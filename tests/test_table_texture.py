"""The table texture: a 1 mm/px top view with the ArUco markers drawn where the layout says."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.errors import SimulationError
from tableclean.robots import ICubArmModel
from tableclean.sim import TableTexture
from tableclean.vision import MarkerDetector, TableMarkers


@pytest.fixture(scope="module")
def robot() -> ICubArmModel:
    return ICubArmModel("right")


def test_plain_texture_covers_the_table_at_one_millimetre(robot: ICubArmModel) -> None:
    tex = TableTexture.plain(robot.workspace, seed=1)
    assert tex.image.shape == (500, 500, 3) and tex.texel_size == 0.001
    assert (tex.x_min, tex.x_max) == pytest.approx(robot.workspace.table_x)
    assert (tex.y_min, tex.y_max) == pytest.approx(robot.workspace.table_y)
    assert 3 < tex.image[..., 0].astype(float).std() < 20  # a grain, not a flat colour
    np.testing.assert_array_equal(TableTexture.plain(robot.workspace, seed=1).image, tex.image)  # seeded


def test_markers_are_drawn_upright_at_their_positions(robot: ICubArmModel) -> None:
    layout = TableMarkers.grid(robot.workspace)
    tex = TableTexture.plain(robot.workspace).with_markers(layout)
    found = MarkerDetector().detect(tex.image)
    assert [m.id for m in found] == list(layout.ids)
    for marker in found:
        centre_texel = marker.corners.mean(axis=0)
        np.testing.assert_allclose(centre_texel, tex.table_to_texels(layout.centre_of(marker.id)), atol=0.6)
        # ArUco's first corner is the marker's top-left: smallest x and smallest y of frame O
        np.testing.assert_allclose(
            marker.corners[0], tex.table_to_texels(layout.corners()[marker.id][0]), atol=1.0
        )


def test_marker_off_the_table_is_rejected(robot: ICubArmModel) -> None:
    layout = TableMarkers((0,), np.array([[-0.69, 0.0]]))
    with pytest.raises(SimulationError, match="does not fit on the table"):
        TableTexture.plain(robot.workspace).with_markers(layout)


def test_bad_texture_images_are_rejected() -> None:
    with pytest.raises(SimulationError, match="uint8"):
        TableTexture(np.zeros((10, 10, 3)), 0.0, 0.0)  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="positive"):
        TableTexture(np.zeros((10, 10, 3), np.uint8), 0.0, 0.0, texel_size=0.0)
