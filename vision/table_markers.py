"""The ArUco markers laid on the table for the G correction (paper 1 eq. 4).

Paper 1 places four markers on the table and measures their 3-D positions by
putting the robot's hand on each. tableclean uses ArUco markers from OpenCV's
``DICT_4X4_50`` dictionary: 4 x 4 bits give the largest cells for a given
marker size, which matters at 320 x 240, where a 5 cm marker is about 25 px
wide at the table's distance.

The default layout puts six markers (more than four, so the fit is least
squares with outlier rejection) on a 3 x 2 grid over the band the arm in use
reaches, since the hand must touch each one. A marker is drawn axis-aligned:
its image x (left to right) runs along +y of frame O and its image y (top to
bottom) along +x, so it appears upright in the virtual image.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import CalibrationError, DegenerateMarkersError
from tableclean.robots.table_workspace import TableWorkspace

FloatArray = NDArray[np.float64]

#: ArUco dictionary of the table markers (OpenCV name).
ARUCO_DICTIONARY = "DICT_4X4_50"
#: Default marker side, black border included [m]: ~25 px wide in the iCub image
#: at 0.45 m, ~4 px per bit cell, enough for reliable decoding.
MARKER_SIDE = 0.05
#: Inset of the default grid from the edges of the reach band [m]: half a
#: marker plus a 2 cm margin, so the whole marker lies where the hand reaches.
GRID_INSET = 0.045
#: Two markers closer than this are duplicates [m]: under one marker side.
MIN_MARKER_SPACING = 0.01


def aruco_dictionary(name: str = ARUCO_DICTIONARY) -> cv2.aruco.Dictionary:
    """The OpenCV predefined ArUco dictionary called ``name`` (e.g. ``DICT_4X4_50``)."""
    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if not isinstance(code, int):
        names = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise CalibrationError(f"unknown ArUco dictionary {name!r}; available: {', '.join(names)}")
    return cv2.aruco.getPredefinedDictionary(code)


@dataclass(frozen=True)
class TableMarkers:
    """Where the ArUco markers lie on the table.

    Attributes:
        ids: (N,) marker ids of ``dictionary``, distinct.
        centres: (N, 2) nominal marker centres (x, y) in frame O [m].
        side: marker side, black border included [m].
        dictionary: OpenCV ArUco dictionary name.

    Raises:
        DegenerateMarkersError: duplicated ids or positions, ids outside the
            dictionary, or a non-positive side.
    """

    ids: tuple[int, ...]
    centres: FloatArray = field(repr=False)
    side: float = MARKER_SIDE
    dictionary: str = ARUCO_DICTIONARY

    def __post_init__(self) -> None:
        ids = tuple(int(i) for i in self.ids)
        centres = np.array(self.centres, dtype=float)
        if centres.shape != (len(ids), 2) or not np.isfinite(centres).all():
            raise DegenerateMarkersError(
                f"centres must be {len(ids)} finite (x, y) points [m], one per id; got shape {centres.shape}"
            )
        if len(set(ids)) != len(ids):
            raise DegenerateMarkersError(f"marker ids must be distinct; got {list(ids)}")
        size = int(aruco_dictionary(self.dictionary).bytesList.shape[0])
        if any(i < 0 or i >= size for i in ids):
            raise DegenerateMarkersError(f"{self.dictionary} has ids 0..{size - 1}; got {list(ids)}")
        if not (np.isfinite(self.side) and self.side > 0):
            raise DegenerateMarkersError(f"marker side must be positive [m]; got {self.side}")
        if len(ids) > 1:
            gaps = np.linalg.norm(centres[:, None] - centres[None], axis=-1) + np.eye(len(ids)) * 1e9
            if float(gaps.min()) < MIN_MARKER_SPACING:
                raise DegenerateMarkersError(
                    f"two markers are {gaps.min() * 100:.1f} cm apart, which is a duplicate; "
                    f"space them by at least {MIN_MARKER_SPACING * 100:.0f} cm"
                )
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "side", float(self.side))

    @classmethod
    def grid(
        cls,
        workspace: TableWorkspace,
        *,
        rows: int = 3,
        columns: int = 2,
        side: float = MARKER_SIDE,
        first_id: int = 0,
    ) -> TableMarkers:
        """A rows x columns grid over the workspace's reach band, ids from ``first_id``.

        Args:
            workspace: the table and the band the tool reaches.
            rows: markers along x (away from the robot).
            columns: markers along y.
            side: marker side [m].
            first_id: id of the first marker; the others follow in row-major order.
        """
        inset = GRID_INSET
        xs = np.linspace(workspace.reach_x[0] + inset, workspace.reach_x[1] - inset, rows)
        ys = np.linspace(workspace.reach_y[0] + inset, workspace.reach_y[1] - inset, columns)
        centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        ids = tuple(range(first_id, first_id + len(centres)))
        return cls(ids, centres, side)

    def __len__(self) -> int:
        return len(self.ids)

    def centre_of(self, marker_id: int) -> FloatArray:
        """(2,) nominal centre of one marker [m]."""
        return np.asarray(self.centres[self.ids.index(marker_id)])

    def corners(self) -> FloatArray:
        """(N, 4, 2) marker corners (x, y) [m] in ArUco order: top-left, top-right,
        bottom-right, bottom-left of the marker image, upright in the virtual image."""
        half = self.side / 2.0
        # image x -> +y of O, image y -> +x of O
        offsets = np.array([[-half, -half], [-half, half], [half, half], [half, -half]])
        return np.asarray(self.centres[:, None, :] + offsets[None])

    def subset(self, ids: Sequence[int]) -> TableMarkers:
        """The markers with the given ids, in that order."""
        return TableMarkers(
            tuple(ids), np.array([self.centre_of(i) for i in ids]), self.side, self.dictionary
        )

    def marker_image(self, marker_id: int, side_px: int) -> NDArray[np.uint8]:
        """(side_px, side_px) uint8 image of one marker (black border, white background bits)."""
        image = cv2.aruco.generateImageMarker(aruco_dictionary(self.dictionary), int(marker_id), int(side_px))
        return np.asarray(image, dtype=np.uint8)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values."""
        return {
            "ids": list(self.ids),
            "centres_m": self.centres.tolist(),
            "side_m": self.side,
            "dictionary": self.dictionary,
        }

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TableMarkers:
        """Inverse of :meth:`to_dict`."""
        expected = {"ids", "centres_m", "side_m", "dictionary"}
        if not isinstance(values, dict) or set(values) != expected:
            got = sorted(values) if isinstance(values, dict) else type(values).__name__
            raise DegenerateMarkersError(f"markers must have exactly the keys {sorted(expected)}; got {got}")
        return cls(
            tuple(values["ids"]),
            np.array(values["centres_m"], dtype=float),
            values["side_m"],
            values["dictionary"],
        )


def check_marker_positions(
    positions: ArrayLike, ids: Sequence[int], *, min_spread: float = 0.02
) -> FloatArray:
    """Check that measured marker positions can fix a homography.

    Args:
        positions: (N, 2) or (N, 3) marker positions [m].
        ids: (N,) their ids, for the messages.
        min_spread: smallest distance of the farthest marker from the best line
            through them all [m]; below it the markers are collinear.

    Returns:
        (N, 2) the (x, y) positions.

    Raises:
        DegenerateMarkersError: fewer than 4, duplicated ids or positions, or collinear.
    """
    pts = np.asarray(positions, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] != len(ids):
        raise DegenerateMarkersError(
            f"positions must be (N, 2) or (N, 3) with one row per id; got {pts.shape}"
        )
    xy = pts[:, :2]
    if len(ids) < 4:
        raise DegenerateMarkersError(f"G needs at least 4 markers; got {len(ids)} (ids {list(ids)})")
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if list(ids).count(i) > 1})
        raise DegenerateMarkersError(f"marker ids {dup} appear more than once; each marker must be unique")
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(len(ids)) * 1e9
    i, j = (int(k) for k in np.unravel_index(int(np.argmin(gaps)), gaps.shape))
    if gaps[i, j] < MIN_MARKER_SPACING:
        raise DegenerateMarkersError(
            f"markers {ids[i]} and {ids[j]} are {gaps[i, j] * 1000:.1f} mm apart: duplicated positions. "
            f"Markers must be at least {MIN_MARKER_SPACING * 100:.0f} cm apart."
        )
    centred = xy - xy.mean(axis=0)
    # distance of the points from their principal line: the second singular direction
    spread = float(np.max(np.abs(centred @ np.linalg.svd(centred, full_matrices=False)[2][1])))
    if spread < min_spread:
        raise DegenerateMarkersError(
            f"markers {list(ids)} are collinear (all within {spread * 1000:.1f} mm of one line); "
            "a homography needs markers spread over the table, no 3 of 4 on a line"
        )
    return np.asarray(xy)
