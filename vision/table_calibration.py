"""Table calibration: ArUco markers -> G (paper 1 eq. 4) -> a versioned JSON file.

:func:`calibrate_table` detects the markers in one or more robot-camera images,
warps their centres with H(q) of each view (eqs. 1-3), and fits G onto the eq. 3
pixels of the marker positions that the robot's hand measured
(:func:`~tableclean.vision.g_correction.fit_g_correction`). The result,
:class:`TableCalibration`, holds everything H and G need: the robot and arm,
the eye, the table height, the camera, the locked head posture, the views' q,
the marker positions, G, and the per-marker errors before and after.

The file format (``SCHEMA``, version :data:`SCHEMA_VERSION`) is JSON::

    {"schema": "tableclean.table_calibration", "version": 1,
     "robot": "iCub left arm", "arm": "left", "eye": "right", "table_height_m": -0.1,
     "camera": {"width": 320, ..., "p2": 0.0},
     "locked_joints_rad": {"neck_pitch": -0.61, ...},
     "G": [[...], [...], [...]],
     "markers": {"ids": [0, ...], "positions_m": [[x, y, z], ...]},
     "views_q_rad": [[...], ...],
     "observations": {"view": [...], "marker_id": [...], "warped_px": [[u, v], ...],
                      "target_px": [[u, v], ...], "inlier": [...],
                      "error_before_px": [...], "error_after_px": [...]},
     "created_utc": "2026-12-12T08:00:00Z"}

:meth:`TableCalibration.save` writes it atomically; :meth:`TableCalibration.load`
checks the schema, the version, every key, type and shape, and that G is
invertible, so a corrupt or old file is an error, never silent garbage.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import (
    CalibrationFileError,
    CameraModelError,
    DegenerateMarkersError,
    MarkerDetectionError,
)
from tableclean.robots.icub import ICubArmModel
from tableclean.robots.robot_model import RobotModel
from tableclean.vision.atomic_files import write_text_atomic
from tableclean.vision.g_correction import GCorrection, GCorrectionConfig, fit_g_correction
from tableclean.vision.homography import apply_homography
from tableclean.vision.marker_detection import MarkerDetector
from tableclean.vision.pinhole_camera import PinholeCamera
from tableclean.vision.table_markers import check_marker_positions
from tableclean.vision.virtual_camera import VirtualCamera

FloatArray = NDArray[np.float64]

SCHEMA = "tableclean.table_calibration"
#: Version of the calibration file format; :meth:`TableCalibration.load` reads only this one.
SCHEMA_VERSION = 1
_KEYS = {
    "schema",
    "version",
    "robot",
    "arm",
    "eye",
    "table_height_m",
    "camera",
    "locked_joints_rad",
    "G",
    "markers",
    "views_q_rad",
    "observations",
    "created_utc",
}
_OBSERVATION_KEYS = {
    "view",
    "marker_id",
    "warped_px",
    "target_px",
    "inlier",
    "error_before_px",
    "error_after_px",
}


@dataclass(frozen=True)
class MarkerView:
    """One robot-camera image of the marked table and the posture it was taken at.

    Attributes:
        q: (n,) encoder readings [rad].
        image: (H, W, 3) RGB or (H, W) grey uint8 camera image.
    """

    q: FloatArray
    image: NDArray[np.uint8] = field(repr=False)


class MarkerObservations(NamedTuple):
    """The marker centres of some views, before the G fit.

    Attributes:
        view: (M,) index of the view of each observation.
        marker_id: (M,) marker id.
        warped: (M, 2) X_v = H(q) x ideal centre [virtual px].
        target: (M, 2) X'_v, eq. 3 of the measured position [virtual px].
    """

    view: NDArray[np.int64]
    marker_id: NDArray[np.int64]
    warped: FloatArray
    target: FloatArray


@dataclass(frozen=True)
class TableCalibration:
    """Everything needed to rebuild the corrected virtual camera (paper 1 eqs. 1-4).

    Attributes:
        robot: the robot model's name (``iCub left arm``).
        arm: ``right`` or ``left``.
        eye: the camera used.
        table_height: h_t [m].
        camera: the camera model H was computed with.
        locked_joints: the model's locked joint values [rad] (the head posture).
        G: (3, 3) the eq. 4 correction, G[2, 2] = 1.
        marker_ids: (N,) the markers used.
        marker_positions: (N, 3) their measured positions [m].
        views_q: (V, n) the encoder readings of the views [rad].
        observations: the per-marker pixels of every view.
        inliers: (M,) which observations the fit kept.
        error_before: (M,) |X_v - X'_v| [virtual px].
        error_after: (M,) |G X_v - X'_v| [virtual px].
        created_utc: ISO 8601 time of the calibration.
    """

    robot: str
    arm: str
    eye: str
    table_height: float
    camera: PinholeCamera
    locked_joints: dict[str, float]
    G: FloatArray
    marker_ids: tuple[int, ...]
    marker_positions: FloatArray
    views_q: FloatArray
    observations: MarkerObservations
    inliers: NDArray[np.bool_]
    error_before: FloatArray
    error_after: FloatArray
    created_utc: str

    @property
    def mean_error_before(self) -> float:
        """Mean marker error of the inliers without G [virtual px]."""
        return float(np.mean(self.error_before[self.inliers]))

    @property
    def mean_error_after(self) -> float:
        """Mean marker error of the inliers with G [virtual px]."""
        return float(np.mean(self.error_after[self.inliers]))

    @property
    def outlier_ids(self) -> list[int]:
        """Ids of the markers with an observation rejected as an outlier."""
        return sorted({int(i) for i in self.observations.marker_id[~self.inliers]})

    def virtual_camera(self, robot: RobotModel) -> VirtualCamera:
        """The corrected virtual camera (eq. 4) for ``robot``.

        Raises:
            CalibrationFileError: ``robot`` is not the robot, arm or head posture
                this calibration was made with.
        """
        if robot.name != self.robot:
            raise CalibrationFileError(
                f"this calibration is for {self.robot!r}; got a model of {robot.name!r}. Calibrate that arm."
            )
        locked = getattr(robot, "locked", {})
        differ = [n for n, v in self.locked_joints.items() if abs(float(locked.get(n, np.nan)) - v) > 1e-9]
        if differ:
            raise CalibrationFileError(
                f"the robot's locked joints {', '.join(differ)} differ from the calibration's; "
                "G is valid only for the head posture it was computed at. Re-run tableclean calibrate."
            )
        return VirtualCamera(robot, self.camera, self.table_height, eye=self.eye, G=self.G)

    # --- files -------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The calibration as the JSON object of the file format (see the module docstring)."""
        obs = self.observations
        return {
            "schema": SCHEMA,
            "version": SCHEMA_VERSION,
            "robot": self.robot,
            "arm": self.arm,
            "eye": self.eye,
            "table_height_m": self.table_height,
            "camera": self.camera.to_dict(),
            "locked_joints_rad": dict(self.locked_joints),
            "G": self.G.tolist(),
            "markers": {"ids": list(self.marker_ids), "positions_m": self.marker_positions.tolist()},
            "views_q_rad": self.views_q.tolist(),
            "observations": {
                "view": obs.view.tolist(),
                "marker_id": obs.marker_id.tolist(),
                "warped_px": obs.warped.tolist(),
                "target_px": obs.target.tolist(),
                "inlier": self.inliers.tolist(),
                "error_before_px": self.error_before.tolist(),
                "error_after_px": self.error_after.tolist(),
            },
            "created_utc": self.created_utc,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the calibration as JSON, atomically (temporary file, then ``os.replace``)."""
        target = Path(path)
        write_text_atomic(target, json.dumps(self.to_dict(), indent=2) + "\n")
        return target

    @classmethod
    def from_dict(cls, data: Any, source: str = "calibration") -> TableCalibration:
        """Validate and read the JSON object of a calibration file.

        Raises:
            CalibrationFileError: wrong schema or version, a missing or unknown key,
                a value of the wrong type or shape, or a singular G.
        """
        if not isinstance(data, dict):
            raise CalibrationFileError(f"{source}: expected a JSON object; got {type(data).__name__}")
        if data.get("schema") != SCHEMA:
            raise CalibrationFileError(
                f"{source}: not a tableclean table calibration (schema {data.get('schema')!r})"
            )
        version = data.get("version")
        if version != SCHEMA_VERSION:
            raise CalibrationFileError(
                f"{source}: calibration file version {version!r}; this tableclean reads version "
                f"{SCHEMA_VERSION}. Re-run `tableclean calibrate` to write a current file."
            )
        missing, unknown = sorted(_KEYS - set(data)), sorted(set(data) - _KEYS)
        if missing or unknown:
            raise CalibrationFileError(f"{source}: missing keys {missing}, unknown keys {unknown}")
        for key in ("robot", "arm", "eye", "created_utc"):
            if not isinstance(data[key], str):
                raise CalibrationFileError(f"{source}: {key} must be a string; got {data[key]!r}")
        height = _number(data["table_height_m"], "table_height_m", source)
        try:
            camera = PinholeCamera.from_dict(data["camera"])
        except (CameraModelError, TypeError) as exc:
            raise CalibrationFileError(f"{source}: camera: {exc}") from exc
        locked = data["locked_joints_rad"]
        if not isinstance(locked, dict):
            raise CalibrationFileError(f"{source}: locked_joints_rad must be an object of joint -> rad")
        locked_values = {str(k): _number(v, f"locked_joints_rad.{k}", source) for k, v in locked.items()}
        G = _array(data["G"], (3, 3), "G", source)
        if abs(np.linalg.det(G)) < 1e-12:
            raise CalibrationFileError(
                f"{source}: G is singular; the file is corrupt. Re-run tableclean calibrate."
            )
        markers = data["markers"]
        if not isinstance(markers, dict) or set(markers) != {"ids", "positions_m"}:
            raise CalibrationFileError(f"{source}: markers must have exactly the keys ids, positions_m")
        ids = _int_list(markers["ids"], "markers.ids", source)
        positions = _array(markers["positions_m"], (len(ids), 3), "markers.positions_m", source)
        views = np.asarray(_array(data["views_q_rad"], None, "views_q_rad", source))
        if views.ndim != 2 or views.shape[0] < 1:
            raise CalibrationFileError(f"{source}: views_q_rad must be a non-empty list of joint vectors")
        obs = data["observations"]
        if not isinstance(obs, dict) or set(obs) != _OBSERVATION_KEYS:
            raise CalibrationFileError(
                f"{source}: observations must have exactly the keys {sorted(_OBSERVATION_KEYS)}"
            )
        view = np.array(_int_list(obs["view"], "observations.view", source), dtype=np.int64)
        m = len(view)
        marker_id = np.array(_int_list(obs["marker_id"], "observations.marker_id", source), dtype=np.int64)
        if len(marker_id) != m or (m and (view.min() < 0 or view.max() >= len(views))):
            raise CalibrationFileError(f"{source}: observations.view and marker_id must match the views")
        inlier = obs["inlier"]
        if not isinstance(inlier, list) or len(inlier) != m or not all(isinstance(b, bool) for b in inlier):
            raise CalibrationFileError(f"{source}: observations.inlier must be {m} booleans")
        observations = MarkerObservations(
            view,
            marker_id,
            _array(obs["warped_px"], (m, 2), "observations.warped_px", source),
            _array(obs["target_px"], (m, 2), "observations.target_px", source),
        )
        return cls(
            robot=data["robot"],
            arm=data["arm"],
            eye=data["eye"],
            table_height=height,
            camera=camera,
            locked_joints=locked_values,
            G=G / G[2, 2] if abs(G[2, 2]) > 1e-12 else G,
            marker_ids=tuple(ids),
            marker_positions=positions,
            views_q=views,
            observations=observations,
            inliers=np.array(inlier, dtype=bool),
            error_before=_array(obs["error_before_px"], (m,), "observations.error_before_px", source),
            error_after=_array(obs["error_after_px"], (m,), "observations.error_after_px", source),
            created_utc=data["created_utc"],
        )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TableCalibration:
        """Read and validate a calibration file written by :meth:`save`.

        Raises:
            CalibrationFileError: unreadable, not JSON (corrupt or truncated), or
                invalid (see :meth:`from_dict`).
        """
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise CalibrationFileError(f"cannot read the calibration file {path}: {exc}") from exc
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CalibrationFileError(
                f"{path} is not valid JSON ({exc}); the file is corrupt or truncated. "
                "Re-run tableclean calibrate."
            ) from exc
        return cls.from_dict(data, str(path))


def _number(value: Any, name: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise CalibrationFileError(f"{source}: {name} must be a finite number; got {value!r}")
    return float(value)


def _int_list(value: Any, name: str, source: str) -> list[int]:
    if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise CalibrationFileError(f"{source}: {name} must be a list of integers")
    return [int(v) for v in value]


def _array(value: Any, shape: tuple[int, ...] | None, name: str, source: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CalibrationFileError(f"{source}: {name} must be numbers: {exc}") from exc
    if shape is not None and arr.shape != shape:
        raise CalibrationFileError(f"{source}: {name} must have shape {shape}; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise CalibrationFileError(f"{source}: {name} must be finite")
    return arr


def observe_markers(
    virtual_camera: VirtualCamera,
    views: Sequence[MarkerView],
    marker_positions: Mapping[int, ArrayLike],
    detector: MarkerDetector | None = None,
) -> MarkerObservations:
    """Detect the markers of every view and pair X_v = H(q) X_r with X'_v (eqs. 1-3).

    H is the uncorrected eq. 1 homography, whatever G ``virtual_camera`` holds;
    markers without a measured position are ignored.

    Args:
        virtual_camera: the robot, camera and table height.
        views: the images and their postures.
        marker_positions: marker id -> (2,) or (3,) measured position [m].
        detector: the ArUco detector; default settings if not given.

    Raises:
        ImageFormatError: an image of the wrong size or type.
        TableNotInViewError: a view's posture does not see the table.
        DegenerateMarkersError: a marker id found twice in one view.
    """
    detector = detector or MarkerDetector()
    camera, frame = virtual_camera.camera, virtual_camera.frame
    rows: list[tuple[int, int, FloatArray, FloatArray]] = []
    for k, view in enumerate(views):
        camera.check_image(view.image, name=f"image of view {k}")
        H = virtual_camera.homography_inputs(view.q).H_virtual_robotcam
        found = detector.detect(view.image)
        ids = [m.id for m in found]
        twice = sorted({i for i in ids if ids.count(i) > 1})
        if twice:
            raise DegenerateMarkersError(
                f"marker ids {twice} were detected more than once in view {k}; "
                "each table marker must be unique"
            )
        for marker in found:
            if marker.id not in marker_positions:
                continue
            warped = apply_homography(H, marker.ideal_centre(camera)[None])[0]
            position = np.asarray(marker_positions[marker.id], dtype=float)
            rows.append((k, marker.id, warped, frame.table_to_pixels(position[:2])))
    if not rows:
        return MarkerObservations(
            np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        )
    return MarkerObservations(
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows], dtype=np.int64),
        np.array([r[2] for r in rows]),
        np.array([r[3] for r in rows]),
    )


def calibrate_table(
    virtual_camera: VirtualCamera,
    views: Sequence[MarkerView],
    marker_positions: Mapping[int, ArrayLike],
    *,
    detector: MarkerDetector | None = None,
    config: GCorrectionConfig | None = None,
) -> TableCalibration:
    """Compute G from marked-table images (paper 1 eq. 4) and record the calibration.

    Args:
        virtual_camera: the robot (an :class:`~tableclean.robots.ICubArmModel`),
            the camera model and h_t; its own G is ignored.
        views: one or more images with their encoder readings.
        marker_positions: marker id -> (3,) position the hand measured [m].
        detector: the ArUco detector.
        config: the G fit's settings.

    Returns:
        The calibration; nothing is written (call :meth:`TableCalibration.save`).

    Raises:
        MarkerDetectionError: fewer than 4 distinct measured markers detected.
        DegenerateMarkersError: markers duplicated or collinear.
        ImageFormatError, TableNotInViewError: see :func:`observe_markers`.
        CalibrationError: no consistent G (too many outliers).
    """
    if not views:
        raise MarkerDetectionError("calibrate_table needs at least one view (an image and its q)")
    obs = observe_markers(virtual_camera, views, marker_positions, detector)
    seen = sorted({int(i) for i in obs.marker_id})
    if len(seen) < 4:
        raise MarkerDetectionError(
            f"found {len(seen)} of the measured markers ({seen}) in {len(views)} image(s); "
            "G needs at least 4. "
            f"Measured markers: {sorted(marker_positions)}. Check that they are in view and well lit."
        )
    check_marker_positions(np.array([np.asarray(marker_positions[i], dtype=float)[:2] for i in seen]), seen)
    fit: GCorrection = fit_g_correction(obs.warped, obs.target, config)
    robot = virtual_camera.robot
    return TableCalibration(
        robot=robot.name,
        arm=robot.arm if isinstance(robot, ICubArmModel) else "right",
        eye=virtual_camera.eye,
        table_height=virtual_camera.table_height,
        camera=virtual_camera.camera,
        locked_joints={k: float(v) for k, v in getattr(robot, "locked", {}).items()},
        G=fit.G,
        marker_ids=tuple(seen),
        marker_positions=np.array([_as_xyz(marker_positions[i], virtual_camera.table_height) for i in seen]),
        views_q=np.array([robot.check_q(v.q, within_limits=False) for v in views]),
        observations=obs,
        inliers=fit.inliers,
        error_before=fit.error_before,
        error_after=fit.error_after,
        created_utc=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    )


def _as_xyz(position: ArrayLike, table_height: float) -> FloatArray:
    p = np.asarray(position, dtype=float)
    return np.append(p[:2], table_height) if p.shape == (2,) else p


def marker_errors(
    virtual_camera: VirtualCamera,
    views: Sequence[MarkerView],
    marker_positions: Mapping[int, ArrayLike],
    detector: MarkerDetector | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Marker errors without and with ``virtual_camera``'s G, for checking a calibration.

    Args:
        virtual_camera: the corrected virtual camera.
        views: images at any postures (H is recomputed for each).
        marker_positions: marker id -> measured position [m].
        detector: the ArUco detector.

    Returns:
        (M,) |X_v - X'_v| and (M,) |G X_v - X'_v| of every detected marker [virtual px].
    """
    obs = observe_markers(virtual_camera, views, marker_positions, detector)
    before = np.linalg.norm(obs.warped - obs.target, axis=1)
    after = np.linalg.norm(apply_homography(virtual_camera.G, obs.warped) - obs.target, axis=1)
    return before, after
