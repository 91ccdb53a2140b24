"""Joint-space inequalities of a :class:`RobotModel` as placo half-space constraints.

placo's ``JointSpaceHalfSpacesConstraint`` keeps A q <= b on its own
configuration vector, which starts with the 7 floating-base coordinates; this
module maps rows written on the model's joints into that layout: the robot's own
rows (the iCub's shoulder cables) and :class:`TableClearanceRows`, which keep the
robot's clearance frames (the iCub's idle arm) off the table, linearised afresh
at every step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import placo
from numpy.typing import NDArray

from tableclean.control.command_safety import TABLE_CLEARANCE, TABLE_FOOTPRINT_MARGIN
from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]

#: The clearance rows keep the clearance frames this much farther out than the table clearance
#: check asks [m]: the rows are linear in the step, the frames' positions are not.
CLEARANCE_QP_MARGIN = 0.01
#: A clearance frame gets its row once it comes this close to the guarded region [m]: over the
#: footprint, its height above the clearance height plus the margin; beside it and lower, its
#: distance from the footprint. The iCub's idle-arm frames move at most 0.77 m/s and brake
#: within 3.3 cm (300 random postures, the joints' rate limits), so a frame farther than 3.8 cm
#: + 3.3 cm can neither reach the region in a 50 ms sample nor need to brake yet; an approach
#: posture had the idle forearm 3.3 cm above the table top, 7 cm beside the footprint, and the
#: wipe then turned it in under the clearance height.
CLEARANCE_ACTIVATION = 0.10
#: A clearance frame this close beside the footprint, and higher, keeps its height like one over
#: it [m], so that it does not come down as it crosses the edge.
CLEARANCE_EDGE_BAND = 0.03


def placo_joint_columns(robot: RobotModel, placo_robot: placo.RobotWrapper) -> NDArray[np.intp]:
    """Index in placo's q of each of the model's joints, shape (n,)."""
    return np.array([placo_robot.get_joint_offset(name) for name in robot.joint_names], dtype=np.intp)


def placo_joint_slice(robot: RobotModel, placo_robot: placo.RobotWrapper) -> slice | NDArray[np.intp]:
    """:func:`placo_joint_columns` as a slice when the joints are in placo's order (the
    robots here), else the (n,) index array: a slice indexes without a copy, in a tick's
    hot loop."""
    columns = placo_joint_columns(robot, placo_robot)
    if np.array_equal(columns, np.arange(columns[0], columns[0] + len(columns))):
        return slice(int(columns[0]), int(columns[0]) + len(columns))
    return columns


def to_placo_rows(robot: RobotModel, placo_robot: placo.RobotWrapper, A: FloatArray) -> FloatArray:
    """Rows (m, n) on the model's q as rows (m, nq_placo) on placo's q (base columns zero)."""
    A_placo = np.zeros((A.shape[0], len(placo_robot.state.q)))
    A_placo[:, placo_joint_columns(robot, placo_robot)] = A
    return A_placo


def add_joint_inequalities(
    solver: placo.KinematicsSolver, robot: RobotModel, placo_robot: placo.RobotWrapper
) -> placo.JointSpaceHalfSpacesConstraint | None:
    """Add the robot's A q <= b (e.g. the iCub shoulder cables) as a hard constraint.

    Returns:
        the constraint, or None when the robot has no such rows.
    """
    rows = robot.joint_inequalities
    if rows.A.shape[0] == 0:
        return None
    constraint = solver.add_joint_space_half_spaces_constraint(
        to_placo_rows(robot, placo_robot, rows.A), rows.b.copy()
    )
    constraint.configure("joint_inequalities", "hard", 1.0)
    return constraint


def braking_step(distance: FloatArray, a_step: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Largest step [rad] toward a limit ``distance`` away from which the joint can still stop.

    Steps may shrink by at most A = a_max dt^2 per sample, so from a step s the
    joint covers s + (s - A) + (s - 2A) + ... <= f(s) = s^2 / (2 A) + s before it
    stops. The bound is the root of f(s) = distance. It is recursively feasible:
    f(s - A) = f(s) - s - A / 2, so a step that kept the joint able to stop
    leaves a decelerated next step that still does.

    Args:
        distance: (n,) distance to the limit [rad], >= 0.
        a_step: (n,) A = a_max dt^2 [rad].
        out: (n,) float array to write the result into (a tracker's per-sample buffer; it
            may be ``distance`` itself); default a new array.
    """
    # in place, in the order of a * (sqrt(1 + 2 d / a) - 1): a tick's few joints cost numpy
    # calls more than arithmetic, and a new array per call costs more than the ufunc
    step = np.maximum(distance, 0.0, out=out)
    step *= 2.0
    step /= a_step
    step += 1.0
    np.sqrt(step, out=step)
    step -= 1.0
    step *= a_step
    return step


def braking_step_scalar(distance: float, a_step: float) -> float:
    """:func:`braking_step` for one float, without numpy's per-call overhead."""
    if distance == math.inf:
        return math.inf
    return a_step * (math.sqrt(1.0 + 2.0 * max(distance, 0.0) / a_step) - 1.0)


class ClearanceBody(NamedTuple):
    """Clearance frames that one moving joint carries.

    Attributes:
        frame: the placo frame of that joint (the robot's root frame for frames no joint moves).
        indices: (k,) the frames' indices in ``robot.clearance_frames``.
        offsets: (k, 3) the frames' positions in ``frame`` [m], fixed.
    """

    frame: str
    indices: NDArray[np.intp]
    offsets: FloatArray


def clearance_bodies(robot: RobotModel, placo_robot: placo.RobotWrapper) -> tuple[ClearanceBody, ...]:
    """The robot's clearance frames grouped by the joint of the control model that moves them,
    with their fixed offsets from that joint's frame in ``placo_robot``."""
    groups: dict[str, list[int]] = {}
    for i, name in enumerate(robot.clearance_frames):
        joint = robot.model.frames[robot.model.getFrameId(name)].parentJoint
        anchor = robot.model.names[joint] if joint > 0 else robot.root_frame
        groups.setdefault(anchor, []).append(i)
    bodies = []
    for anchor, indices in groups.items():
        T_inv = np.linalg.inv(placo_robot.get_T_world_frame(anchor))
        offsets = np.array(
            [(T_inv @ placo_robot.get_T_world_frame(robot.clearance_frames[i]))[:3, 3] for i in indices]
        )
        bodies.append(ClearanceBody(anchor, np.array(indices, dtype=np.intp), offsets))
    return tuple(bodies)


#: The frames of one body near the guarded region: (body, its joint frame's pose, the body's
#: points in the world, and per such frame (index in the body, axis of d, its sign, d)).
_NearFrames = tuple[ClearanceBody, FloatArray, list[list[float]], list[tuple[int, int, float, float]]]


class TableClearanceRows:
    """Hard rows that keep a robot's clearance frames out of the region the table clearance
    check (:func:`~tableclean.control.command_safety.check_table_clearance`) guards: the
    table's footprint widened by its margin, up to the clearance height above the table top.

    One row per frame, -g q' <= d - d_down - g q on placo's q, linearised at the current
    configuration q. d is the frame's distance out of the region: over the footprint (and
    within :data:`CLEARANCE_EDGE_BAND` beside it, when higher) its height above the
    clearance height; beside it and lower, its distance from the footprint's nearest edge,
    so that it does not slide in under the clearance height. g is the gradient of d. A
    frame has its row while d is within :data:`CLEARANCE_ACTIVATION` of the margin (beside,
    of the footprint). A frame may come toward the region no nearer than
    :data:`CLEARANCE_QP_MARGIN` from it; in a tracker, no farther this step than it can
    brake before that (:func:`braking_step` with the rate of d changing by at most
    sum |g_i| A_i per step). A frame already nearer keeps from coming nearer, and one
    inside the region may be made to move out (``rise``, a placement). Frames elsewhere
    get the inactive row 0 <= 1.

    Each frame is a point on the body one joint of the control model moves (the iCub's
    idle arm on ``torso_yaw``): its position and Jacobian are that joint frame's and the
    point's fixed offset, so one placo Jacobian a step serves all the frames of a body.

    Use :meth:`add_to`; it gives None for a robot without clearance frames.
    """

    def __init__(
        self,
        constraint: placo.JointSpaceHalfSpacesConstraint,
        robot: RobotModel,
        placo_robot: placo.RobotWrapper,
    ) -> None:
        self._constraint = constraint
        self._placo = placo_robot
        self._bodies = clearance_bodies(robot, placo_robot)
        self._columns = placo_joint_columns(robot, placo_robot)
        self._rows = np.zeros((len(robot.clearance_frames), len(placo_robot.state.q)))
        (x0, x1), (y0, y1) = robot.workspace.table_x, robot.workspace.table_y
        self._lo = np.array([x0, y0]) - TABLE_FOOTPRINT_MARGIN
        self._hi = np.array([x1, y1]) + TABLE_FOOTPRINT_MARGIN
        #: whether the last :meth:`update` put in any row that is not the inactive one
        self.active = False

    @classmethod
    def add_to(
        cls, solver: placo.KinematicsSolver, robot: RobotModel, placo_robot: placo.RobotWrapper
    ) -> TableClearanceRows | None:
        """Add the rows to ``solver`` of ``placo_robot`` (inactive until :meth:`update`), or
        None when the robot has no clearance frames."""
        if not robot.clearance_frames:
            return None
        n = len(robot.clearance_frames)
        constraint = solver.add_joint_space_half_spaces_constraint(
            np.zeros((n, len(placo_robot.state.q))), np.ones(n)
        )
        constraint.configure("table_clearance", "hard", 1.0)
        return cls(constraint, robot, placo_robot)

    def update(self, table_height: float, a_step: FloatArray | None = None, rise: float = 0.0) -> bool:
        """Rebuild the rows at the placo robot's configuration now, for the table top at
        ``table_height`` [m]; ``a_step`` (n,) = a_max dt^2 [rad] adds the braking rule (a
        tracker), None leaves a frame free to move up to the margin in one step (a placement).
        A frame inside the region must move ``rise`` [m] out this step (or up to the margin).

        Returns:
            whether any row is on (:attr:`active`).
        """
        found = self._frames_near(table_height + TABLE_CLEARANCE)
        margin = CLEARANCE_QP_MARGIN
        if not found:
            if self.active:
                self.release()
            return False
        q = self._placo.state.q[self._columns]
        rows = self._rows
        rows[:] = 0.0
        b = np.ones(len(rows))
        for body, T, points, near in found:
            J = self._placo.frame_jacobian(body.frame, "local_world_aligned")[:, 6:]
            tx, ty, tz = T[:3, 3].tolist()
            for j, axis, sign, d in near:
                rx, ry, rz = points[j][0] - tx, points[j][1] - ty, points[j][2] - tz
                # the point's velocity is v + w x r
                if axis == 2:
                    g = J[2] + ry * J[3] - rx * J[4]
                elif axis == 0:
                    g = sign * (J[0] + rz * J[4] - ry * J[5])
                else:
                    g = sign * (J[1] + rx * J[5] - rz * J[3])
                if d < 0.0:
                    d_down = min(d + rise, margin)
                elif d < margin:
                    d_down = d
                elif a_step is None:
                    d_down = margin
                else:
                    d_down = max(margin, d - braking_step_scalar(d - margin, float(np.abs(g) @ a_step)))
                i = int(body.indices[j])
                rows[i, self._columns] = -g
                b[i] = d - d_down - float(g @ q)
        self._constraint.A = rows
        self._constraint.b = b
        self.active = True
        return True

    def inside(self, table_height: float) -> bool:
        """Whether a clearance frame is inside the guarded region at the placo robot's
        configuration now, for the table top at ``table_height`` [m]: over the widened
        footprint and lower than the clearance height (the clearance check would refuse it)."""
        found = self._frames_near(table_height + TABLE_CLEARANCE)
        return any(d < 0.0 for _, _, _, near in found for _, axis, _, d in near if axis == 2)

    def _frames_near(self, z_clear: float) -> list[_NearFrames]:
        """The frames that get a row, by body (:data:`_NearFrames`), for clearance height ``z_clear`` [m]."""
        (lo_x, lo_y), (hi_x, hi_y) = self._lo.tolist(), self._hi.tolist()
        margin, reach = CLEARANCE_QP_MARGIN, CLEARANCE_ACTIVATION
        # in plain floats: a handful of points, where numpy's per-call overhead would cost
        # more than the arithmetic
        found: list[_NearFrames] = []
        for body in self._bodies:
            T = self._placo.get_T_world_frame(body.frame)
            points = (body.offsets @ T[:3, :3].T + T[:3, 3]).tolist()  # (k, 3) in the world
            near = []
            for j, (x, y, z) in enumerate(points):
                height = z - z_clear
                beyond_x, beyond_y = max(lo_x - x, x - hi_x), max(lo_y - y, y - hi_y)
                outside = max(beyond_x, beyond_y)
                low = height < margin
                if outside <= 0.0 or (not low and outside < CLEARANCE_EDGE_BAND):
                    if height < margin + reach:
                        near.append((j, 2, 1.0, height))
                elif low and outside < reach:
                    axis = 0 if beyond_x >= beyond_y else 1
                    toward_lo = (x < lo_x) if axis == 0 else (y < lo_y)
                    near.append((j, axis, -1.0 if toward_lo else 1.0, outside))
            if near:
                found.append((body, T, points, near))
        return found

    @property
    def A(self) -> FloatArray:
        """(frames, placo nq) the rows now."""
        return np.array(self._constraint.A)

    @property
    def b(self) -> FloatArray:
        """(frames,) their bounds now."""
        return np.array(self._constraint.b)

    def release(self) -> None:
        """Make every row inactive until the next :meth:`update`."""
        self._rows[:] = 0.0
        self._constraint.A = self._rows
        self._constraint.b = np.ones(len(self._rows))
        self.active = False
