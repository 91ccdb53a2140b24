"""ArUco detection in the robot camera image and the ideal marker centres."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.robots import ICubArmModel
from tableclean.sim import PlanarRenderer, TableTexture
from tableclean.vision import DetectorConfig, MarkerDetector, PinholeCamera, TableMarkers


@pytest.mark.parametrize(("arm", "height"), [("right", -0.05), ("left", -0.10), ("left", -0.15)])
def test_every_marker_is_found_and_its_ideal_centre_is_the_projected_centre(arm: str, height: float) -> None:
    robot = ICubArmModel(arm)
    layout = TableMarkers.grid(robot.workspace)
    renderer = PlanarRenderer(TableTexture.plain(robot.workspace).with_markers(layout), height)
    camera = PinholeCamera()
    T = robot.camera_pose(robot.neutral())
    found = MarkerDetector().detect(renderer.render_camera(T, camera))
    assert [m.id for m in found] == list(layout.ids)
    for marker in found:
        centre = np.append(layout.centre_of(marker.id), height)
        expected = camera.project(((centre - T[:3, 3]) @ T[:3, :3])[None], distort=False)[0]
        # sub-pixel corners of a ~20 px marker, stretched up to 1.5x by the undistortion near the edges
        assert np.linalg.norm(marker.ideal_centre(camera) - expected) < 0.8


def test_no_markers_in_a_plain_image() -> None:
    assert MarkerDetector().detect(np.full((240, 320, 3), 128, np.uint8)) == []
    assert MarkerDetector(DetectorConfig(subpixel=False)).detect(np.zeros((240, 320), np.uint8)) == []
