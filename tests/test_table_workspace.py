"""The table workspace."""

from __future__ import annotations

import numpy as np

from tableclean.robots import ICubArmModel
from tableclean.robots.table_workspace import TableWorkspace


def test_reach_grid_spans_the_band_corner_to_corner() -> None:
    ws = TableWorkspace((-0.55, -0.05), (-0.25, 0.25), (-0.45, -0.20), (0.0, 0.25), (-0.1,))
    grid = ws.reach_grid(5)
    assert grid.shape == (25, 2)
    np.testing.assert_allclose(grid.min(axis=0), [-0.45, 0.0])
    np.testing.assert_allclose(grid.max(axis=0), [-0.20, 0.25])
    assert ws.contains(grid).all()
    assert not ws.contains(np.array([[0.2, 0.0], [-0.3, 0.4]])).any()


def test_icub_reach_bands_are_mirrored_and_on_the_table() -> None:
    right, left = ICubArmModel("right").workspace, ICubArmModel("left").workspace
    assert right.reach_y == (0.0, 0.25) and left.reach_y == (-0.25, 0.0)
    assert right.contains(right.reach_grid()).all() and left.contains(left.reach_grid()).all()
    # DESIGN.md: the table is 0.5 m x 0.5 m
    assert np.isclose(np.diff(right.table_x)[0], 0.5) and np.isclose(np.diff(right.table_y)[0], 0.5)
