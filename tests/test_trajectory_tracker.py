"""Kinematic tracking at table height: accuracy, force band, limits, bad input."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import placo
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tableclean.cleaning_pipeline import random_table_scene
from tableclean.control import SpongeContact, TrackerConfig, TrajectoryTracker
from tableclean.control.command_safety import (
    TABLE_CLEARANCE,
    TABLE_FOOTPRINT_MARGIN,
    check_table_clearance,
)
from tableclean.control.placo_constraints import (
    CLEARANCE_QP_MARGIN,
    TableClearanceRows,
    braking_step,
    clearance_bodies,
    placo_joint_columns,
    placo_joint_slice,
)
from tableclean.control.tool_placement import ToolPlacer
from tableclean.control.trajectory_tracker import CLOSED_LOOP_TRACKING, FORCE_TOLERANCE
from tableclean.errors import (
    OutOfReachError,
    TableCleanError,
    TrackingError,
    TrajectoryInputError,
    UnsafeCommandError,
)
from tableclean.robots import ICubArmModel, KukaLwrModel
from tableclean.robots.icub import ICUB_TABLE_X, ICUB_TABLE_Y, NEUTRAL_ARM, arm_joint_names
from tableclean.sim.wipe_teacher import TeacherConfig, lentil_drag, marker_wipe

from wipe_paths import circle, zigzag

ROBOTS = {"right": ICubArmModel("right"), "left": ICubArmModel("left"), "kuka": KukaLwrModel()}
TRACKERS = {name: TrajectoryTracker(robot) for name, robot in ROBOTS.items()}
CASES = [
    (arm, h, shape)
    for arm in ("right", "left")
    for h in (-0.05, -0.10, -0.15)
    for shape in ("circle", "zigzag")
]


def _check_tracking(name: str, path: np.ndarray, height: float) -> None:
    robot, tracker = ROBOTS[name], TRACKERS[name]
    result = tracker.track(path, height, duration=10.0)
    wipe = result.wipe
    errors = result.position_errors[wipe]
    assert np.median(errors) < 1e-3 and errors.max() < 3e-3
    assert result.axis_errors[wipe].max() < 0.02  # sponge or brush stays down
    # the planar path is the one asked for, at the contact height of the target force
    np.testing.assert_allclose(result.target_positions[wipe][:, :2], path)
    # zero joint-limit and shoulder-constraint violations
    assert np.all(result.q >= robot.limits.lower) and np.all(result.q <= robot.limits.upper)
    assert np.all(robot.joint_inequalities.violation(result.q) <= 0.0)
    forces = result.normal_forces[wipe]
    assert forces.min() >= tracker.contact.force_min and forces.max() <= tracker.contact.force_max
    assert result.safety.peak_velocity_ratio <= 1.0 + 1e-6


@pytest.mark.parametrize(("arm", "height", "shape"), CASES)
def test_icub_tracks_circle_and_zigzag_wipes_at_paper_heights(arm: str, height: float, shape: str) -> None:
    path = (circle if shape == "circle" else zigzag)(ROBOTS[arm])
    _check_tracking(arm, path, height)


@pytest.mark.parametrize("shape", ["circle", "zigzag"])
def test_kuka_brush_tracks_wipes_on_its_table(shape: str) -> None:
    robot = ROBOTS["kuka"]
    _check_tracking("kuka", (circle if shape == "circle" else zigzag)(robot), 0.0)


def test_kuka_brush_follows_a_given_yaw() -> None:
    robot = ROBOTS["kuka"]
    path = zigzag(robot)
    yaw = np.pi + 0.4 * np.sin(np.linspace(0.0, 2.0 * np.pi, len(path)))
    result = TRACKERS["kuka"].track(np.column_stack([path, yaw]), 0.0, duration=10.0)
    assert result.yaw_errors[result.wipe].max() < 0.02
    assert np.median(result.position_errors[result.wipe]) < 1e-3


def test_a_wipe_that_falls_behind_is_tracked_again_from_other_approach_postures() -> None:
    """The left arm at -0.15 m, a 5 mm circle at (-0.20, -0.05) m: from the home posture's
    approach the wipe slides into a posture with joints on their bounds and falls 8.5 mm behind."""
    robot = ROBOTS["left"]
    t = np.linspace(0.0, 2.0 * np.pi, 100)
    path = np.column_stack([-0.20 + 0.005 * np.cos(t), -0.05 + 0.005 * np.sin(t)])
    once = TRACKERS["left"].track(path, -0.15, duration=2.0)  # the default tracks once
    assert once.retries == 0 and once.position_errors[once.wipe].max() > 5e-3
    retrying = TrajectoryTracker(robot, config=CLOSED_LOOP_TRACKING)
    result = retrying.track(path, -0.15, duration=2.0)
    assert 1 <= result.retries <= CLOSED_LOOP_TRACKING.retry_postures
    assert result.position_errors[result.wipe].max() < 1e-3
    # the same start, the same limits, and an approach that keeps the tool above the descent
    np.testing.assert_array_equal(result.q[0], robot.neutral())
    assert np.all(result.q >= robot.limits.lower) and np.all(result.q <= robot.limits.upper)
    assert np.all(robot.joint_inequalities.violation(result.q) <= 0.0)
    descent_start = result.target_positions[result.wipe_start, 2] + TrackerConfig().approach_height
    approach = result.tool_positions[: np.argmax(result.tick_seconds > 0), 2]
    assert approach.min() >= descent_start - 1e-3
    # a wipe that tracks the first time is left as it is
    middle = circle(robot)
    plain = retrying.track(middle, -0.15, duration=10.0)
    alone = TRACKERS["left"].track(middle, -0.15, duration=10.0)
    assert plain.retries == 0
    np.testing.assert_array_equal(plain.q, alone.q)
    # so is one that lags only as it leaves rest: a 16 cm line at 16 cm/s from its first
    # sample, 2.7 mm behind at its fifth, under 1 mm after the first 0.1 s (retry_after)
    right = ROBOTS["right"]
    line = np.column_stack([np.linspace(-0.42, -0.26, 100), np.full(100, 0.10)])
    fast = TrajectoryTracker(right, config=CLOSED_LOOP_TRACKING).track(line, -0.10, duration=1.0)
    errors = fast.position_errors[fast.wipe]
    assert fast.retries == 0 and errors[:10].max() > 2e-3 > errors[10:].max()
    np.testing.assert_array_equal(fast.q, TRACKERS["right"].track(line, -0.10, duration=1.0).q)


def _idle_arm_clearance(robot: ICubArmModel, qs: np.ndarray, height: float) -> float:
    """Lowest height [m] above the table of the idle arm's elbow, forearm, wrist and hand frames
    where they come within 6 cm of the table's footprint (inf if they never do)."""
    other = "r" if robot.arm == "left" else "l"
    frames = [f"{other}_{n}" for n in ("elbow", "forearm", "wrist_pitch", "hand", "hand_dh_frame", "sponge")]
    (x0, x1), (y0, y1) = ICUB_TABLE_X, ICUB_TABLE_Y
    lowest = np.inf
    for q in qs:
        for frame in frames:
            x, y, z = robot.frame_pose(q, frame)[:3, 3]
            if x0 - 0.06 <= x <= x1 + 0.06 and y0 - 0.06 <= y <= y1 + 0.06:
                lowest = min(lowest, z - height)
    return lowest


def test_a_step_the_force_band_makes_infeasible_lifts_the_sponge_instead_of_failing() -> None:
    """A learned left-arm wipe at -0.09 m (2.4 s, from a planner that did not ship) on which
    the tracking QP was infeasible at sample 72 from every approach posture: the joints'
    acceleration bounds kept the arm moving, and the contact band left no common step. The
    tracker now retries such a step with the band's upper bound dropped (the sponge may
    rise; the force only falls), so the wipe is tracked, badly, and safely."""
    recorded = np.load(Path(__file__).with_name("infeasible_band_wipe.npz"))
    robot = ROBOTS["left"]
    tracker = TrajectoryTracker(robot, SpongeContact(), CLOSED_LOOP_TRACKING)
    height = float(recorded["table_height"])
    result = tracker.track(
        recorded["path"], height, duration=float(recorded["duration"]), q_start=recorded["q_start"]
    )
    assert result.retries == CLOSED_LOOP_TRACKING.retry_postures  # every posture missed by > 2 mm
    forces = result.normal_forces[result.wipe]
    # the band's lower bound held, to first order (its rows are linearised): 10.05 N of 10 N
    assert forces.max() <= SpongeContact().force_max + 0.5
    q = result.q
    assert np.all(q >= robot.limits.lower) and np.all(q <= robot.limits.upper)
    assert np.all(robot.joint_inequalities.violation(q) <= 1e-9)
    step = np.abs(np.diff(q, axis=0)) / (robot.limits.velocity * result.dt)
    assert step.max() <= 1.0 + 1e-6
    assert result.normal_forces.max() <= tracker.contact.force_max + FORCE_TOLERANCE


@pytest.mark.parametrize("arm", ["left", "right"])
def test_the_idle_arm_stays_clear_of_the_table_while_the_other_one_wipes(arm: str) -> None:
    """The torso bends and turns the idle arm along: raised (IDLE_ARM), it keeps above the table.
    With the idle arm hanging (the neutral posture), the motion of the raised arm's model takes
    it through the table on the lower tables; the hanging model's own tracker then keeps it 5 cm
    above the table (its clearance rows) or refuses the motion, and never returns one lower."""
    robot = ICubArmModel(arm)
    idle_arm = "right" if arm == "left" else "left"
    neutral = dict(zip(arm_joint_names(idle_arm)[3:], map(float, NEUTRAL_ARM), strict=True))
    hanging = ICubArmModel(arm, locked=neutral)
    hanging_tracker = TrajectoryTracker(hanging)
    lowest, through, kept_above = np.inf, 0, 0
    for k, height in enumerate((-0.01, -0.05, -0.10, -0.15)):
        scene = random_table_scene(7000 + k, "lentils" if k % 2 else "marker", arm, height)
        teacher = marker_wipe if scene.strokes else lentil_drag
        demo = teacher(scene, np.random.default_rng(k), TeacherConfig(variability=0.0))
        tracked = TRACKERS[arm].track(demo.points, height, duration=demo.duration)
        clearance = _idle_arm_clearance(robot, tracked.q, height)
        assert tracked.safety.min_table_clearance == pytest.approx(clearance, abs=1e-9)
        lowest = min(lowest, clearance)
        # the same joint motion with the idle arm hanging (the free joints do not see it)
        if _idle_arm_clearance(hanging, tracked.q, height) < TABLE_CLEARANCE:
            through += 1
            try:
                kept = hanging_tracker.track(demo.points, height, duration=demo.duration)
            except (UnsafeCommandError, TrackingError):
                continue
            assert _idle_arm_clearance(hanging, kept.q, height) >= TABLE_CLEARANCE
            kept_above += 1
    assert lowest > 0.10
    assert through >= 2  # the hanging arm went through the table on the lower tables
    assert kept_above >= 1  # and its own tracker kept it above at least once, not only refused


def test_a_wipe_near_the_near_right_corner_keeps_the_idle_arm_above_the_table() -> None:
    """A teacher's right-arm wipe at h_t = -0.01 m near the table's near right corner (demo 79 of
    a DAgger round's set, its start posture leaning), which the tracker refused before its QP
    kept the clearance frames up: the torso rolled 17 deg and brought the raised left forearm
    2.8 cm above the table. The rows keep every idle-arm frame above the check's 5 cm, and the
    sponge still tracks the path."""
    recorded = np.load(Path(__file__).with_name("idle_arm_clearance_wipe.npz"))
    robot = ICubArmModel("right")
    height = float(recorded["table_height"])
    result = TRACKERS["right"].track(
        recorded["path"], height, dt=float(recorded["dt"]), q_start=recorded["q_start"]
    )
    clearance = _idle_arm_clearance(robot, result.q, height)
    assert clearance >= TABLE_CLEARANCE
    assert result.safety.min_table_clearance == pytest.approx(clearance, abs=1e-9)
    errors = result.position_errors[result.wipe]
    # the torso may roll less, so the sponge falls behind for a moment: 3.1 mm at most
    assert np.median(errors) < 1e-3 and errors.max() < 4e-3
    forces = result.normal_forces[result.wipe]
    assert forces.min() >= SpongeContact().force_min and forces.max() <= SpongeContact().force_max


def test_clearance_bodies_give_the_frames_heights_and_jacobians() -> None:
    """The clearance rows use one Jacobian per moving body: each idle-arm frame's position and
    z row (J_z + r_y J_wx - r_x J_wy) equal placo's own for that frame, at random postures."""
    robot = ROBOTS["left"]
    placo_robot = robot.make_placo_robot()
    bodies = clearance_bodies(robot, placo_robot)
    assert sorted(i for body in bodies for i in body.indices) == list(range(len(robot.clearance_frames)))
    rng = np.random.default_rng(3)
    for _ in range(5):
        lo, hi = robot.limits.lower, robot.limits.upper
        robot.set_placo_q(placo_robot, lo + rng.uniform(0.2, 0.8, robot.nq) * (hi - lo))
        for body in bodies:
            T = placo_robot.get_T_world_frame(body.frame)
            J = placo_robot.frame_jacobian(body.frame, "local_world_aligned")[:, 6:]
            points = body.offsets @ T[:3, :3].T + T[:3, 3]
            r = points - T[:3, 3]
            J_z = J[2] + r[:, 1:2] * J[3] - r[:, 0:1] * J[4]
            for k, i in enumerate(body.indices):
                frame = robot.clearance_frames[i]
                np.testing.assert_allclose(
                    points[k], robot.frame_pose(robot.placo_q(placo_robot), frame)[:3, 3], atol=1e-12
                )
                exact = placo_robot.frame_jacobian(frame, "local_world_aligned")[2, 6:]
                np.testing.assert_allclose(J_z[k], exact, atol=1e-12)
    assert clearance_bodies(ROBOTS["kuka"], ROBOTS["kuka"].make_placo_robot()) == ()


def test_clearance_rows_are_the_frames_height_gradient_with_the_braking_rule() -> None:
    """Over the footprint, a frame's row is minus the gradient of its height (finite differences of
    the model's forward kinematics) and leaves it d - d_down of room this step: down to the margin
    in a placement, no farther than it can brake in a tracker; far above, it has no row."""
    robot = ROBOTS["right"]
    placo_robot = robot.make_placo_robot()
    solver = placo.KinematicsSolver(placo_robot)
    rows = TableClearanceRows.add_to(solver, robot, placo_robot)
    assert rows is not None and TableClearanceRows.add_to(solver, ROBOTS["kuka"], placo_robot) is None
    q = robot.neutral()
    robot.set_placo_q(placo_robot, q)
    positions = robot.frame_positions(q[None], robot.clearance_frames)[0]
    m = TABLE_FOOTPRINT_MARGIN
    (x0, x1), (y0, y1) = ICUB_TABLE_X, ICUB_TABLE_Y
    over = [i for i, (x, y, _) in enumerate(positions) if x0 - m <= x <= x1 + m and y0 - m <= y <= y1 + m]
    assert over, "some idle-arm frame is over the table's widened footprint at the neutral posture"
    i = min(over, key=lambda k: positions[k, 2])
    d = 0.03  # 3 cm above the clearance height, inside the rows' activation
    height = float(positions[i, 2]) - TABLE_CLEARANCE - d
    assert not rows.update(height - 1.0) and not rows.active  # a table 1 m lower: no row
    assert rows.update(height)
    columns = placo_joint_columns(robot, placo_robot)
    A, b = rows.A, rows.b
    eps = 1e-6
    gradient = np.array(
        [
            (
                robot.frame_positions((q + eps * e)[None], [robot.clearance_frames[i]])[0, 0, 2]
                - robot.frame_positions((q - eps * e)[None], [robot.clearance_frames[i]])[0, 0, 2]
            )
            / (2 * eps)
            for e in np.eye(robot.nq)
        ]
    )
    np.testing.assert_allclose(-A[i, columns], gradient, atol=1e-6)
    room = b[i] - A[i] @ placo_robot.state.q
    assert room == pytest.approx(d - CLEARANCE_QP_MARGIN, abs=1e-9)  # a placement: down to the margin
    a_step = robot.limits.acceleration * 0.02**2
    rows.update(height, a_step)
    braked = rows.b[i] - rows.A[i] @ placo_robot.state.q
    assert 0.0 < braked < d - CLEARANCE_QP_MARGIN  # a tracker: only what it can still brake from
    # inside the region as the clearance check sees it: a table 6 cm higher puts the frame 3 cm in
    assert not rows.inside(height) and check_table_clearance(robot, q[None], height) >= TABLE_CLEARANCE
    assert rows.inside(height + 2 * d)
    with pytest.raises(UnsafeCommandError, match=robot.clearance_frames[i]):
        check_table_clearance(robot, q[None], height + 2 * d)
    rows.release()
    assert not rows.active and np.all(rows.A == 0.0) and np.all(rows.b == 1.0)


def test_first_sample_is_the_current_configuration_and_motion_starts_at_rest() -> None:
    robot = ROBOTS["right"]
    q_start = robot.neutral()
    q_start[3] -= 0.2
    result = TRACKERS["right"].track(circle(robot), -0.10, dt=0.05, q_start=q_start)
    np.testing.assert_array_equal(result.q[0], q_start)
    assert np.abs(result.q[1] - result.q[0]).max() < 1e-3  # minimum jerk starts at rest
    assert result.t[1] == pytest.approx(0.05)


def test_the_motion_lifts_off_brakes_to_rest_and_goes_home_with_the_same_wipe() -> None:
    robot, tracker = ROBOTS["left"], TRACKERS["left"]
    path = marker_wipe(random_table_scene(3, "marker", "left", -0.10), np.random.default_rng(0)).points
    home = robot.neutral()
    open_ended = tracker.track(path, -0.10, duration=2.0, stop=False)
    stopped = tracker.track(path, -0.10, duration=2.0)
    returned = tracker.track(path, -0.10, duration=2.0, q_end=home)
    # the path ends at a few cm/s: without the stop the joints would have to halt in a sample
    last_step = np.abs(open_ended.q[-1] - open_ended.q[-2])
    assert (last_step > robot.limits.acceleration * open_ended.dt**2).any()
    assert open_ended.wipe_end == open_ended.lift_end == len(open_ended.q)
    for result in (stopped, returned):
        # the tracker is causal: the wipe is the open-ended one, sample for sample
        np.testing.assert_array_equal(result.q[result.wipe], open_ended.q[open_ended.wipe])
        rest = result.q[result.lift_end - 1] - result.q[result.lift_end - 2]
        assert (np.abs(rest) <= robot.limits.acceleration * result.dt**2).all()
        # the lift rises straight up off the last sample, the force falls to 0 and never rises
        lift = result.tool_positions[result.lift]
        top = result.tool_positions[result.lift_end - 1]
        end = result.tool_positions[result.wipe_end - 1]
        assert top[2] - end[2] == pytest.approx(TrackerConfig().approach_height, abs=1e-3)
        assert np.linalg.norm(lift[:, :2] - end[:2], axis=1).max() < 2e-3
        forces = result.normal_forces[result.lift]
        assert forces[-1] == 0.0 and (np.diff(forces) <= 1e-9).all()
    np.testing.assert_array_equal(stopped.q, returned.q[: len(stopped.q)])
    np.testing.assert_array_equal(returned.q[-1], home)
    assert len(returned.q) > returned.lift_end  # the motion home, at rest at both ends
    assert (
        returned.tool_positions[returned.lift_end :, 2].min()
        >= returned.tool_positions[returned.lift_end - 1, 2] - 1e-3
    )


def test_a_motion_home_that_would_lower_the_tool_is_refused_and_q_end_needs_the_stop() -> None:
    robot, tracker = ROBOTS["right"], TRACKERS["right"]
    path = circle(robot)
    on_the_table = ToolPlacer(robot).place([-0.30, 0.12, -0.10]).q  # the sponge on the table top
    with pytest.raises(UnsafeCommandError, match="the motion to q_end takes the tool down"):
        tracker.track(path, -0.10, duration=10.0, q_end=on_the_table)
    with pytest.raises(TrajectoryInputError, match="q_end needs stop=True"):
        tracker.track(path, -0.10, duration=10.0, stop=False, q_end=robot.neutral())
    with pytest.raises(TableCleanError, match="q_end"):
        tracker.track(path, -0.10, duration=10.0, q_end=np.full(robot.nq, 10.0))


def test_a_motion_pressing_past_force_max_is_refused_and_a_smooth_one_keeps_the_band() -> None:
    # a narrow band (5.5-6.5 N) and a path that jumps 20 cm across the table every 20
    # samples: the position task lags behind the jumps, the linearised height rows keep
    # the spring force within 2 N under the band and under FORCE_TOLERANCE over it
    robot = ROBOTS["right"]
    contact = SpongeContact(force_min=5.5, force_target=6.0, force_max=6.5)
    tracker = TrajectoryTracker(robot, contact)
    path = circle(robot)
    path[::20] = [robot.workspace.reach_x[0], robot.workspace.reach_y[1]]
    result = tracker.track(path, -0.10, duration=10.0)
    assert result.position_errors[result.wipe].max() > 0.05  # the jumps were not tracked exactly
    forces = result.normal_forces[result.wipe]
    assert forces.min() >= 5.5 - 2.0 and forces.max() <= 6.5 + FORCE_TOLERANCE
    assert np.mean((forces >= 5.5 - 1e-2) & (forces <= 6.5 + 1e-2)) > 0.8
    # 20 random points of the reach band 0.2 s apart: the tool lags far behind, the rows'
    # linearisation no longer holds, and the spring reaches 28 N; the tracker refuses that
    rng = np.random.default_rng(0)
    ws = robot.workspace
    scattered = np.column_stack([rng.uniform(*ws.reach_x, 20), rng.uniform(*ws.reach_y, 20)])
    with pytest.raises(UnsafeCommandError, match=r"\(wipe\) presses the tool .* over the 10 N bound"):
        TRACKERS["right"].track(scattered, -0.10, dt=0.2)
    # the same band on the smooth circle holds exactly
    tracked = tracker.track(circle(robot), -0.10, duration=10.0)
    smooth = tracked.normal_forces[tracked.wipe]
    assert smooth[-200:].min() >= 5.5 - 1e-3 and smooth[-200:].max() <= 6.5 + 1e-3
    # a start with the sponge 2 cm into the table (20 N) is refused, not pressed on from
    q_in_table = ToolPlacer(robot).place([-0.30, 0.12, -0.12]).q
    with pytest.raises(UnsafeCommandError, match=r"\(approach or descent\) presses the tool"):
        tracker.track(circle(robot), -0.10, duration=10.0, q_start=q_in_table)
    with pytest.raises(TrajectoryInputError, match="force_min <= force_target <= force_max"):
        SpongeContact(force_target=30.0)
    with pytest.raises(TrajectoryInputError, match="finite values"):
        SpongeContact(force_max=float("inf"))  # an unbounded force band


def test_points_off_the_table_are_clipped_with_a_warning_and_a_report() -> None:
    robot = ROBOTS["right"]
    path = circle(robot)
    path[50:60, 1] = 0.6  # 35 cm beyond the reach band
    with pytest.warns(UserWarning, match="outside the reach band"):
        result = TRACKERS["right"].track(path, -0.10, duration=10.0)
    assert result.clip.n_clipped == 10 and result.clip.max_distance == pytest.approx(0.35)
    assert np.all(result.target_positions[:, 1] <= robot.workspace.reach_y[1] + 1e-12)


def test_points_off_the_table_can_be_refused() -> None:
    robot = ROBOTS["right"]
    tracker = TrajectoryTracker(robot, config=TrackerConfig(out_of_reach="refuse"))
    path = circle(robot)
    path[0, 0] = -2.0
    with pytest.raises(OutOfReachError, match="out_of_reach='clip'"):
        tracker.track(path, -0.10, duration=10.0)


@pytest.mark.parametrize(
    ("path", "match"),
    [
        (np.zeros((0, 2)), "at least 2 samples"),
        (np.zeros((1, 2)), "at least 2 samples"),
        (np.zeros((10, 4)), r"shape \(N, 2\)"),
        (np.zeros(10), r"shape \(N, 2\)"),
        (np.full((10, 2), np.nan), "non-finite"),
        (np.full((10, 2), np.inf), "non-finite"),
        (np.zeros((10, 2)) + 1j, "real numbers; got dtype complex"),
        ("wipe", "real numbers; got dtype <U4"),
        ([[0.0, 0.1], [0.1]], "real numbers; got setting an array element"),
    ],
)
def test_bad_paths_are_refused_with_the_package_error(path: np.ndarray, match: str) -> None:
    with pytest.raises(TrajectoryInputError, match=match):
        TRACKERS["right"].track(path, -0.10, duration=5.0)


@pytest.mark.parametrize("height", [0.5, -0.6, np.nan, np.inf])
def test_table_heights_out_of_reach_are_refused(height: float) -> None:
    with pytest.raises(OutOfReachError, match="table height"):
        TRACKERS["left"].track(circle(ROBOTS["left"]), height, duration=5.0)


@pytest.mark.parametrize(
    ("field", "bad", "match"),
    [
        ("approach_height", -0.03, "approach_height must be a finite number >= 0"),
        ("descent_speed", 0.0, "descent_speed must be a finite number > 0"),
        ("position_tolerance", np.nan, "position_tolerance must be a finite number > 0"),
        ("iterations_per_sample", 0, "iterations_per_sample must be an integer >= 1"),
        ("retry_postures", 2.5, "retry_postures must be an integer >= 0"),
        ("out_of_reach", "bogus", "out_of_reach must be 'clip' or 'refuse'"),
    ],
)
def test_bad_tracker_settings_are_refused_where_they_are_made(field: str, bad: object, match: str) -> None:
    with pytest.raises(TrajectoryInputError, match=match):
        TrackerConfig(**{field: bad})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("height", "timing"),
    [(None, {"duration": 5.0}), ("-0.1", {"duration": 5.0}), (np.array([-0.1, -0.2]), {"duration": 5.0}),
     (-0.1, {"dt": np.array([0.05, 0.1])}), (-0.1, {"duration": "5"})],
)  # fmt: skip
def test_heights_and_timings_that_are_not_one_number_are_refused(height: object, timing: dict) -> None:
    with pytest.raises(TrajectoryInputError, match="must be a real number"):
        TRACKERS["right"].track(circle(ROBOTS["right"]), height, **timing)  # type: ignore[arg-type]


def test_timing_must_be_exactly_one_positive_value() -> None:
    path = circle(ROBOTS["right"])
    with pytest.raises(TrajectoryInputError, match="exactly one"):
        TRACKERS["right"].track(path, -0.1)
    with pytest.raises(TrajectoryInputError, match="exactly one"):
        TRACKERS["right"].track(path, -0.1, duration=5.0, dt=0.05)
    with pytest.raises(TrajectoryInputError, match="sample period"):
        TRACKERS["right"].track(path, -0.1, dt=-1.0)


#: A short wipe inside the right arm's reach band, tracked without refusal.
TRACKABLE_POINTS = [(-0.38, 0.15), (-0.36, 0.17), (-0.34, 0.15), (-0.36, 0.13), (-0.38, 0.15)]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    points=st.lists(
        st.tuples(
            st.one_of(st.floats(-3.0, 3.0), st.sampled_from([np.nan, np.inf, -np.inf, 1e6])),
            st.one_of(st.floats(-3.0, 3.0), st.sampled_from([np.nan, np.inf])),
        ),
        min_size=0,
        max_size=30,
    ),
    height=st.one_of(st.floats(-0.5, 0.5), st.sampled_from([np.nan, -0.1])),
    arm=st.sampled_from(["right", "left"]),
)
@example(points=TRACKABLE_POINTS, height=-0.10, arm="right")  # must reach the checks below
def test_fuzzed_paths_never_give_an_unsafe_command(
    points: list[tuple[float, float]], height: float, arm: str
) -> None:
    robot, tracker = ROBOTS[arm], TRACKERS[arm]
    path = np.array(points, dtype=float).reshape(-1, 2)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            result = tracker.track(path, height, dt=0.05)
    except TableCleanError:
        if points == TRACKABLE_POINTS:
            raise
        return  # refused with the package's error: fine
    q = result.q
    assert np.isfinite(q).all()
    assert np.all(q >= robot.limits.lower) and np.all(q <= robot.limits.upper)
    assert np.all(robot.joint_inequalities.violation(q) <= 1e-9)
    step = np.abs(np.diff(q, axis=0)) / (robot.limits.velocity * result.dt)
    assert step.max() <= 1.0 + 1e-6


def test_braking_step_in_place_is_the_formula_and_joint_slices_are_placos_columns() -> None:
    """The tick's in-place braking step is a (sqrt(1 + 2 d / a) - 1) with d clipped at 0, written
    into the buffer it is given; the joints' slice indexes placo's q as their columns do."""
    rng = np.random.default_rng(3)
    distance = np.concatenate([rng.uniform(-0.1, 0.5, 40), [0.0]])
    a_step = rng.uniform(1e-5, 1e-2, len(distance))
    expected = a_step * (np.sqrt(1.0 + 2.0 * np.maximum(distance, 0.0) / a_step) - 1.0)
    assert np.array_equal(braking_step(distance, a_step), expected)
    buffer = distance.copy()
    assert braking_step(buffer, a_step, out=buffer) is buffer
    assert np.array_equal(buffer, expected)
    # it can stop in time: s + (s - A) + ... = s^2 / (2 A) + s covers the distance exactly
    d = np.maximum(distance, 0.0)
    assert np.allclose(expected**2 / (2 * a_step) + expected, d, rtol=1e-9, atol=1e-15)
    for robot in (ICubArmModel("left"), KukaLwrModel()):
        placo_robot = robot.make_placo_robot()
        q = np.arange(len(placo_robot.state.q), dtype=float)
        columns = placo_joint_columns(robot, placo_robot)
        assert np.array_equal(q[placo_joint_slice(robot, placo_robot)], q[columns])
