"""Seeded table paths for the control tests: a circle and a zig-zag wipe."""

from __future__ import annotations

import numpy as np

from tableclean.robots import RobotModel


def circle(robot: RobotModel, n: int = 200) -> np.ndarray:
    """A closed circle of radius 6 cm (iCub) or 8 cm (KUKA) in the middle of the reach band, (n, 2) [m]."""
    ws = robot.workspace
    cx, cy = np.mean(ws.reach_x), np.mean(ws.reach_y)
    radius = 0.06 if abs(cx) < 0.5 else 0.08
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return np.column_stack([cx + radius * np.cos(t), cy + radius * np.sin(t)])


def zigzag(robot: RobotModel, n: int = 200, passes: int = 3) -> np.ndarray:
    """A smooth zig-zag: 2 x passes strokes across the band while advancing along x, (n, 2) [m]."""
    ws = robot.workspace
    s = np.linspace(0.0, 1.0, n)
    x0, x1 = ws.reach_x[0] + 0.05, ws.reach_x[1] - 0.05
    y0, y1 = ws.reach_y[0] + 0.05, ws.reach_y[1] - 0.05
    x = x0 + (x1 - x0) * s
    y = y0 + (y1 - y0) * (0.5 - 0.5 * np.cos(2.0 * np.pi * passes * s))
    return np.column_stack([x, y])
