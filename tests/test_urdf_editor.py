"""URDF text edits: rotations, locked joints, added joints, snapped angles, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import RobotModelError, UnknownFrameError
from tableclean.robots.kuka_lwr import kuka_urdf
from tableclean.robots.urdf_editor import (
    UrdfEditor,
    axis_angle_matrix,
    matrix_to_rpy,
    rpy_to_matrix,
)

angles = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_rpy_round_trips_through_the_matrix(roll: float, pitch: float, yaw: float) -> None:
    R = rpy_to_matrix(np.array([roll, pitch, yaw]))
    np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(R)), R, atol=1e-9)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_rpy_matches_pinocchio_convention() -> None:
    rpy = np.array([0.3, -0.7, 1.9])
    np.testing.assert_allclose(rpy_to_matrix(rpy), pin.rpy.rpyToMatrix(*rpy), atol=1e-12)


def test_gimbal_lock_rpy_still_round_trips() -> None:
    R = rpy_to_matrix(np.array([0.4, np.pi / 2, -0.2]))
    np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(R)), R, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.floats(-2.9, 2.9), st.floats(-2.0, 2.0))
def test_locked_joint_keeps_the_pose_it_had_at_that_value(q3: float, q4: float) -> None:
    full = pin.buildModelFromXML(kuka_urdf())
    data = full.createData()
    editor = UrdfEditor(kuka_urdf())
    editor.lock_joints({"lwr_joint_3": q3, "lwr_joint_4": q4})
    reduced = pin.buildModelFromXML(editor.to_string())
    assert reduced.nq == 5
    q_full = np.array([0.1, -0.4, q3, q4, 0.3, 0.8, -0.2])
    q_red = q_full[[0, 1, 4, 5, 6]]
    pin.framesForwardKinematics(full, data, q_full)
    rdata = reduced.createData()
    pin.framesForwardKinematics(reduced, rdata, q_red)
    T_full = data.oMf[full.getFrameId("brush")].homogeneous
    T_red = rdata.oMf[reduced.getFrameId("brush")].homogeneous
    np.testing.assert_allclose(T_red, T_full, atol=1e-12)


def test_axis_angle_matrix_rotates_about_the_axis() -> None:
    axis = np.array([1.0, 2.0, -0.5])
    R = axis_angle_matrix(axis, 0.8)
    np.testing.assert_allclose(R @ axis, axis, atol=1e-12)
    assert np.arccos((np.trace(R) - 1) / 2) == pytest.approx(0.8)


def test_snapping_replaces_rounded_right_angles_only() -> None:
    text = (
        "<robot name='r'><link name='a'/><link name='b'/>"
        "<joint name='j' type='fixed'><parent link='a'/><child link='b'/>"
        "<origin xyz='0 0 0' rpy='1.5708 0.3 3.14159'/></joint></robot>"
    )
    editor = UrdfEditor(text)
    assert editor.snap_origin_angles() == 2
    rpy = [float(v) for v in editor.to_string().split('rpy="')[1].split('"')[0].split()]
    assert rpy == [np.pi / 2, 0.3, np.pi]


def test_added_revolute_joint_appears_in_pinocchio() -> None:
    editor = UrdfEditor(kuka_urdf())
    editor.add_joint(
        "extra",
        "brush",
        "extra_link",
        np.eye(4),
        joint_type="revolute",
        axis=np.array([0.0, 0.0, 1.0]),
        limits=(-1.0, 1.0, 2.0, 5.0),
    )
    model = pin.buildModelFromXML(editor.to_string())
    assert model.nq == 8 and model.existFrame("extra_link")
    assert model.velocityLimit[-1] == pytest.approx(2.0)


def test_bad_documents_and_names_raise_clear_errors() -> None:
    with pytest.raises(RobotModelError, match="not valid URDF XML"):
        UrdfEditor("<robot")
    with pytest.raises(RobotModelError, match="expected a <robot> root"):
        UrdfEditor("<sdf/>")
    editor = UrdfEditor(kuka_urdf())
    with pytest.raises(UnknownFrameError, match="Available joints: lwr_joint_1"):
        editor.lock_joint("elbow", 0.0)
    with pytest.raises(UnknownFrameError, match="Available links"):
        editor.add_joint("j", "nowhere", "c", np.eye(4))
    with pytest.raises(RobotModelError, match="only revolute joints can be locked"):
        editor.lock_joint("brush_joint", 0.0)
    with pytest.raises(RobotModelError, match="known packages"):
        UrdfEditor(
            "<robot name='r'><link name='a'><visual><geometry><mesh filename='package://x/m.stl'/>"
            "</geometry></visual></link></robot>"
        ).resolve_package_uris({"iCub": "/tmp"})  # type: ignore[dict-item]
