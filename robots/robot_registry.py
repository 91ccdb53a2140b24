"""Robots by name, for the command line and configuration files."""

from __future__ import annotations

from collections.abc import Mapping

from tableclean.errors import UnknownArmError, UnknownRobotError
from tableclean.robots.icub import ICubArmModel
from tableclean.robots.kuka_lwr import KukaLwrModel
from tableclean.robots.robot_model import RobotModel

ROBOT_NAMES = ("icub", "kuka")


def load_robot(name: str, arm: str | None = None, locked: Mapping[str, float] | None = None) -> RobotModel:
    """Build a robot's control model.

    Args:
        name: ``icub`` or ``kuka``.
        arm: for the iCub, ``right`` (default) or ``left``; the KUKA has one arm,
            so only ``None`` or ``right`` are accepted.
        locked: for the iCub, values [rad] of locked joints (neck, eyes, ...).

    Raises:
        UnknownRobotError: ``name`` is not a known robot.
        UnknownArmError: the arm does not exist on that robot.
    """
    if name == "icub":
        return ICubArmModel(arm or "right", locked)
    if name == "kuka":
        if arm not in (None, "right"):
            raise UnknownArmError(f"the KUKA LWR4+ has a single arm; got arm={arm!r}. Leave arm unset.")
        if locked:
            raise UnknownRobotError("the KUKA LWR4+ has no lockable joints; pass locked=None")
        return KukaLwrModel()
    raise UnknownRobotError(f"unknown robot {name!r}; available robots: {', '.join(ROBOT_NAMES)}")
