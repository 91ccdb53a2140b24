"""The shared robot interface: validation of joint values, neutral posture, frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import JointValueError, RobotModelError, UnknownFrameError
from tableclean.robots import ICubArmModel, KukaLwrModel, RobotModel, TableWorkspace

MODELS = {
    "icub-right": ICubArmModel("right"),
    "icub-left": ICubArmModel("left"),
    "kuka": KukaLwrModel(),
}


@pytest.mark.parametrize("name", MODELS)
def test_neutral_configuration_is_inside_the_limits(name: str) -> None:
    model = MODELS[name]
    q = model.neutral()
    assert np.all(q >= model.limits.lower) and np.all(q <= model.limits.upper)
    model.check_q(q)  # does not raise


@pytest.mark.parametrize("name", MODELS)
def test_joint_values_of_wrong_length_raise(name: str) -> None:
    model = MODELS[name]
    with pytest.raises(JointValueError, match=rf"shape \({model.nq},\)"):
        model.tool_pose(np.zeros(model.nq + 1))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_joint_values_raise_and_name_the_joint(bad: float) -> None:
    model = MODELS["kuka"]
    q = model.neutral()
    q[3] = bad
    with pytest.raises(JointValueError, match="lwr_joint_4"):
        model.tool_pose(q)


def test_values_outside_the_limits_raise_where_limits_are_required() -> None:
    model = MODELS["icub-right"]
    q = model.neutral()
    q[6] = 0.0  # the elbow's lower limit is 5.5 deg
    with pytest.raises(JointValueError, match=r"r_elbow=0\.0000 not in"):
        model.check_q(q)
    model.tool_pose(q)  # forward kinematics accepts any finite q
    assert model.clip_to_limits(q)[6] == pytest.approx(model.limits.lower[6])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-10.0, 10.0), min_size=10, max_size=10))
def test_clip_to_limits_always_lands_inside_the_position_limits(values: list[float]) -> None:
    model = MODELS["icub-left"]
    q = model.clip_to_limits(np.array(values))
    assert np.all(q >= model.limits.lower) and np.all(q <= model.limits.upper)


def test_shoulder_cable_constraints_are_checked_with_the_limits() -> None:
    model = MODELS["icub-right"]
    q = model.neutral()
    assert np.all(model.joint_inequalities.violation(q) < 0)
    # shoulder pitch -95 deg, roll 0, yaw 80 deg: 1.71 (t0 - t1 - t2) = -299 is fine,
    # but pitch -95, roll 160, yaw 80 gives t1 + t2 = 240 > 213.3
    q[3:6] = np.deg2rad([-95.0, 160.0, 80.0])
    q = model.clip_to_limits(q)
    with pytest.raises(JointValueError, match=r"shoulder cable: t1 \+ t2 <= 213.3"):
        model.check_q(q)


def test_unknown_frame_and_camera_list_the_available_names() -> None:
    model = MODELS["kuka"]
    with pytest.raises(UnknownFrameError, match=r"Available frame names: .*brush"):
        model.frame_pose(model.neutral(), "sponge")
    with pytest.raises(UnknownFrameError, match="no camera of its own"):
        model.camera_pose(model.neutral())
    with pytest.raises(UnknownFrameError, match="Available cameras: right, left"):
        MODELS["icub-right"].camera_pose(MODELS["icub-right"].neutral(), "middle")


def test_bad_urdf_text_raises_a_model_error() -> None:
    workspace = TableWorkspace((0, 1), (0, 1), (0, 1), (0, 1), (0.0,))
    with pytest.raises(RobotModelError, match="pinocchio cannot load"):
        RobotModel(
            "<robot name='x'><link name='a'/><joint/></robot>",
            name="x",
            tool_frame="a",
            camera_frames={},
            workspace=workspace,
            neutral=[],
        )
