"""Converged placo IK that puts the tool on the table, palm-down."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.control import PlacementConfig, ToolPlacer, place_tool, tilt_target
from tableclean.control.command_safety import TABLE_CLEARANCE, check_table_clearance
from tableclean.errors import PlacementError, TableCleanError, UnsafeCommandError
from tableclean.robots import ICubArmModel, KukaLwrModel
from tableclean.robots.urdf_editor import rpy_to_matrix

PAPER_HEIGHTS = (-0.05, -0.10, -0.15)


def test_a_placement_given_the_table_height_keeps_the_idle_arm_off_the_table() -> None:
    """The approach placement of a right-arm wipe at h_t = -0.01 m, near the table's near edge,
    from a leaning start posture (demo 425 of round 1's set): placed freely, the torso's roll
    brings the idle left forearm 0.2 cm above the table, over it. Given the table height, the
    placement's clearance rows keep every idle-arm frame out, and the tool still gets there."""
    recorded = np.load(Path(__file__).with_name("idle_arm_clearance_placement.npz"))
    robot = ICubArmModel("right")
    placer = ToolPlacer(robot, PlacementConfig(max_iterations=100))
    position, height = recorded["position"], float(recorded["table_height"])
    free = placer.place(position, q_start=recorded["q_start"])
    with pytest.raises(UnsafeCommandError, match="l_forearm"):
        check_table_clearance(robot, free.q[None], height)
    kept = placer.place(position, q_start=recorded["q_start"], table_height=height)
    assert kept.converged and free.converged
    assert check_table_clearance(robot, kept.q[None], height) >= TABLE_CLEARANCE
    # the rows are off again without the height: the same posture as the first placement
    np.testing.assert_array_equal(placer.place(position, q_start=recorded["q_start"]).q, free.q)
    # started where the free placement ended, the tool is already there but the forearm is low:
    # that start is not an answer; the arm moves out and the tool gets back
    again = placer.place(position, q_start=free.q, table_height=height)
    assert again.converged and again.iterations > 1
    assert check_table_clearance(robot, again.q[None], height) >= TABLE_CLEARANCE
    # a step is not enough to move it out (5 mm a step): not converged, and an error on request
    short = ToolPlacer(robot, PlacementConfig(max_iterations=1))
    assert not short.place(position, q_start=free.q, table_height=height).converged
    with pytest.raises(PlacementError, match="stayed in the region the table clearance check guards"):
        short.place(position, q_start=free.q, table_height=height, require_convergence=True)
    with pytest.raises(TableCleanError, match="table_height"):
        placer.place(position, table_height=float("nan"))


@pytest.mark.parametrize("arm", ["right", "left"])
def test_every_point_of_the_paper_table_is_reached_palm_down(arm: str) -> None:
    robot = ICubArmModel(arm)
    placer = ToolPlacer(robot)
    for z in PAPER_HEIGHTS:
        for x, y in robot.workspace.reach_grid(5):
            result = placer.place([x, y, z])
            assert result.position_error < 5e-3, (x, y, z, result)
            assert result.orientation_error < 0.05, (x, y, z, result)
            robot.check_q(result.q)  # inside the joint limits
            # the reported pose is the model's forward kinematics of q
            np.testing.assert_allclose(robot.tool_pose(result.q)[:3, 3], [x, y, z], atol=5e-3)
            assert robot.tool_pose(result.q)[2, 2] < -np.cos(0.05)


def test_kuka_brush_reaches_its_table_pointing_down() -> None:
    robot = KukaLwrModel()
    placer = ToolPlacer(robot)
    for x, y in robot.workspace.reach_grid(5):
        result = placer.place([x, y, robot.workspace.heights[0]])
        assert result.position_error < 5e-3 and result.orientation_error < 0.05, (x, y, result)


def test_start_aligned_with_the_target_axis_is_well_defined() -> None:
    # The KUKA's neutral brush already points exactly down; placo's axis-align
    # task would produce NaN here.
    robot = KukaLwrModel()
    result = place_tool(robot, robot.tool_pose(robot.neutral())[:3, 3] + [0.02, 0.0, 0.0])
    assert result.converged and np.isfinite(result.q).all()


def test_unreachable_point_is_not_reported_as_reached() -> None:
    robot = ICubArmModel("right")
    result = place_tool(robot, [-1.5, 0.1, -0.1], config=PlacementConfig(max_iterations=50))
    assert not result.converged and result.position_error > 0.5
    robot.check_q(result.q)  # still a safe configuration
    with pytest.raises(PlacementError, match="out of reach"):
        place_tool(
            robot,
            [-1.5, 0.1, -0.1],
            config=PlacementConfig(max_iterations=50),
            require_convergence=True,
        )


@pytest.mark.parametrize("bad", [[np.nan, 0.0, 0.0], [0.0, 0.0], [0.0, np.inf, 0.0]])
def test_bad_targets_raise_the_package_error(bad: list[float]) -> None:
    with pytest.raises(TableCleanError, match="position must be 3 finite numbers"):
        place_tool(KukaLwrModel(), bad)


def test_zero_tool_axis_raises() -> None:
    with pytest.raises(TableCleanError, match="tool_axis"):
        place_tool(KukaLwrModel(), [0.5, 0.0, 0.0], tool_axis=[0.0, 0.0, 0.0])


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-1.5, 1.5), st.floats(-3.0, 3.0))
def test_tilt_target_aligns_z_and_keeps_the_yaw(roll: float, pitch: float, yaw: float) -> None:
    R = rpy_to_matrix(np.array([roll, pitch, yaw]))
    down = np.array([0.0, 0.0, -1.0])
    target = tilt_target(R, down)
    np.testing.assert_allclose(target[:, 2], down, atol=1e-9)
    np.testing.assert_allclose(target @ target.T, np.eye(3), atol=1e-9)
    # the shortest turn: no rotation about the target axis beyond what tilting needs
    if R[:, 2] @ down > -0.99:
        angle = np.arccos(np.clip((np.trace(R.T @ target) - 1) / 2, -1, 1))
        assert angle == pytest.approx(np.arccos(np.clip(R[:, 2] @ down, -1, 1)), abs=1e-6)
