"""The ArUco marker layout on the table and the checks on measured marker positions."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.errors import DegenerateMarkersError
from tableclean.robots import ICubArmModel
from tableclean.vision import TableMarkers, check_marker_positions


@pytest.mark.parametrize("arm", ["right", "left"])
def test_default_grid_lies_inside_the_reach_band(arm: str) -> None:
    ws = ICubArmModel(arm).workspace
    layout = TableMarkers.grid(ws)
    assert len(layout) == 6 and layout.ids == (0, 1, 2, 3, 4, 5)
    corners = layout.corners().reshape(-1, 2)
    assert (corners[:, 0] >= ws.reach_x[0]).all() and (corners[:, 0] <= ws.reach_x[1]).all()
    assert (corners[:, 1] >= ws.reach_y[0]).all() and (corners[:, 1] <= ws.reach_y[1]).all()
    assert TableMarkers.from_dict(layout.to_dict()).to_dict() == layout.to_dict()


def test_marker_image_is_the_aruco_pattern() -> None:
    image = TableMarkers.grid(ICubArmModel("right").workspace).marker_image(3, 60)
    assert image.shape == (60, 60) and image.dtype == np.uint8
    assert image[:10].max() == 0 and set(np.unique(image)) == {0, 255}  # black border, binary bits


@pytest.mark.parametrize(
    ("ids", "centres", "match"),
    [
        ((0, 0), [[0, 0], [0.1, 0]], "distinct"),
        ((0, 1), [[0, 0], [0.001, 0]], "duplicate"),
        ((0, 99), [[0, 0], [0.1, 0]], "ids 0..49"),
    ],
)
def test_bad_layouts_are_rejected(ids: tuple[int, ...], centres: list[list[float]], match: str) -> None:
    with pytest.raises(DegenerateMarkersError, match=match):
        TableMarkers(ids, np.array(centres))


def test_marker_positions_must_fix_a_homography() -> None:
    square = np.array([[-0.4, -0.2], [-0.4, -0.05], [-0.25, -0.2], [-0.25, -0.05]])
    np.testing.assert_array_equal(check_marker_positions(square, [0, 1, 2, 3]), square)
    with pytest.raises(DegenerateMarkersError, match="at least 4"):
        check_marker_positions(square[:3], [0, 1, 2])
    with pytest.raises(DegenerateMarkersError, match="more than once"):
        check_marker_positions(square, [0, 1, 1, 3])
    with pytest.raises(DegenerateMarkersError, match="duplicated positions"):
        check_marker_positions(np.vstack([square[:3], square[:1] + 0.002]), [0, 1, 2, 3])
    line = np.column_stack(
        [np.linspace(-0.4, -0.2, 5), np.linspace(-0.2, -0.1, 5) + np.array([0, 0.003, 0, -0.002, 0])]
    )
    with pytest.raises(DegenerateMarkersError, match="collinear"):
        check_marker_positions(line, [0, 1, 2, 3, 4])
