"""Speed of the virtual camera; prints one JSON object.

- ``remap_ms``: median time of the single ``cv2.remap`` that undistorts a 320 x 240
  RGB robot image and warps it into the virtual image with G H (maps cached per
  posture), against ``two_step_ms``: ``cv2.undistort`` followed by
  ``cv2.warpPerspective`` with the same H, in the same run. ``remap_speedup`` is
  two_step_ms / remap_ms (target >= 1.5, and remap_ms < 0.5).
- ``homography_ms``: median time to compute H for a new q (forward kinematics,
  eq. 2 projection of the four table corners, view check, DLT).
- ``maps_ms``: median time to build the remap maps for a new q (H included; a cache miss).
- ``warp_max_px``: largest distance between the two paths' mappings of a pixel grid
  inside the table [virtual px], to show they compute the same image.

    python benchmarks/bench_vision.py
"""

from __future__ import annotations

import json

import cv2
import numpy as np

from tableclean.robots import ICubArmModel
from tableclean.sim import CalibrationWorld
from tableclean.vision import VirtualCamera, apply_homography

from timing import median_ms

DEG = np.pi / 180


def main() -> None:
    cv2.setNumThreads(1)  # the same single core for both paths
    robot = ICubArmModel("right")
    world = CalibrationWorld(robot, -0.10)
    q = robot.neutral()
    image = world.capture(q)
    virtual = VirtualCamera(robot, world.model_camera, -0.10)
    camera = virtual.camera
    H = virtual.H_virtual_robotcam(q)
    virtual.warp(image, q)  # build and cache the maps

    remap = median_ms(lambda: virtual.warp(image, q), 2000)

    def two_step() -> np.ndarray:
        undistorted = cv2.undistort(image, camera.K, camera.dist_coeffs)
        return np.asarray(cv2.warpPerspective(undistorted, H, virtual.frame.size, flags=cv2.INTER_LINEAR))

    two = median_ms(two_step, 500)
    rng = np.random.default_rng(0)
    postures = [np.concatenate([rng.uniform([0, -5, -10], [15, 5, 10]) * DEG, q[3:]]) for _ in range(300)]
    it = iter(postures)
    homography = median_ms(lambda: virtual.homography_inputs(next(it)), 300)
    it_maps = iter(postures)
    maps = median_ms(lambda: virtual.remap_maps(next(it_maps)), 100)  # every posture new: a cache miss

    # both paths send a table pixel to the same place
    cols, rows = np.meshgrid(np.arange(110, 210, 5.0), np.arange(120, 220, 5.0))
    grid = np.column_stack([cols.ravel(), rows.ravel()]).astype(np.float32)
    m = virtual.remap_maps(q)
    map_x, map_y = cv2.convertMaps(m.map_xy, m.map_frac, cv2.CV_32FC1)
    ours = np.column_stack(
        [
            map_x[grid[:, 1].astype(int), grid[:, 0].astype(int)],
            map_y[grid[:, 1].astype(int), grid[:, 0].astype(int)],
        ]
    )
    ref = camera.distort_points(apply_homography(np.linalg.inv(H), grid))
    print(
        json.dumps(
            {
                "remap_ms": round(remap, 4),
                "two_step_ms": round(two, 4),
                "remap_speedup": round(two / remap, 2),
                "homography_ms": round(homography, 4),
                "maps_ms": round(maps, 3),
                "warp_max_px": round(float(np.abs(ours - ref).max()), 4),
            }
        )
    )


if __name__ == "__main__":
    main()
