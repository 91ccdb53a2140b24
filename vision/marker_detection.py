"""ArUco marker detection in the robot's camera image, with ``cv2.aruco``.

The detector works on the raw (distorted) image, as the camera gives it, and
refines the corners to sub-pixel accuracy. The centre of a marker is then found
in the ideal (undistorted) image: the diagonals of a square meet at its centre
under any perspective, so undistorting the four corners and intersecting the
diagonals gives the ideal pixel of the marker centre exactly, unlike the mean
of the corners.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from tableclean.vision.pinhole_camera import PinholeCamera
from tableclean.vision.table_markers import ARUCO_DICTIONARY, aruco_dictionary

FloatArray = NDArray[np.float64]


class DetectedMarker(NamedTuple):
    """One ArUco marker found in an image.

    Attributes:
        id: the marker id in its dictionary.
        corners: (4, 2) corner pixels of the distorted image [px], ArUco order
            (top-left, top-right, bottom-right, bottom-left of the marker).
    """

    id: int
    corners: FloatArray

    def ideal_centre(self, camera: PinholeCamera) -> FloatArray:
        """(2,) the marker centre in the ideal (undistorted) image of ``camera`` [px].

        It is the intersection of the diagonals of the undistorted corners.
        """
        c = camera.undistort_points(self.corners)
        # line through c0, c2 and line through c1, c3, in homogeneous form
        d1 = np.cross(np.append(c[0], 1.0), np.append(c[2], 1.0))
        d2 = np.cross(np.append(c[1], 1.0), np.append(c[3], 1.0))
        p = np.cross(d1, d2)
        if abs(p[2]) < 1e-12:
            return np.asarray(c.mean(axis=0))
        return np.asarray(p[:2] / p[2])


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of :class:`MarkerDetector`.

    Attributes:
        dictionary: OpenCV ArUco dictionary name.
        min_perimeter_rate: smallest marker perimeter as a fraction of the image's
            larger side; 0.1 keeps markers down to 8 px a side at 320 x 240.
        subpixel: refine the corners to sub-pixel accuracy.
        ignored_margin: fraction of each bit cell left out when its bit is read;
            0.3 (OpenCV: 0.13) keeps the blur of 4 px cells from flipping bits.
    """

    dictionary: str = ARUCO_DICTIONARY
    min_perimeter_rate: float = 0.1
    subpixel: bool = True
    ignored_margin: float = 0.3


class MarkerDetector:
    """Finds the table markers in a camera image.

    Args:
        config: detector settings.
    """

    def __init__(self, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        params = cv2.aruco.DetectorParameters()
        params.minMarkerPerimeterRate = self.config.min_perimeter_rate
        params.perspectiveRemoveIgnoredMarginPerCell = self.config.ignored_margin
        if self.config.subpixel:
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
            params.cornerRefinementWinSize = 3
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(self.config.dictionary), params)

    def detect(self, image: NDArray[np.uint8]) -> list[DetectedMarker]:
        """All markers of the dictionary in ``image``, sorted by id.

        Args:
            image: (H, W, 3) RGB or (H, W) grey uint8 image; validate its size
                with :meth:`PinholeCamera.check_image` before.

        Returns:
            The detections; an id seen twice appears twice (the caller decides).
        """
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        corners, ids, _ = self._detector.detectMarkers(grey)
        if ids is None:
            return []
        found = [
            DetectedMarker(int(i), np.asarray(c, dtype=float).reshape(4, 2))
            for c, i in zip(corners, ids.ravel(), strict=True)
        ]
        return sorted(found, key=lambda m: m.id)
