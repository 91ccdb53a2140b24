"""Simulated kinematic errors: the robot's true pose differs from its model.

Paper 1 (section II-A) corrects two kinds of constant error with G (eq. 4):
camera calibration errors (small errors in K) and constant forward-kinematic
errors. Here they are:

- joint encoder offsets: a joint's true angle is its encoder reading plus a
  constant offset, q_true = q_encoder + offset (1-3 degrees on a few joints).
  Offsets on free joints (torso, arm) move the hand and, for the torso, the
  camera; offsets on locked joints (neck, eyes) move only the camera;
- an intrinsics error: the true focal lengths are the model's times
  (1 + fx_error), (1 + fy_error), and the true principal point is shifted by
  (cx_error, cy_error) px.

The simulator renders with the true pose and the true camera; ``vision/``
computes H with the model and the model's camera, as on the real robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import SimulationError
from tableclean.robots.icub import ICubArmModel
from tableclean.vision.pinhole_camera import PinholeCamera

FloatArray = NDArray[np.float64]
_DEG = np.pi / 180.0
#: Largest encoder offset accepted [rad]: 10 deg; beyond it this is no longer a calibration error.
MAX_JOINT_OFFSET = 10 * _DEG
#: Largest relative focal-length error accepted: 20 %.
MAX_FOCAL_ERROR = 0.2


@dataclass(frozen=True)
class KinematicErrors:
    """Constant differences between the true robot and its model.

    Attributes:
        joint_offsets: joint name -> offset [rad], q_true = q_encoder + offset;
            free joints of the arm model or its locked ones (neck, eyes).
        fx_error: true fx = model fx (1 + fx_error).
        fy_error: true fy = model fy (1 + fy_error).
        cx_error: true cx = model cx + cx_error [px].
        cy_error: true cy = model cy + cy_error [px].
    """

    joint_offsets: Mapping[str, float] = field(default_factory=dict)
    fx_error: float = 0.0
    fy_error: float = 0.0
    cx_error: float = 0.0
    cy_error: float = 0.0

    def __post_init__(self) -> None:
        offsets = {str(k): float(v) for k, v in dict(self.joint_offsets).items()}
        for name, value in offsets.items():
            if not np.isfinite(value) or abs(value) > MAX_JOINT_OFFSET:
                raise SimulationError(
                    f"joint offset {name} = {value!r} rad must be finite and within "
                    f"±{MAX_JOINT_OFFSET:.3f} rad (10 deg)"
                )
        for name in ("fx_error", "fy_error"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or abs(value) > MAX_FOCAL_ERROR:
                raise SimulationError(f"{name} = {value!r} must be finite and within ±{MAX_FOCAL_ERROR}")
        for name in ("cx_error", "cy_error"):
            if not np.isfinite(float(getattr(self, name))):
                raise SimulationError(f"{name} must be finite [px]; got {getattr(self, name)!r}")
        object.__setattr__(self, "joint_offsets", offsets)

    @classmethod
    def none(cls) -> KinematicErrors:
        """No error: the model is the truth."""
        return cls()

    @classmethod
    def default_for(cls, arm: str) -> KinematicErrors:
        """The default errors of the simulated iCub (used by ``tableclean calibrate``).

        Encoder offsets: torso pitch +1.5 deg (moves camera and hand), neck pitch
        +2.5 deg and neck yaw -1.5 deg (a head mounted slightly off: camera only),
        the arm's shoulder pitch +1.5 deg (moves the hand that measures the
        markers); and fx +3 %, cy +2 px (a slightly wrong ``icubEyes.ini``).
        """
        prefix = "r" if arm == "right" else "l"
        return cls(
            {
                "torso_pitch": 1.5 * _DEG,
                "neck_pitch": 2.5 * _DEG,
                "neck_yaw": -1.5 * _DEG,
                f"{prefix}_shoulder_pitch": 1.5 * _DEG,
            },
            fx_error=0.03,
            cy_error=2.0,
        )

    def true_camera(self, model_camera: PinholeCamera) -> PinholeCamera:
        """The real lens, given the camera the model believes in."""
        return replace(
            model_camera,
            fx=model_camera.fx * (1.0 + self.fx_error),
            fy=model_camera.fy * (1.0 + self.fy_error),
            cx=model_camera.cx + self.cx_error,
            cy=model_camera.cy + self.cy_error,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values; offsets in degrees for reading."""
        return {
            "joint_offsets_deg": {k: float(np.rad2deg(v)) for k, v in self.joint_offsets.items()},
            "fx_error": self.fx_error,
            "fy_error": self.fy_error,
            "cx_error_px": self.cx_error,
            "cy_error_px": self.cy_error,
        }


class TrueKinematics:
    """The real robot behind an arm model: the model's kinematics at the true joint values.

    Args:
        model: the control model the software uses.
        errors: how the real robot differs from it.

    Raises:
        SimulationError: an offset names a joint the model neither moves nor locks.
    """

    def __init__(self, model: ICubArmModel, errors: KinematicErrors) -> None:
        known = set(model.joint_names) | set(model.locked)
        unknown = sorted(set(errors.joint_offsets) - known)
        if unknown:
            raise SimulationError(
                f"no joint {', '.join(unknown)} on the {model.name} model. Free joints: "
                f"{', '.join(model.joint_names)}; locked joints: {', '.join(model.locked)}"
            )
        self.model = model
        self.errors = errors
        self.offsets = np.array([errors.joint_offsets.get(n, 0.0) for n in model.joint_names])
        locked_offsets = {n: v for n, v in errors.joint_offsets.items() if n in model.locked}
        if locked_offsets:
            locked = {n: model.locked[n] + locked_offsets.get(n, 0.0) for n in model.locked}
            self.true_model = ICubArmModel(model.arm, locked)
        else:
            self.true_model = model

    def true_q(self, q_encoder: ArrayLike) -> FloatArray:
        """(n,) true joint values of an encoder reading [rad]."""
        return self.model.check_q(q_encoder, within_limits=False) + self.offsets

    def encoder_q(self, q_true: ArrayLike) -> FloatArray:
        """(n,) what the encoders read when the joints truly are at ``q_true`` [rad]."""
        return self.model.check_q(q_true, within_limits=False) - self.offsets

    def camera_pose(self, q_encoder: ArrayLike, eye: str = "right") -> FloatArray:
        """(4, 4) the true T_root_camera when the encoders read ``q_encoder``."""
        return self.true_model.camera_pose(self.true_q(q_encoder), eye)

    def tool_pose(self, q_encoder: ArrayLike) -> FloatArray:
        """(4, 4) the true T_root_tool when the encoders read ``q_encoder``."""
        return self.true_model.tool_pose(self.true_q(q_encoder))
