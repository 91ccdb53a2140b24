"""The offline IPOPT trajectory IK: casadi kinematics, agreement with the QP, re-timing."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.control import TrajectoryTracker, check_joint_trajectory
from tableclean.control.offline_ik import (
    OfflineIkConfig,
    OfflineIkResult,
    casadi_frame_pose,
    solve_offline_ik,
)
from tableclean.errors import TrajectoryInputError
from tableclean.robots import ICubArmModel, KukaLwrModel

from wipe_paths import circle

ICUB = ICubArmModel("right")


@pytest.mark.parametrize("robot", [ICUB, KukaLwrModel()], ids=["icub", "kuka"])
def test_casadi_kinematics_equal_pinocchio(robot: ICubArmModel | KukaLwrModel) -> None:
    fk = casadi_frame_pose(robot, robot.tool_frame)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(robot.limits.lower, robot.limits.upper)
        np.testing.assert_allclose(np.array(fk(q)), robot.tool_pose(q), atol=1e-12)


@pytest.fixture(scope="module")
def tracked_and_offline() -> tuple:
    tracked = TrajectoryTracker(ICUB).track(circle(ICUB, n=80), -0.10, duration=6.0)
    wipe = tracked.wipe
    offline = solve_offline_ik(
        ICUB, tracked.target_positions[wipe], tracked.q[wipe][0], tracked.dt, table_height=-0.10
    )
    return tracked, offline


def test_ipopt_and_the_per_tick_qp_agree_on_the_tool_path(tracked_and_offline: tuple) -> None:
    tracked, offline = tracked_and_offline
    assert offline.success, offline.status
    gap = np.linalg.norm(offline.tool_positions - tracked.tool_positions[tracked.wipe], axis=1)
    assert gap.max() < 2e-3
    assert np.median(offline.position_errors) < 1e-4


def test_ipopt_solution_respects_every_limit(tracked_and_offline: tuple) -> None:
    _, offline = tracked_and_offline
    check_joint_trajectory(ICUB, offline.q, offline.dt, offline.q[0], start_at_rest=False)
    assert offline.safety is not None and offline.refusal == ""
    z = offline.tool_positions[1:, 2]
    assert np.all(z >= -0.10 - 0.010 - 1e-6) and np.all(z <= -0.10 - 0.002 + 1e-6)  # 2-10 N band


def _too_fast(free_time: bool = False, config: OfflineIkConfig | None = None) -> OfflineIkResult:
    """The offline IK of a 40-sample circle asked for in 0.4 s: 10 ms per sample is far beyond
    the joint velocity limits; the guess is the tracker's 8 s motion."""
    tracked = TrajectoryTracker(ICUB).track(circle(ICUB, n=40), -0.10, duration=8.0)
    wipe = tracked.wipe
    return solve_offline_ik(
        ICUB,
        tracked.target_positions[wipe],
        tracked.q[wipe][0],
        0.01,
        q_guess=tracked.q[wipe],
        free_time=free_time,
        config=config,
    )


def test_free_time_retimes_a_too_fast_path_to_the_rate_limits() -> None:
    offline = _too_fast(free_time=True)
    assert offline.dt > 0.02  # slowed down
    report = check_joint_trajectory(ICUB, offline.q, offline.dt, offline.q[0], start_at_rest=False)
    assert report.peak_velocity_ratio > 0.5  # and not slower than the limits need
    assert np.median(offline.position_errors) < 1e-3


def test_an_unconverged_solve_reports_its_last_iterate_as_unsafe() -> None:
    # the rate limits cannot be met in that time; 3 iterations stop far from feasible
    offline = _too_fast(config=OfflineIkConfig(max_iterations=3))
    assert not offline.success and "Maximum_Iterations" in offline.status
    assert offline.safety is None
    assert "velocity limit" in offline.refusal or "acceleration" in offline.refusal


@pytest.mark.parametrize(
    ("targets", "dt"), [(np.zeros((2, 3)), 0.05), (np.zeros((10, 2)), 0.05), (np.zeros((10, 3)), -1.0)]
)
def test_bad_input_raises_the_package_error(targets: np.ndarray, dt: float) -> None:
    with pytest.raises(TrajectoryInputError):
        solve_offline_ik(ICUB, targets, ICUB.neutral(), dt)
