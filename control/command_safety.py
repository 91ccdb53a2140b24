"""The safety check every joint trajectory passes before it is returned for execution.

A trajectory is refused whole (:class:`~tableclean.errors.UnsafeCommandError`),
never cut or repaired here: the caller gets either a command that is safe at
its rate or an error that says which sample and joint failed.

:func:`check_joint_trajectory` checks the joints: limits, joint inequalities, velocity and
acceleration. :func:`check_table_clearance` checks the body: the robot model's
``clearance_frames`` (the iCub's idle arm, which the torso carries along) stay above the
table wherever they pass over it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import UnsafeCommandError
from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]

#: Relative slack on velocity and acceleration limits [-]: only float round-off.
RATE_TOLERANCE = 1e-6
#: Slack on position limits and joint inequalities [rad]: only float round-off.
POSITION_TOLERANCE = 1e-9
#: Height above the table top the clearance frames must keep over it [m]: a hand's
#: thickness. The raised idle iCub arm keeps 12 cm or more during wipes.
TABLE_CLEARANCE = 0.05
#: How far around the table's edges a clearance frame counts as over it [m].
TABLE_FOOTPRINT_MARGIN = 0.06


class SafetyReport(NamedTuple):
    """What the check measured on a safe trajectory.

    Attributes:
        peak_velocity_ratio: max over samples and joints of |qd| / v_max [-].
        peak_acceleration_ratio: max of |qdd| / a_max [-].
        min_limit_distance: smallest distance to a position limit [rad].
        max_inequality_value: largest A q - b (<= 0) of the joint inequalities [rad].
        min_table_clearance: lowest height above the table of a clearance frame over it [m]
            (:func:`check_table_clearance`); inf when not checked or none passed over it.
    """

    peak_velocity_ratio: float
    peak_acceleration_ratio: float
    min_limit_distance: float
    max_inequality_value: float
    min_table_clearance: float = float("inf")


def check_joint_trajectory(
    robot: RobotModel,
    q: ArrayLike,
    dt: float,
    q_current: ArrayLike,
    *,
    start_at_rest: bool = True,
    end_at_rest: bool = False,
) -> SafetyReport:
    """Refuse a joint trajectory that is not safe to command at the rate 1 / dt.

    Checks, in order: shape and finiteness; the first sample equals the current
    configuration; every sample inside the position limits and the joint
    inequalities; every step within v_max * dt (joint velocity); every change
    of step within a_max * dt^2 (joint acceleration, from rest if
    ``start_at_rest``, and into rest after the last sample if ``end_at_rest``).

    Args:
        robot: the robot model, with its limits.
        q: (N, n) joint trajectory [rad], N >= 1.
        dt: sample period [s].
        q_current: (n,) the robot's configuration now [rad].
        start_at_rest: the robot is at rest at q_current.
        end_at_rest: the robot must be able to stop at the last sample: the zero step after
            it is within a_max * dt^2 of the last step. A trajectory that ends in motion asks
            the joints to stop at once when the commands run out.

    Returns:
        the margins measured.

    Raises:
        UnsafeCommandError: the first failed check, with the sample and joint.
    """
    traj = np.asarray(q, dtype=float)
    current = np.asarray(q_current, dtype=float)
    n = robot.nq
    if traj.ndim != 2 or traj.shape[1] != n or traj.shape[0] < 1:
        raise UnsafeCommandError(f"a joint trajectory must have shape (N >= 1, {n}); got {traj.shape}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise UnsafeCommandError(f"the sample period must be a positive number of seconds; got {dt}")
    if not np.isfinite(traj).all():
        k, j = np.argwhere(~np.isfinite(traj))[0]
        raise UnsafeCommandError(f"sample {k} of joint {robot.joint_names[j]} is not finite ({traj[k, j]})")
    if current.shape != (n,) or not np.allclose(traj[0], current, rtol=0.0, atol=1e-12):
        raise UnsafeCommandError(
            "the first sample must equal the current configuration; "
            f"max difference {np.max(np.abs(traj[0] - current)) if current.shape == (n,) else 'n/a'} rad"
        )
    lo, hi = robot.limits.lower, robot.limits.upper
    outside = (traj < lo - POSITION_TOLERANCE) | (traj > hi + POSITION_TOLERANCE)
    if outside.any():
        k, j = np.argwhere(outside)[0]
        raise UnsafeCommandError(
            f"sample {k}: {robot.joint_names[j]} = {traj[k, j]:.5f} rad is outside [{lo[j]:.5f}, {hi[j]:.5f}]"
        )
    inequality = robot.joint_inequalities.violation(traj)
    max_inequality = float(inequality.max()) if inequality.size else -np.inf
    if max_inequality > POSITION_TOLERANCE:
        k, row = np.argwhere(inequality > POSITION_TOLERANCE)[0]
        raise UnsafeCommandError(f"sample {k} violates {robot.joint_inequalities.names[row]}")

    # at rest, the step into sample 0 is a zero step, so the first move is an acceleration too;
    # ending at rest, the step after the last sample is a zero step
    padded = [current[None, :]] if start_at_rest else []
    padded += [traj] + ([traj[-1:]] if end_at_rest else [])
    steps = np.diff(np.concatenate(padded), axis=0)
    velocity_ratio = np.abs(steps) / (robot.limits.velocity * dt) if len(steps) else np.zeros((1, n))
    if velocity_ratio.max() > 1.0 + RATE_TOLERANCE:
        k, j = np.unravel_index(int(np.argmax(velocity_ratio)), velocity_ratio.shape)
        raise UnsafeCommandError(
            f"step {k} of {robot.joint_names[j]} is {steps[k, j]:.5f} rad in {dt} s: "
            f"{velocity_ratio[k, j]:.2f} x its velocity limit {robot.limits.velocity[j]:.3f} rad/s"
        )
    accel_ratio = np.abs(np.diff(steps, axis=0)) / (robot.limits.acceleration * dt**2)
    peak_accel = float(accel_ratio.max()) if accel_ratio.size else 0.0
    if peak_accel > 1.0 + RATE_TOLERANCE:
        k, j = np.unravel_index(int(np.argmax(accel_ratio)), accel_ratio.shape)
        if end_at_rest and k == accel_ratio.shape[0] - 1:
            raise UnsafeCommandError(
                f"the trajectory does not end at rest: {robot.joint_names[j]} moves "
                f"{steps[k, j] / dt:.4f} rad/s at its last sample, and stopping there takes "
                f"{accel_ratio[k, j]:.2f} x its acceleration limit {robot.limits.acceleration[j]:.1f} "
                "rad/s^2; end it with a motion that brakes to rest"
            )
        raise UnsafeCommandError(
            f"sample {k + 1} of {robot.joint_names[j]} accelerates at {accel_ratio[k, j]:.2f} x its limit "
            f"{robot.limits.acceleration[j]:.1f} rad/s^2 at dt = {dt} s"
        )
    return SafetyReport(
        peak_velocity_ratio=float(velocity_ratio.max()),
        peak_acceleration_ratio=peak_accel,
        min_limit_distance=float(np.min(np.minimum(traj - lo, hi - traj))),
        max_inequality_value=max_inequality,
    )


def check_table_clearance(
    robot: RobotModel,
    q: ArrayLike,
    table_height: float,
    *,
    clearance: float = TABLE_CLEARANCE,
    margin: float = TABLE_FOOTPRINT_MARGIN,
) -> float:
    """Refuse a joint trajectory that brings one of ``robot.clearance_frames`` down to the table.

    A frame counts where it lies over the table's footprint (``robot.workspace`` table
    x and y ranges, widened by ``margin``); there it must stay ``clearance`` or more above
    the table top at ``table_height``.

    Args:
        robot: the robot model; without clearance frames nothing is checked.
        q: (N, n) joint trajectory [rad].
        table_height: the table top's height z in the robot's root frame [m].
        clearance: the least height above the table [m].
        margin: the widening of the table's footprint [m].

    Returns:
        the lowest height above the table of a clearance frame over the footprint [m];
        inf if none passes over it (or the robot has none).

    Raises:
        UnsafeCommandError: a frame came lower, with the sample, the frame and its height.
    """
    traj = np.asarray(q, dtype=float)
    if not robot.clearance_frames:
        return float("inf")
    if traj.ndim != 2 or traj.shape[1] != robot.nq:
        raise UnsafeCommandError(f"a joint trajectory must have shape (N, {robot.nq}); got {traj.shape}")
    if not (np.isfinite(table_height) and np.isfinite(clearance) and np.isfinite(margin)):
        raise UnsafeCommandError(
            f"table height, clearance and margin must be finite; got {table_height}, {clearance}, {margin}"
        )
    positions = robot.frame_positions(traj, robot.clearance_frames)  # (N, F, 3)
    (x0, x1), (y0, y1) = robot.workspace.table_x, robot.workspace.table_y
    x, y = positions[..., 0], positions[..., 1]
    over = (x >= x0 - margin) & (x <= x1 + margin) & (y >= y0 - margin) & (y <= y1 + margin)
    if not over.any():
        return float("inf")
    above = np.where(over, positions[..., 2] - table_height, np.inf)
    k, j = np.unravel_index(int(np.argmin(above)), above.shape)
    lowest = float(above[k, j])
    if lowest < clearance:
        raise UnsafeCommandError(
            f"sample {k}: {robot.clearance_frames[j]} is {lowest * 100:.1f} cm above the table "
            f"(over it), less than the {clearance * 100:.0f} cm it must keep; for the iCub, lock the idle "
            "arm raised (robots.icub.IDLE_ARM)"
        )
    return lowest
