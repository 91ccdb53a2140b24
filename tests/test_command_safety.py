"""The safety check refuses every unsafe joint trajectory, whole."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.control import check_joint_trajectory, check_table_clearance
from tableclean.errors import UnsafeCommandError
from tableclean.robots import ICubArmModel, KukaLwrModel

ROBOT = ICubArmModel("right")
DT = 0.01


def _slow_motion() -> np.ndarray:
    q0 = ROBOT.neutral()
    s = np.linspace(0.0, 1.0, 200)[:, None]
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    return q0 + s * np.full(ROBOT.nq, 0.1)


def test_a_slow_motion_inside_the_limits_passes_with_its_margins() -> None:
    q = _slow_motion()
    report = check_joint_trajectory(ROBOT, q, DT, q[0])
    assert 0.0 < report.peak_velocity_ratio < 1.0
    assert report.min_limit_distance > 0.0 and report.max_inequality_value < 0.0


def test_first_sample_must_be_the_current_configuration() -> None:
    q = _slow_motion()
    with pytest.raises(UnsafeCommandError, match="first sample must equal the current configuration"):
        check_joint_trajectory(ROBOT, q, DT, q[0] + 1e-3)


def test_non_finite_samples_are_refused() -> None:
    q = _slow_motion()
    q[17, 4] = np.nan
    with pytest.raises(UnsafeCommandError, match="sample 17 of joint r_shoulder_roll is not finite"):
        check_joint_trajectory(ROBOT, q, DT, q[0])


def test_positions_outside_the_limits_are_refused() -> None:
    q = _slow_motion()
    q[50:, 6] = ROBOT.limits.upper[6] + 0.01
    with pytest.raises(UnsafeCommandError, match="sample 50: r_elbow"):
        check_joint_trajectory(ROBOT, q, 1.0, q[0])


def test_shoulder_cable_violations_are_refused() -> None:
    q = np.repeat(ROBOT.neutral()[None], 3, axis=0)
    q[1:, 3:6] = np.deg2rad([-90.0, 150.0, 80.0])  # t1 + t2 = 230 > 213.3
    with pytest.raises(UnsafeCommandError, match="shoulder cable"):
        check_joint_trajectory(ROBOT, q, 10.0, q[0])


def test_steps_faster_than_the_velocity_limit_are_refused() -> None:
    q = _slow_motion()
    q[100:, 0] += 0.05  # a 0.05 rad jump in one 10 ms step: 5 rad/s on the torso
    with pytest.raises(UnsafeCommandError, match="step 100 of torso_pitch"):
        check_joint_trajectory(ROBOT, q, DT, q[0])


def test_a_trajectory_ending_in_motion_is_refused_when_it_must_end_at_rest() -> None:
    s = np.linspace(0.0, 1.0, 31)[:, None]  # 0.1 rad in 0.3 s, minimum jerk: at rest at both ends
    q = ROBOT.neutral() + (10 * s**3 - 15 * s**4 + 6 * s**5) * np.full(ROBOT.nq, 0.1)
    check_joint_trajectory(ROBOT, q, DT, q[0], end_at_rest=True)
    cut = q[:16]  # stops mid-motion at 0.6 rad/s: a step of 6 a_max dt^2
    check_joint_trajectory(ROBOT, cut, DT, cut[0])  # the default does not ask for rest
    with pytest.raises(UnsafeCommandError, match=r"does not end at rest: .* at its last sample"):
        check_joint_trajectory(ROBOT, cut, DT, cut[0], end_at_rest=True)
    # a last step the joints can brake from in one sample is at rest
    braking = np.vstack([q[:-1], q[-2] + 0.5 * ROBOT.limits.acceleration * DT**2])
    check_joint_trajectory(ROBOT, braking, DT, braking[0], end_at_rest=True)


def test_accelerations_above_the_limit_are_refused() -> None:
    q = np.repeat(ROBOT.neutral()[None], 4, axis=0)
    # from rest to 0.5 rad/s in one 10 ms step: 50 rad/s^2 > 10 rad/s^2, velocity fine
    q[2:, 3] += 0.005 * np.arange(1, 3)
    with pytest.raises(UnsafeCommandError, match="accelerates at"):
        check_joint_trajectory(ROBOT, q, DT, q[0])


@pytest.mark.parametrize("shape", [(0, 10), (5, 9), (10,)])
def test_wrong_shapes_and_periods_are_refused(shape: tuple[int, ...]) -> None:
    with pytest.raises(UnsafeCommandError, match="shape"):
        check_joint_trajectory(ROBOT, np.zeros(shape), DT, ROBOT.neutral())
    with pytest.raises(UnsafeCommandError, match="sample period"):
        check_joint_trajectory(ROBOT, _slow_motion(), 0.0, ROBOT.neutral())


def test_table_clearance_is_measured_over_the_table_only_and_refused_below_the_bound() -> None:
    """The right-arm model's clearance frames are the idle left arm's: its lowest one over the
    table's footprint, from an independent forward kinematics per frame, is the margin."""
    assert ROBOT.clearance_frames[0] == "l_elbow" and len(ROBOT.clearance_frames) == 6
    q = _slow_motion()[::20]
    (x0, x1), (y0, y1) = ROBOT.workspace.table_x, ROBOT.workspace.table_y
    margin = 1.0  # count the frames wherever they are, so that the neutral posture has some
    heights = [
        ROBOT.frame_pose(qk, frame)[2, 3]
        for qk in q
        for frame in ROBOT.clearance_frames
        if x0 - margin <= ROBOT.frame_pose(qk, frame)[0, 3] <= x1 + margin
        and y0 - margin <= ROBOT.frame_pose(qk, frame)[1, 3] <= y1 + margin
    ]
    table = min(heights) - 0.20
    assert check_table_clearance(ROBOT, q, table, margin=margin) == pytest.approx(0.20, abs=1e-12)
    with pytest.raises(UnsafeCommandError, match=r"l_\w+ is 3.0 cm above the table \(over it\)"):
        check_table_clearance(ROBOT, q, min(heights) - 0.03, margin=margin)
    # far from the footprint nothing counts; a model without clearance frames checks nothing
    assert check_table_clearance(ROBOT, q, min(heights) - 0.03, margin=-1.0) == np.inf
    kuka = KukaLwrModel()
    assert kuka.clearance_frames == ()
    assert check_table_clearance(kuka, np.zeros((3, kuka.nq)), 10.0) == np.inf
    with pytest.raises(UnsafeCommandError, match="shape"):
        check_table_clearance(ROBOT, q[:, :3], table)
