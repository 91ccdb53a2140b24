"""The before/after figure of a table calibration."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from tableclean.robots import ICubArmModel
from tableclean.sim import CalibrationWorld
from tableclean.vision import MarkerView, VirtualCamera, calibrate_table, calibration_figure, save_png


def test_figure_shows_both_panels_with_the_markers_drawn(tmp_path: Path) -> None:
    robot = ICubArmModel("right")
    world = CalibrationWorld(robot, -0.05)
    measured = world.measure_markers()
    q = robot.neutral()
    image = world.capture(q)
    virtual = VirtualCamera(robot, world.model_camera, -0.05)
    calibration = calibrate_table(
        virtual, [MarkerView(q, image)], dict(zip(measured.ids, measured.positions, strict=True))
    )
    figure = calibration_figure(calibration, virtual, image)
    height, width, _ = figure.shape
    assert figure.dtype == np.uint8 and width > 1.8 * height > 600
    left, right = figure[:, : width // 2], figure[:, width // 2 :]
    for panel in (left, right):  # green target circles and red crosses on both sides
        r, g, b = (panel[..., i].astype(int) for i in range(3))
        assert ((g > 150) & (r < 110) & (b < 130)).sum() > 50
        assert ((r > 180) & (g < 110) & (b < 110)).sum() > 50
    path = save_png(tmp_path / "figs" / "calibration.png", figure)
    written = cv2.imread(str(path))
    assert written is not None
    np.testing.assert_array_equal(cv2.cvtColor(written, cv2.COLOR_BGR2RGB), figure)
