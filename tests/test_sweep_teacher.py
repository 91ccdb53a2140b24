"""Tests of the TP-DMP sweeping teacher: its demonstrations, its generated sweeps, the KUKA executing one."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.control import TrajectoryTracker
from tableclean.errors import SimulationError
from tableclean.robots import KukaLwrModel
from tableclean.sim.scene import FiducialMarker, SweepScene, TrashObject
from tableclean.sim.scene_generators import DEFAULT_DUSTPAN, SWEEP_TRAINING_REGION, random_sweep_scene
from tableclean.sim.sweep_teacher import (
    SWEEP_DURATION,
    SweepTeacher,
    SweepTeacherConfig,
    default_teacher,
    execute_sweep,
    scripted_sweep,
    task_parameters,
)

#: Training-region scenes the success rate is measured on (40 here; 200 scenes gave 100 % when written).
N_SCENES = 40
#: Required success rate on them: paper 2 reports the TP-DMP teacher's motions as successful.
MIN_SUCCESS_RATE = 0.95


def test_the_four_scripted_demonstrations_sweep_into_the_dustpan() -> None:
    teacher = default_teacher()
    assert len(teacher.demonstrations) == 4
    corners = {(x, y) for x in SWEEP_TRAINING_REGION[0] for y in SWEEP_TRAINING_REGION[1]}
    assert {tuple(d.task_parameters.tolist()) for d in teacher.demonstrations} == corners
    for demo in teacher.demonstrations:
        np.testing.assert_allclose(demo.poses[0], teacher.config.home)
        np.testing.assert_allclose(demo.poses[-1], teacher.config.goal, atol=1e-12)
        assert execute_sweep(demo.scene, demo.poses).success


def test_the_teacher_reproduces_its_four_demonstrations() -> None:
    teacher = default_teacher()
    for demo in teacher.demonstrations:
        motion = teacher.motion(demo.task_parameters)
        error = np.abs(motion.poses - demo.poses)
        # 5 mm and 0.11 rad when written; GMR is affine in T per component, the yaw is not.
        assert error[:, :2].max() < 0.008
        assert error[:, 2].max() < 0.15
        assert error[:, :2].mean() < 0.003
        assert execute_sweep(demo.scene, motion.poses).success


def test_generated_sweeps_succeed_for_training_region_starts_and_push_toward_the_dustpan() -> None:
    teacher = default_teacher()
    successes = 0
    for i in range(N_SCENES):
        scene = random_sweep_scene(1000 + i)
        result = execute_sweep(scene, teacher.motion_for(scene).poses)
        successes += result.success
        start_distance = float(np.hypot(*np.subtract(scene.trash.position, scene.dustpan.position)))
        assert result.distance_to_dustpan < 0.5 * start_distance
        assert not result.fell_off
    assert successes / N_SCENES >= MIN_SUCCESS_RATE


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(*SWEEP_TRAINING_REGION[0]),
    y=st.floats(*SWEEP_TRAINING_REGION[1]),
    shape=st.sampled_from(["disc", "box", "triangle"]),
    side=st.floats(0.04, 0.07),
    yaw=st.floats(-math.pi, math.pi),
)
def test_any_training_start_is_swept_into_the_dustpan(
    x: float, y: float, shape: str, side: float, yaw: float
) -> None:
    trash = TrashObject(shape, (side, side), (x, y), (30, 160, 60), yaw)
    scene = SweepScene(trash=trash, dustpan=DEFAULT_DUSTPAN, marker=FiducialMarker())
    assert execute_sweep(scene, default_teacher().motion_for(scene).poses).success


def test_a_sweep_aimed_away_from_the_dustpan_fails() -> None:
    scene = random_sweep_scene(3)
    poses = default_teacher().motion_for(scene).poses.copy()
    # Mirror the motion through the object's y: the brush comes from +y and pushes toward -y.
    poses[:, 1] = 2.0 * scene.trash.position[1] - poses[:, 1]
    poses[:, 2] = -poses[:, 2]
    result = execute_sweep(scene, poses)
    assert not result.success
    assert result.final_position[1] < scene.trash.position[1] - 0.1


def test_a_sweep_made_for_another_object_position_misses_the_object() -> None:
    scene = random_sweep_scene(5)
    elsewhere = task_parameters(scene) + np.array([0.15, 0.0])
    result = execute_sweep(scene, default_teacher().motion(elsewhere).poses)
    assert not result.success


def test_motions_run_from_home_to_goal_on_the_dmp_clock() -> None:
    teacher = default_teacher()
    motion = teacher.motion_for(random_sweep_scene(8))
    assert motion.poses.shape == (480, 3) and motion.forcing_terms.shape == (480, 3)
    np.testing.assert_allclose(motion.t[-1], SWEEP_DURATION)
    assert motion.clock[0] == 1.0 and np.all(np.diff(motion.clock) < 0)
    np.testing.assert_allclose(motion.clock[-1], teacher.dmp_config.s_end)
    np.testing.assert_allclose(motion.poses[0], teacher.config.home)
    # The DMP reaches the goal position; the blade, squared up in the last 12 %, is 0.02 rad short.
    np.testing.assert_allclose(motion.poses[-1, :2], teacher.config.goal[:2], atol=1e-3)
    assert abs(motion.poses[-1, 2] - teacher.config.goal[2]) < 0.04
    assert np.isfinite(motion.forcing_terms).all()


def test_the_kuka_executes_a_teacher_motion_within_its_limits() -> None:
    robot = KukaLwrModel()
    scene = random_sweep_scene(21)
    motion = default_teacher().motion_for(scene)
    tracked = TrajectoryTracker(robot).track(motion.poses, 0.0, duration=SWEEP_DURATION)
    sweep_part = tracked.wipe
    assert tracked.clip.n_clipped == 0
    assert tracked.safety.peak_velocity_ratio <= 1.0
    assert tracked.safety.peak_acceleration_ratio <= 1.0
    assert tracked.position_errors[sweep_part].max() < 1e-3
    assert tracked.yaw_errors[sweep_part].max() < 0.01
    # The brush path the arm really executed (forward kinematics) still sweeps the object in.
    rotations = np.array([robot.tool_pose(q)[:3, :3] for q in tracked.q[sweep_part]])
    yaw = np.arctan2(rotations[:, 1, 0], rotations[:, 0, 0])
    executed = np.column_stack([tracked.tool_positions[sweep_part, :2], yaw])
    assert execute_sweep(scene, executed).success


def test_the_teacher_is_deterministic_and_the_tremor_is_seeded() -> None:
    again = SweepTeacher()
    np.testing.assert_array_equal(
        again.motion(np.array([0.53, -0.04])).forcing_terms,
        default_teacher().motion(np.array([0.53, -0.04])).forcing_terms,
    )
    config = SweepTeacherConfig()
    script = scripted_sweep((0.55, -0.05), config)
    shaky = scripted_sweep((0.55, -0.05), config, np.random.default_rng(1))
    offset = np.abs(shaky - script).max(axis=0)
    assert 0.0005 < offset[0] < 2.5 * config.jitter
    assert 0.005 < offset[2] < 2.5 * config.yaw_jitter


def test_the_push_faces_the_dustpan() -> None:
    config = SweepTeacherConfig()
    script = scripted_sweep((0.48, -0.12), config)
    pushing = script[int(0.5 * config.n_samples)]
    direction = np.subtract(config.goal[:2], (0.48, -0.12))
    np.testing.assert_allclose(pushing[2], math.atan2(direction[1], direction[0]))


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(SimulationError, match="marker"):
        task_parameters(random_sweep_scene(0, with_marker=False))
    with pytest.raises(SimulationError, match="task_params"):
        default_teacher().motion(np.array([0.5, 0.1, 0.0]))
    with pytest.raises(SimulationError, match="approach_end"):
        SweepTeacherConfig(approach_end=0.9)
    with pytest.raises(SimulationError, match="demo_starts"):
        replace(SweepTeacherConfig(), demo_starts=((0.5, 0.0),))
