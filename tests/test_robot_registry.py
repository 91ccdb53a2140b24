"""Robots by name."""

from __future__ import annotations

import pytest

from tableclean.errors import TableCleanError, UnknownArmError, UnknownRobotError
from tableclean.robots import ICubArmModel, KukaLwrModel, load_robot


def test_load_robot_gives_each_model() -> None:
    assert isinstance(load_robot("kuka"), KukaLwrModel)
    left = load_robot("icub", "left")
    assert isinstance(left, ICubArmModel) and left.arm == "left"
    assert load_robot("icub").tool_frame == "r_sponge"  # the right arm by default


def test_unknown_robot_raises_with_the_available_names() -> None:
    with pytest.raises(UnknownRobotError, match="available robots: icub, kuka"):
        load_robot("nao")


def test_unknown_arm_raises_for_both_robots() -> None:
    with pytest.raises(UnknownArmError, match="expected one of: right, left"):
        load_robot("icub", "third")
    with pytest.raises(UnknownArmError, match="single arm"):
        load_robot("kuka", "left")


def test_errors_share_the_package_base_class() -> None:
    with pytest.raises(TableCleanError):
        load_robot("nao")
