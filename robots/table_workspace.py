"""The table area a robot works on: the table rectangle and the band its tool reaches."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class TableWorkspace:
    """A horizontal table and the part of it that the tool reaches.

    All values are in the robot's root frame [m].

    Attributes:
        table_x: (x_min, x_max) of the table rectangle.
        table_y: (y_min, y_max) of the table rectangle.
        reach_x: (x_min, x_max) of the band the tool reaches on the table.
        reach_y: (y_min, y_max) of that band.
        heights: table heights z = h_t the robot is used at, lowest first.
    """

    table_x: tuple[float, float]
    table_y: tuple[float, float]
    reach_x: tuple[float, float]
    reach_y: tuple[float, float]
    heights: tuple[float, ...]

    def reach_grid(self, n: int = 5) -> NDArray[np.float64]:
        """An n x n grid of (x, y) points over the reach band, shape (n * n, 2) [m]."""
        xs = np.linspace(*self.reach_x, n)
        ys = np.linspace(*self.reach_y, n)
        return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)

    def contains(self, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which points (N, 2) [m] lie on the table rectangle, shape (N,)."""
        x, y = xy[..., 0], xy[..., 1]
        return (
            (x >= self.table_x[0]) & (x <= self.table_x[1]) & (y >= self.table_y[0]) & (y <= self.table_y[1])
        )
