"""The side-by-side figure of a table calibration: the virtual image before and after G.

Left: the robot image warped with H alone (eq. 1); right: with G H (eq. 4).
Green circles mark where the markers should be (eq. 3 of the positions the
hand measured), red crosses where the image puts them (X_v on the left,
G X_v on the right). The crop shows the table with a margin, enlarged with
nearest-neighbour so that single virtual pixels stay visible.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from tableclean.errors import ImageFormatError
from tableclean.vision.atomic_files import write_bytes_atomic
from tableclean.vision.homography import apply_homography
from tableclean.vision.table_calibration import TableCalibration
from tableclean.vision.virtual_camera import VirtualCamera

FloatArray = NDArray[np.float64]

#: Margin around the table in the crop [m].
CROP_MARGIN = 0.05
#: Enlargement of the virtual pixels in the figure.
SCALE = 3
_GREEN = (40, 200, 60)
_RED = (230, 40, 40)
_BANNER = 28


def calibration_figure(
    calibration: TableCalibration,
    virtual_camera: VirtualCamera,
    image: NDArray[np.uint8],
    view: int = 0,
) -> NDArray[np.uint8]:
    """Draw the before/after figure of one calibration view.

    Args:
        calibration: the result of :func:`~tableclean.vision.table_calibration.calibrate_table`.
        virtual_camera: the uncorrected virtual camera it was computed with.
        image: (H, W, 3) uint8 RGB robot image of view ``view``.
        view: which view of the calibration the image is.

    Returns:
        (rows, columns, 3) uint8 RGB figure.
    """
    q = calibration.views_q[view]
    plain = virtual_camera.with_correction(None)
    corrected = virtual_camera.with_correction(calibration.G)
    obs = calibration.observations
    here = obs.view == view
    panels = []
    for title, camera, points in (
        ("H only (eq. 1)", plain, obs.warped[here]),
        ("G H (eq. 4)", corrected, apply_homography(calibration.G, obs.warped[here])),
    ):
        errors = np.linalg.norm(points - obs.target[here], axis=1)
        panels.append(
            _panel(camera, image, q, points, obs.target[here], f"{title}: {np.mean(errors):.2f} px")
        )
    gap = np.full((panels[0].shape[0], 6, 3), 255, np.uint8)
    return np.hstack([panels[0], gap, panels[1]])


def _panel(
    camera: VirtualCamera,
    image: NDArray[np.uint8],
    q: FloatArray,
    found: FloatArray,
    target: FloatArray,
    title: str,
) -> NDArray[np.uint8]:
    virtual = camera.warp(image, q)
    if virtual.ndim == 2:
        virtual = np.repeat(virtual[..., None], 3, axis=2)
    ws, frame = camera.robot.workspace, camera.frame
    corners = np.array(
        [
            [ws.table_x[0] - CROP_MARGIN, ws.table_y[0] - CROP_MARGIN],
            [ws.table_x[1] + CROP_MARGIN, ws.table_y[1] + CROP_MARGIN],
        ]
    )
    (c0, r0), (c1, r1) = frame.table_to_pixels(corners)
    c0, r0 = max(0, int(np.floor(c0))), max(0, int(np.floor(r0)))
    c1, r1 = min(frame.width, int(np.ceil(c1))), min(frame.height, int(np.ceil(r1)))
    crop = cv2.resize(virtual[r0:r1, c0:c1], None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)
    crop = np.ascontiguousarray(crop)

    def to_crop(p: FloatArray) -> tuple[int, int]:
        return round((p[0] - c0 + 0.5) * SCALE - 0.5), round((p[1] - r0 + 0.5) * SCALE - 0.5)

    for t in target:
        cv2.circle(crop, to_crop(t), 3 * SCALE, _GREEN, 2, cv2.LINE_AA)
    for f in found:
        cv2.drawMarker(crop, to_crop(f), _RED, cv2.MARKER_CROSS, 4 * SCALE, 2, cv2.LINE_AA)
    banner = np.full((_BANNER, crop.shape[1], 3), 255, np.uint8)
    cv2.putText(banner, title, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([banner, crop])


def save_png(path: str | os.PathLike[str], rgb: NDArray[np.uint8]) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG, atomically."""
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ImageFormatError(f"OpenCV could not encode a PNG of shape {rgb.shape}")
    target = Path(path)
    write_bytes_atomic(target, data.tobytes())
    return target
