"""All exceptions of tableclean, under one base class.

Every message says what was expected, what was got, and what to do.
"""

from __future__ import annotations


class TableCleanError(Exception):
    """Base class of every error raised by tableclean."""


class UnknownRobotError(TableCleanError, KeyError):
    """A robot name that tableclean has no model for."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else ""


class UnknownArmError(TableCleanError, ValueError):
    """An arm name other than ``right`` or ``left``."""


class UnknownFrameError(TableCleanError, KeyError):
    """A frame or joint name that the model does not have."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class JointValueError(TableCleanError, ValueError):
    """Joint values of the wrong length, not finite, or outside the limits."""


class RobotModelError(TableCleanError):
    """A robot description (URDF) that cannot be loaded or edited."""


class PlacementError(TableCleanError):
    """An inverse-kinematics solve that did not reach its target."""


class CameraModelError(TableCleanError, ValueError):
    """Camera intrinsics, distortion or an ``icubEyes.ini`` section that is missing or invalid."""


class ImageFormatError(TableCleanError, ValueError):
    """An image of the wrong size, number of channels or dtype."""


class TableNotInViewError(TableCleanError):
    """A posture in which the table plane is not in front of the camera: H is degenerate."""


class CalibrationError(TableCleanError):
    """The G correction (paper 1 eq. 4) cannot be computed from the markers given."""


class MarkerDetectionError(CalibrationError):
    """Too few table markers detected, or detected markers with no measured position."""


class DegenerateMarkersError(CalibrationError, ValueError):
    """Markers duplicated or collinear: they do not fix a homography."""


class CalibrationFileError(TableCleanError):
    """A calibration file that is missing, corrupt, or of another schema version."""


class SimulationError(TableCleanError, ValueError):
    """Invalid input to the simulated world: kinematic errors, textures, render settings."""


class TrajectoryInputError(TableCleanError, ValueError):
    """A trajectory, timing or table height that cannot be tracked as given."""


class OutOfReachError(TrajectoryInputError):
    """Trajectory points or a table height outside the robot's reachable workspace."""


class TrackingError(TableCleanError):
    """The tracking QP became infeasible; the motion stops at the last safe sample.

    Attributes:
        tick: index of the sample whose QP failed.
        q_safe: (n,) the last safe configuration [rad].
    """

    def __init__(self, message: str, tick: int, q_safe: object) -> None:
        super().__init__(message)
        self.tick = tick
        self.q_safe = q_safe


class UnsafeCommandError(TableCleanError):
    """A joint trajectory that fails the safety check; nothing of it is executed."""


class LearningInputError(TableCleanError, ValueError):
    """An array given to tableclean.learning with the wrong shape, dtype or values."""


class CovarianceError(LearningInputError):
    """A covariance matrix that is not symmetric positive definite."""


class NotFittedError(TableCleanError, RuntimeError):
    """A learning model used before ``fit`` was called."""


class ControlInputError(TableCleanError, ValueError):
    """A torque controller or contact simulation input of the wrong shape, not finite, or out of range."""


class InfeasibleQPError(TrackingError):
    """The torque-level force QP has no solution; the motion stops at the last configuration.

    Attributes:
        tick: index of the control tick whose QP failed (-1 at setup).
        q_safe: (n,) the configuration at that tick [rad], or None.
        status: the solver's status text.
    """

    def __init__(self, message: str, tick: int, status: str, q_safe: object = None) -> None:
        super().__init__(message, tick, q_safe)
        self.status = status


class SceneError(TableCleanError, ValueError):
    """A scene description (``sim/scene.py``) with an unknown, missing, mistyped or out-of-range field.

    Attributes:
        field: path of the bad value, for example ``dirt[2].points[5]``; empty for the whole file.
        problem: what was expected and what was got.
        source: the file it came from, or empty.
    """

    def __init__(self, field: str, problem: str, source: str = "") -> None:
        parts = [p for p in (source, field, problem) if p]
        super().__init__(": ".join(parts))
        self.field = field
        self.problem = problem
        self.source = source


class SceneVersionError(SceneError):
    """A scene file of another ``schema_version`` than this tableclean reads."""


class DatasetError(TableCleanError):
    """A demonstration data set that is missing, truncated, corrupt, locked, or not of the kind expected."""


class DatasetVersionError(DatasetError):
    """A data set file written with another ``schema_version`` than this tableclean reads."""


class DatasetChecksumError(DatasetError):
    """A demonstration (or a whole set) whose stored bytes do not match its SHA-256 checksum."""


class CheckpointError(TableCleanError):
    """A training checkpoint that is missing, truncated, corrupt, or not a tableclean planner."""


class CheckpointMismatchError(CheckpointError):
    """A checkpoint from another training config, or trained on a data set of another schema or checksum."""


class GenerationError(TableCleanError):
    """A data-set generation run that cannot go on.

    A count out of range, a file that holds more demos than asked for, or a demonstration
    whose teacher or tracker failed (the message names its index and seed).
    """


class ExperimentError(TableCleanError, ValueError):
    """An experiment run that cannot start: a trial count out of range or an unknown condition
    (an output path that is not a folder is an :class:`OutputPathError`)."""


class ViewerError(TableCleanError):
    """The viewer could not start, draw or reach its server, or a replay does not reproduce its run."""


class OutputPathError(TableCleanError, ValueError):
    """An output folder or file that cannot be written: a file where a folder is asked for, a
    folder under a file, or no permission to write there."""
