"""The one robot interface that the iCub arms and the KUKA LWR4+ both satisfy.

A :class:`RobotModel` is a fixed-base kinematic tree loaded from URDF text, with a
tool frame, optional camera frames, joint limits and the table it works on. The
rest of tableclean uses only this interface and never branches on the robot name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import placo
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import JointValueError, RobotModelError, UnknownFrameError
from tableclean.robots.table_workspace import TableWorkspace

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, each of shape (n,), in the model's joint order.

    Attributes:
        lower: lower position limit [rad].
        upper: upper position limit [rad].
        velocity: velocity limit, symmetric [rad/s].
        effort: torque limit, symmetric [N m].
        acceleration: acceleration limit for commanded trajectories, symmetric [rad/s^2].
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    effort: FloatArray
    acceleration: FloatArray


class LinearInequalities(NamedTuple):
    """Joint-space inequalities A q <= b, in the model's joint order.

    Attributes:
        A: (m, n) rows act on q [rad].
        b: (m,) right-hand side [rad].
        names: (m,) what each row is, for messages.
    """

    A: FloatArray
    b: FloatArray
    names: tuple[str, ...]

    def violation(self, q: FloatArray) -> FloatArray:
        """How far each row is violated at (..., n) joint values, shape (..., m); <= 0 is satisfied."""
        return np.asarray(q @ self.A.T - self.b, dtype=float)


class RobotModel:
    """A fixed-base arm model from URDF text, usable by pinocchio and placo.

    Args:
        urdf: URDF text; mesh paths must already be absolute.
        name: robot name, for messages.
        tool_frame: the frame that touches the table (sponge or brush).
        camera_frames: eye name -> camera frame (optical z forward, x right, y down).
        workspace: the table this robot works on.
        neutral: (n,) a configuration inside the limits [rad].
        joint_inequalities: extra joint-space limits A q <= b (the iCub's shoulder
            cable constraints); none by default.
        acceleration_limit: [rad/s^2], one for all joints or (n,); URDF has none.
        clearance_frames: frames that must keep clear of the table wherever they pass over
            it (:func:`~tableclean.control.command_safety.check_table_clearance`): the iCub's
            idle arm, which the torso carries along; none by default.
    """

    def __init__(
        self,
        urdf: str,
        *,
        name: str,
        tool_frame: str,
        camera_frames: Mapping[str, str],
        workspace: TableWorkspace,
        neutral: Sequence[float] | FloatArray,
        joint_inequalities: LinearInequalities | None = None,
        acceleration_limit: float | Sequence[float] = 10.0,
        clearance_frames: Sequence[str] = (),
    ) -> None:
        try:
            self.model: pin.Model = pin.buildModelFromXML(urdf)
        except (RuntimeError, ValueError) as exc:
            raise RobotModelError(f"pinocchio cannot load the {name} URDF: {exc}") from exc
        if self.model.nq != self.model.nv:
            raise RobotModelError(
                f"{name}: only revolute joints are supported, got nq={self.model.nq}, nv={self.model.nv}"
            )
        self.urdf = urdf
        self.name = name
        self.data: pin.Data = self.model.createData()
        # frames[0] is pinocchio's "universe"; frames[1] is the URDF's root link.
        self.root_frame: str = self.model.frames[1].name
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.limits = JointLimits(
            lower=np.array(self.model.lowerPositionLimit, dtype=float),
            upper=np.array(self.model.upperPositionLimit, dtype=float),
            velocity=np.array(self.model.velocityLimit, dtype=float),
            effort=np.array(self.model.effortLimit, dtype=float),
            acceleration=np.broadcast_to(
                np.asarray(acceleration_limit, dtype=float), (self.model.nq,)
            ).copy(),
        )
        self.workspace = workspace
        self.tool_frame = self._require_frame(tool_frame)
        self.camera_frames = {eye: self._require_frame(frame) for eye, frame in camera_frames.items()}
        if joint_inequalities is None:
            joint_inequalities = LinearInequalities(np.zeros((0, self.nq)), np.zeros(0), ())
        if joint_inequalities.A.shape != (len(joint_inequalities.b), self.nq):
            raise RobotModelError(
                f"{name}: joint inequalities need A of shape (m, {self.nq}); got {joint_inequalities.A.shape}"
            )
        self.joint_inequalities = joint_inequalities
        self.clearance_frames: tuple[str, ...] = tuple(self._require_frame(f) for f in clearance_frames)
        self._neutral = self.check_q(neutral, name="neutral configuration")

    # --- joint values ------------------------------------------------------------

    @property
    def nq(self) -> int:
        """Number of free joints."""
        return int(self.model.nq)

    def neutral(self) -> FloatArray:
        """(n,) a configuration inside the joint limits [rad]; a copy."""
        return self._neutral.copy()

    def check_q(self, q: ArrayLike, *, within_limits: bool = True, name: str = "q") -> FloatArray:
        """Validate joint values where they enter the library.

        Args:
            q: (n,) joint values [rad], in :attr:`joint_names` order.
            within_limits: also require lower <= q <= upper.
            name: what ``q`` is, for the message.

        Returns:
            (n,) float copy of ``q``.

        Raises:
            JointValueError: wrong length, not finite, or outside the limits.
        """
        arr = np.array(q, dtype=float)
        if arr.shape != (self.nq,):
            raise JointValueError(
                f"{name} for {self.name} must have shape ({self.nq},) in the order "
                f"{', '.join(self.joint_names)}; got shape {arr.shape}"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            names = [self.joint_names[i] for i in np.flatnonzero(bad)]
            raise JointValueError(f"{name} for {self.name} has non-finite values at {', '.join(names)}")
        if within_limits:
            tol = 1e-9
            out = (arr < self.limits.lower - tol) | (arr > self.limits.upper + tol)
            if out.any():
                lo, hi = self.limits.lower, self.limits.upper
                details = ", ".join(
                    f"{self.joint_names[i]}={arr[i]:.4f} not in [{lo[i]:.4f}, {hi[i]:.4f}]"
                    for i in np.flatnonzero(out)
                )
                raise JointValueError(
                    f"{name} for {self.name} is outside the joint limits [rad]: {details}. "
                    "Clip it with RobotModel.clip_to_limits() if that is what you want."
                )
            violated = self.joint_inequalities.violation(arr) > tol
            if violated.any():
                rows = ", ".join(self.joint_inequalities.names[i] for i in np.flatnonzero(violated))
                raise JointValueError(f"{name} for {self.name} violates the joint constraints: {rows}")
        return arr

    def clip_to_limits(self, q: ArrayLike) -> FloatArray:
        """(n,) ``q`` clipped into the position limits [rad] (length and finiteness checked).

        Only the box limits: the joint inequalities (iCub shoulder cables) may still be violated.
        """
        arr = self.check_q(q, within_limits=False)
        return np.clip(arr, self.limits.lower, self.limits.upper)

    # --- kinematics --------------------------------------------------------------

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Names of every frame of the model."""
        return tuple(f.name for f in self.model.frames)

    def frame_pose(self, q: ArrayLike, frame: str) -> FloatArray:
        """Forward kinematics T_root_frame(q), shape (4, 4), translation in [m].

        Args:
            q: (n,) joint values [rad]; they need not be inside the limits.
            frame: a name from :attr:`frame_names`.
        """
        arr = self.check_q(q, within_limits=False)
        frame_id = self.model.getFrameId(self._require_frame(frame))
        pin.forwardKinematics(self.model, self.data, arr)
        return np.array(pin.updateFramePlacement(self.model, self.data, frame_id).homogeneous)

    def frame_positions(self, qs: ArrayLike, frames: Sequence[str]) -> FloatArray:
        """Forward kinematics of many configurations: (N, n) joint values -> (N, F, 3) origins [m].

        One kinematics pass per configuration serves all F frames.

        Args:
            qs: (N, n) joint values [rad]; they need not be inside the limits.
            frames: names from :attr:`frame_names`.
        """
        arr = np.asarray(qs, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != self.nq:
            raise RobotModelError(f"{self.name}: expected (N, {self.nq}) joint values, got shape {arr.shape}")
        ids = [self.model.getFrameId(self._require_frame(f)) for f in frames]
        out = np.empty((len(arr), len(ids), 3))
        for k, q in enumerate(arr):
            pin.forwardKinematics(self.model, self.data, q)
            for j, frame_id in enumerate(ids):
                out[k, j] = pin.updateFramePlacement(self.model, self.data, frame_id).translation
        return out

    def tool_pose(self, q: ArrayLike) -> FloatArray:
        """T_root_tool(q), shape (4, 4): the sponge or brush frame."""
        return self.frame_pose(q, self.tool_frame)

    def camera_pose(self, q: ArrayLike, eye: str = "right") -> FloatArray:
        """T_root_camera(q), shape (4, 4), optical frame (z forward, x right, y down)."""
        if eye not in self.camera_frames:
            available = ", ".join(self.camera_frames) or "none (this robot has no camera of its own)"
            raise UnknownFrameError(f"{self.name} has no camera {eye!r}. Available cameras: {available}")
        return self.frame_pose(q, self.camera_frames[eye])

    # --- placo -------------------------------------------------------------------

    def make_placo_robot(self, q: ArrayLike | None = None) -> placo.RobotWrapper:
        """A placo robot of this model, with its root at the world origin.

        placo always adds a floating base; the root is placed at the identity and
        solvers must call ``mask_fbase(True)``. The velocity limits of this model
        (not the URDF's placeholder values) are set, and the joints are set to ``q``
        (default: the neutral configuration), clipped into the limits.
        """
        q_start = self.neutral() if q is None else self.clip_to_limits(q)
        robot = placo.RobotWrapper("", placo.Flags.ignore_collisions, self.urdf)
        for name, v_max in zip(self.joint_names, self.limits.velocity, strict=True):
            robot.set_velocity_limit(name, float(v_max))
        self.set_placo_q(robot, q_start)
        return robot

    def set_placo_q(self, robot: placo.RobotWrapper, q: FloatArray) -> None:
        """Put (n,) joint values [rad] into a placo robot and update its kinematics."""
        for name, value in zip(self.joint_names, q, strict=True):
            robot.set_joint(name, float(value))
        robot.update_kinematics()
        robot.set_T_world_frame(self.root_frame, np.eye(4))
        robot.update_kinematics()

    def placo_q(self, robot: placo.RobotWrapper) -> FloatArray:
        """(n,) joint values [rad] of a placo robot, in :attr:`joint_names` order."""
        return np.array([robot.get_joint(name) for name in self.joint_names])

    def _require_frame(self, frame: str) -> str:
        if not self.model.existFrame(frame):
            raise UnknownFrameError(
                f"{self.name} has no frame {frame!r}. Available frame names: {', '.join(self.frame_names)}"
            )
        return frame
