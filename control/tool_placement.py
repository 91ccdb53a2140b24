"""Place the tool at one point of the table: a converged placo IK solve.

A single ``KinematicsSolver.solve()`` is one QP step of differential IK; this
module iterates it until the tool frame reaches the target position with its z
axis along a given world axis (palm-down for the sponge: z_tool = -z_O), the
rotation about that axis left free. Joint position and velocity limits are on
in every step, and so are the robot's joint inequalities (the iCub's shoulder
cable constraints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import placo
from numpy.typing import ArrayLike, NDArray

from tableclean.control.placo_constraints import TableClearanceRows, add_joint_inequalities
from tableclean.errors import PlacementError, TableCleanError
from tableclean.robots.robot_model import RobotModel
from tableclean.robots.urdf_editor import axis_angle_matrix

FloatArray = NDArray[np.float64]

#: Palm-down (sponge) or bristles-down (brush): tool z along -z of the root frame.
TOOL_DOWN = np.array([0.0, 0.0, -1.0])
#: With ``table_height``, a clearance frame inside the region the table clearance check guards
#: moves this far out per IK step [m].
PLACEMENT_CLEARANCE_RISE = 0.005


@dataclass(frozen=True)
class PlacementConfig:
    """Settings of :func:`place_tool`.

    Attributes:
        max_iterations: QP steps before giving up; bounds the time of any solve.
        position_tolerance: converged when the position error is below this [m].
        orientation_tolerance: and the tool-axis error is below this [rad].
        dt: time step of each QP step [s]; with the velocity limits it caps the
            joint motion per step at v_max * dt.
        posture_weight: weight of the pull toward the start configuration; small,
            so that it only picks among the solutions that reach the target.
        regularization: weight of the joint-step regularisation.
    """

    max_iterations: int = 200
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    dt: float = 0.05
    posture_weight: float = 1e-6
    regularization: float = 1e-7


class PlacementResult(NamedTuple):
    """Outcome of :func:`place_tool`.

    Attributes:
        q: (n,) final joint values [rad], inside the limits.
        tool_pose: (4, 4) T_root_tool at ``q``.
        position_error: distance of the tool to the target [m].
        orientation_error: angle between the tool z axis and the target axis [rad].
        iterations: QP steps taken.
        converged: both errors are below their tolerances (and, given the table height, no
            clearance frame is inside the region the table clearance check guards).
    """

    q: FloatArray
    tool_pose: FloatArray
    position_error: float
    orientation_error: float
    iterations: int
    converged: bool


def tilt_target(R_root_tool: FloatArray, axis: FloatArray) -> FloatArray:
    """The orientation nearest to ``R_root_tool`` whose z axis is ``axis``.

    It is the current rotation turned by the shortest rotation that takes its z
    axis onto ``axis`` (3,), so the rotation about ``axis`` (yaw) is left as it
    is. Used as the target of an orientation task that is re-aimed every step:
    unlike placo's axis-align task, it stays defined when the axes already
    coincide (placo builds its error frame from their cross product, which is
    NaN there).

    Args:
        R_root_tool: (3, 3) current tool rotation.
        axis: (3,) unit target direction of the tool z axis.

    Returns:
        (3, 3) target rotation.
    """
    # in plain floats: on 3-vectors numpy's per-call overhead costs more than the arithmetic
    # (the sums run in numpy's order, so the result is the same to the bit)
    zx, zy, zz = R_root_tool[:, 2].tolist()
    ax, ay, az = np.asarray(axis, dtype=float).tolist()
    vx, vy, vz = zy * az - zz * ay, zz * ax - zx * az, zx * ay - zy * ax
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = zx * ax + zy * ay + zz * az
    if s < 1e-12:
        if c > 0.0:
            return R_root_tool.copy()
        return axis_angle_matrix(R_root_tool[:, 0], np.pi) @ R_root_tool  # opposite: half a turn
    return axis_angle_matrix((vx / s, vy / s, vz / s), math.atan2(s, c)) @ R_root_tool


def yaw_rotation(yaw: float) -> FloatArray:
    """Tool rotation (3, 3) pointing down with its x axis at ``yaw`` [rad] from the root x axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


class ToolPlacer:
    """Reusable converged IK for one robot: the placo model and solver are built once.

    Args:
        robot: the robot model.
        config: solver settings.
    """

    def __init__(self, robot: RobotModel, config: PlacementConfig | None = None) -> None:
        self.robot = robot
        self.config = config or PlacementConfig()
        self._placo = robot.make_placo_robot()
        self._solver = placo.KinematicsSolver(self._placo)
        self._solver.mask_fbase(True)
        self._solver.enable_joint_limits(True)
        self._solver.enable_velocity_limits(True)
        self._solver.dt = self.config.dt
        self._position = self._solver.add_position_task(robot.tool_frame, np.zeros(3))
        self._position.configure("tool_position", "soft", 1.0)
        self._orientation = self._solver.add_orientation_task(robot.tool_frame, np.eye(3))
        self._orientation.configure("tool_orientation", "soft", 1.0)
        self._posture = self._solver.add_joints_task()
        self._posture.configure("posture", "soft", self.config.posture_weight)
        self._solver.add_regularization_task(self.config.regularization)
        add_joint_inequalities(self._solver, robot, self._placo)
        self._clearance = TableClearanceRows.add_to(self._solver, robot, self._placo)

    def place(
        self,
        position: ArrayLike,
        *,
        tool_axis: ArrayLike = TOOL_DOWN,
        yaw: float | None = None,
        q_start: ArrayLike | None = None,
        require_convergence: bool = False,
        table_height: float | None = None,
    ) -> PlacementResult:
        """Move the tool frame to ``position`` with its z axis along ``tool_axis``.

        Args:
            position: (3,) target of the tool frame origin in the root frame [m].
            tool_axis: (3,) world direction for the tool's z axis; default palm-down.
            yaw: if given, the full orientation :func:`yaw_rotation` (tool down, x axis
                at ``yaw`` [rad]) instead of ``tool_axis`` with the yaw free.
            q_start: (n,) start configuration [rad]; default the neutral one. It is
                clipped into the limits (the iCub's all-zero posture is not inside).
            require_convergence: raise :class:`PlacementError` instead of returning
                an unconverged result.
            table_height: if given, the table top's z [m]: the robot's clearance frames
                (the iCub's idle arm) are kept out of the region the table clearance check
                guards (:class:`~tableclean.control.placo_constraints.TableClearanceRows`,
                moving out :data:`PLACEMENT_CLEARANCE_RISE` a step); a step those rows make
                infeasible is solved without them.

        Returns:
            The final configuration and its errors; the best iterate if not converged. With
            ``table_height``, an iterate with a clearance frame inside the region is never
            preferred to one without, and does not count as converged.
        """
        robot, cfg = self.robot, self.config
        target = np.asarray(position, dtype=float)
        axis = np.asarray(tool_axis, dtype=float)
        if target.shape != (3,) or not np.isfinite(target).all():
            raise TableCleanError(f"position must be 3 finite numbers [m]; got {target!r}")
        if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
            raise TableCleanError(f"tool_axis must be a non-zero finite 3-vector; got {axis!r}")
        axis = axis / np.linalg.norm(axis)
        R_fixed = None
        if yaw is not None:
            if not math.isfinite(yaw):
                raise TableCleanError(f"yaw must be a finite angle [rad]; got {yaw}")
            R_fixed = yaw_rotation(yaw)
            axis = R_fixed[:, 2]
        if table_height is not None and not math.isfinite(table_height):
            raise TableCleanError(f"table_height must be a finite height [m]; got {table_height}")
        q0 = robot.neutral() if q_start is None else robot.clip_to_limits(q_start)
        robot.set_placo_q(self._placo, q0)
        if self._clearance is not None:
            self._clearance.release()
        self._position.target_world = target
        self._posture.set_joints(dict(zip(robot.joint_names, map(float, q0), strict=True)))

        def errors() -> tuple[float, float, FloatArray]:
            T = self._placo.get_T_world_frame(robot.tool_frame)
            angle = float(np.arccos(np.clip(T[:3, 2] @ axis, -1.0, 1.0)))
            return float(np.linalg.norm(T[:3, 3] - target)), angle, T

        def clear() -> bool:
            """No clearance frame inside the region the check guards (always, without table_height)."""
            if self._clearance is None or table_height is None:
                return True
            return not self._clearance.inside(table_height)

        best_q = q0
        best_pe, best_oe, best_T = errors()
        best_clear = clear()
        iterations = 0
        while iterations < cfg.max_iterations:
            iterations += 1
            T = self._placo.get_T_world_frame(robot.tool_frame)
            self._orientation.R_world_frame = tilt_target(T[:3, :3], axis) if R_fixed is None else R_fixed
            if self._clearance is not None and table_height is not None:
                self._clearance.update(table_height, rise=PLACEMENT_CLEARANCE_RISE)
            try:
                self._solver.solve(True)
            except RuntimeError:
                if self._clearance is None or not self._clearance.active:
                    raise
                self._clearance.release()
                self._solver.solve(True)
            self._placo.update_kinematics()
            pe, oe, T = errors()
            is_clear = clear()
            # a clear iterate beats any other; then the smaller error
            if (is_clear, -(pe + oe)) > (best_clear, -(best_pe + best_oe)):
                best_q, best_pe, best_oe, best_T, best_clear = robot.placo_q(self._placo), pe, oe, T, is_clear
            if is_clear and pe < cfg.position_tolerance and oe < cfg.orientation_tolerance:
                break
        converged = best_clear and best_pe < cfg.position_tolerance and best_oe < cfg.orientation_tolerance
        if require_convergence and not converged:
            if not best_clear:
                raise PlacementError(
                    f"{robot.name}: placing the tool at {target.tolist()} [m], a clearance frame stayed "
                    f"in the region the table clearance check guards (table top at {table_height:g} m) "
                    f"for all {cfg.max_iterations} steps; best position error {best_pe * 1e3:.1f} mm. "
                    "Start from a posture with the idle arm higher; for the iCub, lock it raised "
                    "(robots.icub.IDLE_ARM)."
                )
            raise PlacementError(
                f"{robot.name}: the tool did not reach {target.tolist()} [m] in {cfg.max_iterations} "
                f"steps; best position error {best_pe * 1e3:.1f} mm, axis error {best_oe:.3f} rad. "
                "The point may be out of reach: check it against robot.workspace."
            )
        # placo enforces the limits in the QP; clip the last 1e-12 of round-off.
        q_final = np.clip(best_q, robot.limits.lower, robot.limits.upper)
        return PlacementResult(q_final, np.array(best_T), best_pe, best_oe, iterations, converged)


def place_tool(
    robot: RobotModel,
    position: ArrayLike,
    *,
    tool_axis: ArrayLike = TOOL_DOWN,
    q_start: ArrayLike | None = None,
    config: PlacementConfig | None = None,
    require_convergence: bool = False,
) -> PlacementResult:
    """One-off :meth:`ToolPlacer.place`; build a :class:`ToolPlacer` to place many points."""
    return ToolPlacer(robot, config).place(
        position, tool_axis=tool_axis, q_start=q_start, require_convergence=require_convergence
    )
