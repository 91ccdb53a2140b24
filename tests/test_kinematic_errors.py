"""Simulated kinematic errors: encoder offsets and a wrong camera calibration."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.errors import SimulationError
from tableclean.robots import ICubArmModel
from tableclean.sim import KinematicErrors, TrueKinematics
from tableclean.vision import PinholeCamera

DEG = np.pi / 180


@pytest.fixture(scope="module")
def right() -> ICubArmModel:
    return ICubArmModel("right")


def test_without_errors_the_truth_is_the_model(right: ICubArmModel) -> None:
    truth = TrueKinematics(right, KinematicErrors.none())
    q = right.neutral()
    np.testing.assert_array_equal(truth.camera_pose(q), right.camera_pose(q))
    np.testing.assert_array_equal(truth.tool_pose(q), right.tool_pose(q))
    assert KinematicErrors.none().true_camera(PinholeCamera()) == PinholeCamera()


def test_encoder_offsets_move_the_true_joints(right: ICubArmModel) -> None:
    errors = KinematicErrors({"torso_pitch": 2 * DEG, "r_elbow": -1 * DEG})
    truth = TrueKinematics(right, errors)
    q = right.neutral()
    expected = q.copy()
    expected[0] += 2 * DEG
    expected[right.joint_names.index("r_elbow")] -= 1 * DEG
    np.testing.assert_allclose(truth.true_q(q), expected)
    np.testing.assert_allclose(truth.encoder_q(truth.true_q(q)), q)
    np.testing.assert_allclose(truth.camera_pose(q), right.camera_pose(expected))
    assert np.linalg.norm(truth.tool_pose(q)[:3, 3] - right.tool_pose(q)[:3, 3]) > 5e-3


def test_a_neck_offset_moves_the_camera_but_not_the_hand(right: ICubArmModel) -> None:
    truth = TrueKinematics(right, KinematicErrors({"neck_pitch": 2 * DEG}))
    q = right.neutral()
    np.testing.assert_allclose(truth.tool_pose(q), right.tool_pose(q), atol=1e-12)
    R_err = right.camera_pose(q)[:3, :3].T @ truth.camera_pose(q)[:3, :3]
    angle = np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))
    assert angle == pytest.approx(2 * DEG, abs=1e-9)


def test_intrinsics_error_scales_the_true_focal_length() -> None:
    true = KinematicErrors(fx_error=0.03, cy_error=2.0).true_camera(PinholeCamera())
    assert true.fx == pytest.approx(225.9 * 1.03) and true.cy == pytest.approx(115.5) and true.fy == 227.0


def test_default_errors_are_a_few_degrees_on_a_few_joints() -> None:
    errors = KinematicErrors.default_for("left")
    degrees = np.rad2deg(np.abs(list(errors.joint_offsets.values())))
    assert 2 <= len(degrees) <= 5 and ((degrees >= 1) & (degrees <= 3)).all()
    assert "l_shoulder_pitch" in errors.joint_offsets and 0 < errors.fx_error <= 0.05
    TrueKinematics(ICubArmModel("left"), errors)  # every name exists on the left arm model


def test_bad_errors_are_rejected_naming_the_joints(right: ICubArmModel) -> None:
    with pytest.raises(SimulationError, match=r"no joint head_roll.*Free joints: torso_pitch"):
        TrueKinematics(right, KinematicErrors({"head_roll": DEG}))
    with pytest.raises(SimulationError, match="10 deg"):
        KinematicErrors({"torso_pitch": 20 * DEG})
    with pytest.raises(SimulationError, match="fx_error"):
        KinematicErrors(fx_error=float("nan"))
