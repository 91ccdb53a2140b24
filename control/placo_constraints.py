"""Joint-space inequalities of a :class:`RobotModel` as placo half-space constraints.

placo's ``JointSpaceHalfSpacesConstraint`` keeps A q <= b on its own
configuration vector, which starts with the 7 floating-base coordinates; this
module maps rows written on the model's joints into that layout.
"""

from __future__ import annotations

import numpy as np
import placo
from numpy.typing import NDArray

from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]


def placo_joint_columns(robot: RobotModel, placo_robot: placo.RobotWrapper) -> NDArray[np.intp]:
    """Index in placo's q of each of the model's joints, shape (n,)."""
    return np.array([placo_robot.get_joint_offset(name) for name in robot.joint_names], dtype=np.intp)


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
