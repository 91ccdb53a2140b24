"""RGB segmentation of dirt in a virtual image, for paper 1's metrics (section III-D).

Paper 1 measures the dirty area left (marker scribbles) and the centroid of the
lentils by colour segmentation of the virtual camera image. Here a blob of
dirt starts where a pixel's colour differs enough from the table's, and takes
in the neighbouring pixels that are at least half covered by it. The table colour is the
per-channel median over the table pixels (most of the table is clean), and the
difference is measured on the ratio pixel / table colour, channel by channel,
as |log ratio|: a change of illumination intensity or colour multiplies every
channel of table and dirt alike, so the ratio, and the mask, do not change.

Areas convert to m^2 and centroids to table metres through eq. 3: one virtual
pixel is (1 / h)^2 m^2, with h = 240 px/m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import ImageFormatError
from tableclean.vision.virtual_camera import VIRTUAL_FRAME, VirtualImageFrame

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SegmentationConfig:
    """Settings of :class:`DirtSegmenter`.

    Attributes:
        threshold: smallest max-over-channels |log(pixel / table colour)| of a dirt seed;
            0.3 is a 35 % change in one channel, above the table's grain (under
            10 %) and below any marker ink or lentil against a light top.
        min_blob_px: connected dirt blobs smaller than this are noise and dropped
            [virtual px]; 2 keeps a single 7 mm lentil (about 3 px at 4.2 mm/px).
        black_level: pixels darker than this in every channel are outside the
            camera's view (the warp's fill) and not table [0-255].
    """

    threshold: float = 0.3
    min_blob_px: int = 2
    black_level: int = 3


class DirtSegmentation(NamedTuple):
    """The dirt found in one virtual image.

    Attributes:
        mask: (H, W) bool, dirt pixels.
        table_mask: (H, W) bool, the table pixels examined.
        table_rgb: (3,) the estimated table colour.
        dirty_fraction: dirt pixels / table pixels, in [0, 1].
        dirty_area: dirty area [m^2].
        centroid_px: (2,) (column, row) of the dirt's centroid [px]; nan if no dirt.
        centroid_m: (2,) (x, y) of the centroid in frame O [m]; nan if no dirt.
    """

    mask: NDArray[np.bool_]
    table_mask: NDArray[np.bool_]
    table_rgb: FloatArray
    dirty_fraction: float
    dirty_area: float
    centroid_px: FloatArray
    centroid_m: FloatArray


class DirtSegmenter:
    """Colour segmentation of a virtual image against the table's colour.

    Args:
        config: thresholds.
        frame: the virtual image (eq. 3), for metres.
    """

    def __init__(
        self, config: SegmentationConfig | None = None, frame: VirtualImageFrame = VIRTUAL_FRAME
    ) -> None:
        self.config = config or SegmentationConfig()
        self.frame = frame

    def _half_coverage(
        self, seeds: NDArray[np.bool_], contrast: FloatArray, table: NDArray[np.bool_]
    ) -> NDArray[np.bool_]:
        """Grow each seed blob to the pixels that are at least half dirt.

        A pixel on a blob's edge mixes dirt and table; its linear contrast
        max_c |pixel_c / table_c - 1| is the dirt's contrast times the covered
        fraction. A pixel counts when that fraction is at least 1/2, the
        blob's contrast being the 90th percentile over its seed pixels, so the
        area is unbiased by the blur of the edge.
        """
        count, labels, stats, _ = cv2.connectedComponentsWithStats(seeds.astype(np.uint8), connectivity=8)
        dirt = np.zeros_like(seeds)
        h, w = seeds.shape
        for label in range(1, count):
            if stats[label, cv2.CC_STAT_AREA] < self.config.min_blob_px:
                continue
            x0, y0 = max(0, stats[label, cv2.CC_STAT_LEFT] - 1), max(0, stats[label, cv2.CC_STAT_TOP] - 1)
            x1 = min(w, stats[label, cv2.CC_STAT_LEFT] + stats[label, cv2.CC_STAT_WIDTH] + 1)
            y1 = min(h, stats[label, cv2.CC_STAT_TOP] + stats[label, cv2.CC_STAT_HEIGHT] + 1)
            blob = labels[y0:y1, x0:x1] == label
            near = (
                cv2.dilate(blob.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
                & table[y0:y1, x0:x1]
            )
            full = float(np.percentile(contrast[y0:y1, x0:x1][blob], 90))
            dirt[y0:y1, x0:x1] |= near & (contrast[y0:y1, x0:x1] >= 0.5 * full)
        return dirt

    def segment(
        self,
        image: NDArray[np.uint8],
        table_mask: ArrayLike | None = None,
        table_rgb: ArrayLike | None = None,
    ) -> DirtSegmentation:
        """Find the dirt on the table.

        Args:
            image: (H, W, 3) uint8 RGB virtual image.
            table_mask: (H, W) bool, which pixels are table; default every pixel
                the camera sees (not the warp's black fill).
            table_rgb: (3,) the clean table's colour in this image; default the
                per-channel median over ``table_mask``.

        Raises:
            ImageFormatError: not an (H, W, 3) uint8 image of the frame's size, or
                a table mask of another shape, or an empty table.
        """
        if (
            not isinstance(image, np.ndarray)
            or image.dtype != np.uint8
            or image.ndim != 3
            or image.shape[2] != 3
        ):
            raise ImageFormatError("the virtual image must be an (H, W, 3) uint8 RGB array")
        if image.shape[:2] != (self.frame.height, self.frame.width):
            raise ImageFormatError(
                f"the virtual image must be {self.frame.width} x {self.frame.height} px; "
                f"got {image.shape[1]} x {image.shape[0]}"
            )
        if table_mask is None:
            table = np.any(image > self.config.black_level, axis=2)
        else:
            table = np.asarray(table_mask, dtype=bool)
            if table.shape != image.shape[:2]:
                raise ImageFormatError(f"table_mask must have shape {image.shape[:2]}; got {table.shape}")
        if not table.any():
            raise ImageFormatError("the table mask is empty: no table pixel to segment")
        pixels = image.astype(np.float64)
        reference = (
            np.median(pixels[table], axis=0)
            if table_rgb is None
            else np.asarray(table_rgb, dtype=float).reshape(3)
        )
        # +1 keeps the ratio finite on black ink; the same offset on both sides keeps it fair
        ratio = (pixels + 1.0) / (reference + 1.0)
        seeds = (np.abs(np.log(ratio)).max(axis=2) > self.config.threshold) & table
        dirt = self._half_coverage(seeds, np.abs(ratio - 1.0).max(axis=2), table)
        n_dirt = int(dirt.sum())
        px_area = 1.0 / self.frame.pixels_per_metre**2
        if n_dirt:
            rows, cols = np.nonzero(dirt)
            centroid_px = np.array([cols.mean(), rows.mean()])
            centroid_m = self.frame.pixels_to_table(centroid_px)
        else:
            centroid_px = centroid_m = np.full(2, np.nan)
        return DirtSegmentation(
            dirt,
            table,
            reference,
            n_dirt / int(table.sum()),
            n_dirt * px_area,
            centroid_px,
            np.asarray(centroid_m),
        )
