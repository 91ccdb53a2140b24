"""Offline whole-trajectory IK with casadi and IPOPT, the reference for the per-tick QP.

IPOPT is what the iCub's own Cartesian solver (iKin) uses. Here it solves the
whole wipe at once:

    min_Q  sum_k w_p |p(q_k) - p*_k|^2 + w_z (1 + z_tool(q_k) . e_z)
           + w_a sum_k |q_{k+1} - 2 q_k + q_{k-1}|^2 / dt^4 + w_T T
    s.t.   lower <= q_k <= upper,           A q_k <= b (iCub shoulder cables),
           |q_{k+1} - q_k| <= v_max dt,     |q_{k+1} - 2 q_k + q_{k-1}| <= a_max dt^2,
           h_t - f_max / k_s <= z(q_k) <= h_t - f_min / k_s   (the sponge-spring force band),
           q_0 fixed,

where p(q) is the tool position and z_tool(q) its z axis (1 + z_tool . e_z is 0
when it points straight down). With ``free_time`` the period dt = T / (N - 1)
is a variable too, which re-times the path to the velocity and acceleration
limits (w_T trades time for accuracy).

The forward kinematics is written in casadi from the pinocchio model's joint
placements and axes, so IPOPT gets exact first and second derivatives.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from tableclean.control.command_safety import SafetyReport, check_joint_trajectory
from tableclean.control.trajectory_tracker import SpongeContact
from tableclean.errors import TrajectoryInputError, UnsafeCommandError
from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]


def _se3(R: ca.MX | FloatArray, p: ca.MX | FloatArray) -> ca.MX:
    T = ca.MX.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _axis_rotation(axis: FloatArray, angle: ca.MX) -> ca.MX:
    """Rodrigues' formula, R = I + sin(a) K + (1 - cos(a)) K^2, in casadi."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.MX.eye(3) + ca.sin(angle) * K + (1.0 - ca.cos(angle)) * (K @ K)


def _joint_axis(joint: pin.JointModel) -> FloatArray:
    name = joint.shortname()
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return np.eye(3)["XYZ".index(name[-1])]
    if name == "JointModelRevoluteUnaligned":
        return np.asarray(joint.extract().axis, dtype=float)
    raise TrajectoryInputError(f"offline IK supports revolute joints only; got {name}")


def casadi_frame_pose(robot: RobotModel, frame: str) -> ca.Function:
    """A casadi function q (n,) -> T_root_frame (4, 4), from the pinocchio model."""
    model = robot.model
    q = ca.MX.sym("q", robot.nq)
    frame_id = model.getFrameId(frame)
    joint_id = model.frames[frame_id].parentJoint
    chain = []
    while joint_id > 0:
        chain.append(joint_id)
        joint_id = model.parents[joint_id]
    T = ca.MX.eye(4)
    for jid in reversed(chain):
        placement = model.jointPlacements[jid]
        joint = model.joints[jid]
        rotation = _axis_rotation(_joint_axis(joint), q[joint.idx_q])
        T = T @ _se3(placement.rotation, placement.translation) @ _se3(rotation, np.zeros(3))
    placement = model.frames[frame_id].placement
    T = T @ _se3(placement.rotation, placement.translation)
    return ca.Function(f"T_root_{frame}", [q], [T])


@dataclass(frozen=True)
class OfflineIkConfig:
    """Weights and solver settings of :func:`solve_offline_ik`.

    Attributes:
        position_weight: w_p on the squared tool position error [1/m^2].
        axis_weight: w_z on 1 + z_tool . e_z (tool not pointing down) [-].
        acceleration_weight: w_a on squared joint accelerations [s^4/rad^2].
        time_weight: w_T on the duration when the time is free [1/s].
        max_iterations: IPOPT iteration bound.
        tolerance: IPOPT convergence tolerance.
    """

    position_weight: float = 1e4
    axis_weight: float = 10.0
    acceleration_weight: float = 1e-4
    time_weight: float = 1.0
    max_iterations: int = 500
    tolerance: float = 1e-6


class OfflineIkResult(NamedTuple):
    """Outcome of :func:`solve_offline_ik`.

    Attributes:
        q: (N, n) joint trajectory [rad]; q[0] is the given start.
        dt: sample period [s] (chosen by IPOPT when the time is free).
        tool_positions: (N, 3) tool positions [m].
        position_errors: (N,) distance to the targets [m].
        solve_seconds: wall time of IPOPT [s].
        status: IPOPT's return status.
        success: IPOPT converged.
        safety: :func:`~tableclean.control.command_safety.check_joint_trajectory` of ``q`` at
            ``dt`` from ``q[0]`` (not from rest: the targets may start mid-motion); None when
            ``q`` fails it. A result is a command only with ``success`` and a ``safety``
            report: when IPOPT stops early, ``q`` is its last iterate, which may break the
            limits it was solving for.
        refusal: why the check refused ``q``; empty when it passed.
    """

    q: FloatArray
    dt: float
    tool_positions: FloatArray
    position_errors: FloatArray
    solve_seconds: float
    status: str
    success: bool
    safety: SafetyReport | None
    refusal: str


def solve_offline_ik(
    robot: RobotModel,
    targets: ArrayLike,
    q_start: ArrayLike,
    dt: float,
    *,
    table_height: float | None = None,
    contact: SpongeContact | None = None,
    free_time: bool = False,
    q_guess: ArrayLike | None = None,
    config: OfflineIkConfig | None = None,
) -> OfflineIkResult:
    """Solve the whole trajectory at once with IPOPT (module docstring has the problem).

    Args:
        robot: the robot model.
        targets: (N, 3) tool positions [m]; targets[0] is where q_start puts the tool.
        q_start: (n,) fixed first configuration [rad], inside the limits.
        dt: sample period [s]; the initial guess of it when ``free_time``.
        table_height: h_t [m]; with it, the force band on the tool height is on.
        contact: the sponge spring and force bounds (default :class:`SpongeContact`).
        free_time: make dt a variable and re-time to the rate limits.
        q_guess: (N, n) initial guess [rad]; default q_start everywhere.
        config: weights and solver settings.
    """
    cfg = config or OfflineIkConfig()
    p_ref = np.asarray(targets, dtype=float)
    if p_ref.ndim != 2 or p_ref.shape[1] != 3 or len(p_ref) < 3 or not np.isfinite(p_ref).all():
        raise TrajectoryInputError(f"targets must be finite with shape (N >= 3, 3) [m]; got {p_ref.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise TrajectoryInputError(f"dt must be a positive number of seconds; got {dt}")
    q0 = robot.check_q(q_start, name="q_start")
    N, n = len(p_ref), robot.nq
    fk = casadi_frame_pose(robot, robot.tool_frame)

    opti = ca.Opti()
    Q = opti.variable(n, N)
    h = opti.variable() if free_time else dt
    opti.subject_to(Q[:, 0] == q0)
    lower, upper = robot.limits.lower, robot.limits.upper
    # casadi reads matrix <= matrix as a semidefinite constraint: compare columns stacked (ca.vec)
    opti.subject_to(opti.bounded(np.tile(lower, N), ca.vec(Q), np.tile(upper, N)))
    rows = robot.joint_inequalities
    if rows.A.shape[0]:
        opti.subject_to(ca.vec(ca.mtimes(rows.A, Q)) <= np.tile(rows.b, N))
    steps = Q[:, 1:] - Q[:, :-1]
    v_step = np.tile(robot.limits.velocity, N - 1)
    opti.subject_to(opti.bounded(-v_step * h, ca.vec(steps), v_step * h))
    jerks = steps[:, 1:] - steps[:, :-1]
    a_step = np.tile(robot.limits.acceleration, N - 2)
    opti.subject_to(opti.bounded(-a_step * h**2, ca.vec(jerks), a_step * h**2))

    q_sym = ca.MX.sym("q", n)
    T_sym = fk(q_sym)
    tool_fn = ca.Function("tool", [q_sym], [ca.vertcat(T_sym[:3, 3], T_sym[2, 2])]).expand()
    outputs = tool_fn.map(N)(Q)  # (4, N): tool position and the z component of its z axis
    positions, axis_z = outputs[:3, :], outputs[3, :]
    cost = cfg.position_weight * ca.sumsqr(positions - p_ref.T)
    cost += cfg.axis_weight * ca.sum2(1.0 + axis_z)
    cost += cfg.acceleration_weight * ca.sumsqr(jerks) / dt**4
    if table_height is not None:
        z_lo, z_hi = (contact or SpongeContact()).height_band(table_height)
        opti.subject_to(opti.bounded(z_lo, positions[2, 1:].T, z_hi))
    if free_time:
        opti.subject_to(opti.bounded(1e-3, h, 1.0))
        opti.set_initial(h, dt)
        cost += cfg.time_weight * h * (N - 1)
    opti.minimize(cost)
    guess = np.tile(q0, (N, 1)) if q_guess is None else np.asarray(q_guess, dtype=float)
    opti.set_initial(Q, guess.T)
    opti.solver(
        "ipopt",
        {"print_time": False, "expand": True},  # SX graph: fast exact derivatives
        {"print_level": 0, "max_iter": cfg.max_iterations, "tol": cfg.tolerance, "sb": "yes"},
    )
    t0 = time.perf_counter()
    solution: ca.OptiSol | ca.OptiAdvanced
    try:
        solution = opti.solve()
        success = True
    except RuntimeError:  # not converged: keep the last iterate, report the status
        solution = opti.debug
        success = False
    seconds = time.perf_counter() - t0
    q = np.asarray(solution.value(Q), dtype=float).T.reshape(N, n)
    period = float(solution.value(h)) if free_time else float(dt)
    tool = np.array([robot.tool_pose(qk)[:3, 3] for qk in q])
    safety: SafetyReport | None = None
    refusal = ""
    try:
        safety = check_joint_trajectory(robot, q, period, q[0], start_at_rest=False)
    except UnsafeCommandError as exc:
        refusal = str(exc)
    return OfflineIkResult(
        q=q,
        dt=period,
        tool_positions=tool,
        position_errors=np.linalg.norm(tool - p_ref, axis=1),
        solve_seconds=seconds,
        status=str(opti.stats()["return_status"]),
        success=success,
        safety=safety,
        refusal=refusal,
    )
