"""The table as a high-resolution top-view image: what the planar renderer projects.

The texture is aligned like the virtual image (paper 1 eq. 3): its columns run
along +y of frame O and its rows along +x. Texel (row r, column c) has its
centre at x = x_min + (r + 0.5) m, y = y_min + (c + 0.5) m, with m the metres
per texel (1 mm by default). The simulated-world issue draws dirt and
distractors into it; here it holds the table colour, a faint wood-like grain
and the ArUco calibration markers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import SimulationError
from tableclean.robots.table_workspace import TableWorkspace
from tableclean.vision.table_markers import TableMarkers

FloatArray = NDArray[np.float64]

#: Texture resolution [m per texel]: 1 mm, four times finer than the virtual image
#: (4.2 mm/px) and about twice the robot camera's finest footprint on the table.
TEXEL_SIZE = 0.001
#: Default table colour (RGB): a light beech top.
TABLE_RGB = (206, 184, 150)
#: Amplitude of the table grain (RGB levels): visible, but far below a marker's contrast.
GRAIN_AMPLITUDE = 10.0
#: White margin around each marker, as a fraction of its side: one bit cell of a
#: 4 x 4 ArUco marker (6 cells with the border), the quiet zone detection needs.
QUIET_ZONE = 1.0 / 6.0


@dataclass(frozen=True)
class TableTexture:
    """A top view of the table plane.

    Attributes:
        image: (rows, columns, 3) uint8 RGB; rows along +x, columns along +y.
        x_min: x of the texture's top edge [m].
        y_min: y of the texture's left edge [m].
        texel_size: metres per texel [m].
    """

    image: NDArray[np.uint8] = field(repr=False)
    x_min: float
    y_min: float
    texel_size: float = TEXEL_SIZE

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise SimulationError("texture image must be a (rows, columns, 3) uint8 RGB array")
        if min(img.shape[:2]) < 2:
            raise SimulationError(f"texture must be at least 2 x 2 texels; got {img.shape[:2]}")
        if not (np.isfinite(self.texel_size) and self.texel_size > 0):
            raise SimulationError(f"texel_size must be positive [m]; got {self.texel_size}")
        if not (np.isfinite(self.x_min) and np.isfinite(self.y_min)):
            raise SimulationError("texture origin must be finite [m]")

    @property
    def x_max(self) -> float:
        """x of the texture's bottom edge [m]."""
        return self.x_min + self.image.shape[0] * self.texel_size

    @property
    def y_max(self) -> float:
        """y of the texture's right edge [m]."""
        return self.y_min + self.image.shape[1] * self.texel_size

    @classmethod
    def plain(
        cls,
        workspace: TableWorkspace,
        *,
        rgb: tuple[int, int, int] = TABLE_RGB,
        grain: float = GRAIN_AMPLITUDE,
        texel_size: float = TEXEL_SIZE,
        seed: int = 0,
    ) -> TableTexture:
        """The table rectangle of ``workspace`` in one colour with a smooth grain.

        Args:
            workspace: gives the table rectangle [m].
            rgb: table colour.
            grain: amplitude of the grain [RGB levels]; 0 for a flat colour.
            texel_size: [m per texel].
            seed: seed of the grain.
        """
        rows = round((workspace.table_x[1] - workspace.table_x[0]) / texel_size)
        cols = round((workspace.table_y[1] - workspace.table_y[0]) / texel_size)
        rng = np.random.default_rng(seed)
        image = np.empty((rows, cols, 3), dtype=np.float32)
        image[:] = np.asarray(rgb, dtype=np.float32)
        if grain > 0:
            # Streaks along y (the grain of a wooden top): noise blurred 25 mm along
            # the grain and 3 mm across it, then normalised to unit spread.
            noise = rng.standard_normal((rows, cols)).astype(np.float32)
            noise = np.asarray(
                cv2.GaussianBlur(noise, (0, 0), sigmaX=25e-3 / texel_size, sigmaY=3e-3 / texel_size),
                np.float32,
            )
            noise /= max(float(noise.std()), 1e-9)
            image += grain * noise[..., None] * np.array([1.0, 0.9, 0.7], dtype=np.float32)
        return cls(
            np.clip(image, 0, 255).astype(np.uint8), workspace.table_x[0], workspace.table_y[0], texel_size
        )

    def table_to_texels(self, xy: ArrayLike) -> FloatArray:
        """(..., 2) table points (x, y) [m] -> (..., 2) texel coordinates (column, row)."""
        pts = np.asarray(xy, dtype=float)
        cols = (pts[..., 1] - self.y_min) / self.texel_size - 0.5
        rows = (pts[..., 0] - self.x_min) / self.texel_size - 0.5
        return np.stack([cols, rows], axis=-1)

    def with_markers(self, markers: TableMarkers) -> TableTexture:
        """A copy with the ArUco markers drawn, upright, each on a white quiet zone.

        Raises:
            SimulationError: a marker (with its margin) does not fit on the texture.
        """
        image = self.image.copy()
        side_px = round(markers.side / self.texel_size)
        margin = round(markers.side * QUIET_ZONE / self.texel_size)
        for marker_id, centre in zip(markers.ids, markers.centres, strict=True):
            col, row = self.table_to_texels(centre) + 0.5
            r0, c0 = round(row - side_px / 2), round(col - side_px / 2)
            if (
                r0 - margin < 0
                or c0 - margin < 0
                or r0 + side_px + margin > image.shape[0]
                or (c0 + side_px + margin > image.shape[1])
            ):
                raise SimulationError(
                    f"marker {marker_id} at {centre.round(3).tolist()} m does not fit on the table "
                    f"x [{self.x_min:.3f}, {self.x_max:.3f}], y [{self.y_min:.3f}, {self.y_max:.3f}] m"
                )
            image[r0 - margin : r0 + side_px + margin, c0 - margin : c0 + side_px + margin] = 255
            bits = markers.marker_image(marker_id, side_px)
            image[r0 : r0 + side_px, c0 : c0 + side_px] = bits[..., None]
        return TableTexture(image, self.x_min, self.y_min, self.texel_size)
