"""The torque-level force QP: bounded contact force in closed loop, its constraints, bad input."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tableclean.control.contact_simulation import (
    ClosedLoopReport,
    ContactSimulation,
    TableContact,
    ToolTrajectory,
    circle_wipe,
    simulate_wipe,
)
from tableclean.control.tool_placement import ToolPlacer
from tableclean.control.torque_qp_controller import (
    ToolTarget,
    TorqueQPConfig,
    TorqueQPController,
)
from tableclean.errors import ControlInputError, InfeasibleQPError, TrackingError
from tableclean.robots import ICubArmModel, KukaLwrModel, RobotModel

#: A wipe circle on the iCub right arm's table at h = -0.10 m, where the
#: palm-down start keeps every joint at least 0.15 rad inside its limits.
ICUB_CENTER, ICUB_RADIUS, ICUB_HEIGHT = (-0.38, 0.15), 0.04, -0.10
KUKA_CENTER, KUKA_RADIUS = (0.55, 0.0), 0.06

F_MIN, F_MAX = 2.0, 10.0


@pytest.fixture(scope="module")
def icub() -> ICubArmModel:
    return ICubArmModel("right")


@pytest.fixture(scope="module")
def kuka() -> KukaLwrModel:
    return KukaLwrModel()


def icub_circle(duration: float) -> ToolTrajectory:
    turns = 2.0 * duration / 10.0  # the same tool speed for every duration (peak 9.4 cm/s)
    return circle_wipe(ICUB_CENTER, ICUB_RADIUS, ICUB_HEIGHT, duration, turns=turns)


@pytest.fixture(scope="module")
def icub_wipe_6n(icub: ICubArmModel) -> ClosedLoopReport:
    """The issue's 10 s wipe at 6 N, run once for every assertion on it."""
    return simulate_wipe(icub, icub_circle(10.0), config=TorqueQPConfig(force_desired=6.0))


def assert_safe(report: ClosedLoopReport) -> None:
    assert report.joint_limit_violations == 0
    assert report.velocity_limit_violations == 0
    assert report.shoulder_violations == 0
    assert report.torque_limit_violations == 0


def test_icub_wipe_keeps_the_real_force_in_the_band(icub_wipe_6n: ClosedLoopReport) -> None:
    report = icub_wipe_6n
    assert report.first_contact_tick is not None and report.first_contact_tick < 200
    assert report.fraction_in_band(F_MIN, F_MAX) >= 0.99
    assert report.normal_force.max() <= 12.0
    # and it holds the desired 6 N once the contact has settled
    settled = report.in_contact_force()[500:]
    assert abs(float(np.mean(settled)) - 6.0) < 0.3


def test_icub_wipe_tracks_the_circle_inside_every_limit(icub_wipe_6n: ClosedLoopReport) -> None:
    assert_safe(icub_wipe_6n)
    assert np.median(icub_wipe_6n.tracking_error) < 1e-3
    assert icub_wipe_6n.tracking_error.max() < 3e-3


@pytest.mark.parametrize(("commanded", "low", "high"), [(20.0, F_MIN, F_MAX), (0.0, F_MIN, F_MAX)])
def test_icub_commands_outside_the_band_are_held_in_it(
    icub: ICubArmModel, commanded: float, low: float, high: float
) -> None:
    report = simulate_wipe(icub, icub_circle(5.0), config=TorqueQPConfig(force_desired=commanded))
    assert_safe(report)
    f = report.in_contact_force()
    assert f.max() <= high  # 20 N commanded: at most 10 N
    reached = int(np.flatnonzero(f >= low)[0])
    assert reached < 100  # the band is reached within 0.1 s of the first contact
    assert f[reached:].min() >= low  # 0 N commanded: at least 2 N from then on
    assert report.fraction_in_band(low, high) >= 0.99


@pytest.mark.parametrize("commanded", [6.0, 20.0, 0.0])
def test_kuka_brush_force_stays_in_the_band(kuka: KukaLwrModel, commanded: float) -> None:
    trajectory = circle_wipe(KUKA_CENTER, KUKA_RADIUS, 0.0, 3.0, turns=0.5)
    report = simulate_wipe(kuka, trajectory, config=TorqueQPConfig(force_desired=commanded))
    assert_safe(report)
    assert report.fraction_in_band(F_MIN, F_MAX) >= 0.99
    assert report.normal_force.max() <= F_MAX
    assert np.median(report.tracking_error) < 1e-3


def start_in_contact(robot: RobotModel, ticks: int = 400) -> tuple[TorqueQPController, ContactSimulation]:
    """A controller and a simulation after ``ticks`` ticks of an iCub or KUKA wipe."""
    if isinstance(robot, ICubArmModel):
        trajectory = icub_circle(10.0)
    else:
        trajectory = circle_wipe(KUKA_CENTER, KUKA_RADIUS, 0.0, 3.0, turns=0.5)
    q0 = ToolPlacer(robot).place(trajectory.position[0] + [0.0, 0.0, 1e-3]).q
    controller = TorqueQPController(robot, posture=q0)
    simulation = ContactSimulation(robot, TableContact(float(trajectory.position[0, 2])), q0)
    state = simulation.state
    for k in range(ticks):
        command = controller.compute(state.q, state.qd, state.force, trajectory.target(k))
        state = simulation.step(command.tau)
    return controller, simulation


def test_equality_and_force_prediction_hold_on_every_tick(icub: ICubArmModel) -> None:
    trajectory = icub_circle(10.0)
    q0 = ToolPlacer(icub).place(trajectory.position[0] + [0.0, 0.0, 1e-3]).q
    controller = TorqueQPController(icub, posture=q0)
    simulation = ContactSimulation(icub, TableContact(ICUB_HEIGHT), q0)
    state = simulation.state
    residuals, prediction_errors = [], []
    for k in range(600):
        command = controller.compute(state.q, state.qd, state.force, trajectory.target(k))
        residuals.append(np.abs(controller.equality_residual(state.q, state.qd, command)).max())
        planned = command.force[2]
        state = simulation.step(command.tau)
        if command.in_contact:
            prediction_errors.append(abs(state.force[2] - planned))
        assert np.all(np.abs(command.tau) <= icub.limits.effort)
    # M qdd + h = tau + J^T f to the solver tolerance [N m]
    assert max(residuals) < 1e-4
    # the contact model the QP assumes predicts the real (simulated) force of the next tick, though
    # its stiffness and damping estimates (3000 N/m, 30 N s/m) differ from the table's (3500, 25)
    assert len(prediction_errors) > 400
    assert max(prediction_errors) < 0.1


@pytest.mark.parametrize(("measured", "v_z", "side"), [(9.7, -0.06, "upper"), (2.3, 0.06, "lower")])
def test_the_hard_force_bound_binds_when_the_motion_would_leave_the_band(
    icub: ICubArmModel, measured: float, v_z: float, side: str
) -> None:
    controller, simulation = start_in_contact(icub)
    state = simulation.state
    # add a tool velocity along the normal: pressing in (or lifting off) fast
    J = pin.computeFrameJacobian(
        icub.model,
        icub.model.createData(),
        state.q,
        icub.model.getFrameId(icub.tool_frame),
        pin.LOCAL_WORLD_ALIGNED,
    )[:3]
    qd = state.qd + np.linalg.pinv(J) @ np.array([0.0, 0.0, v_z])
    cfg = controller.config
    # with zero acceleration the assumed contact model would reach measured - k_c dt v_z - ...
    coasting = measured - cfg.contact_stiffness * cfg.dt * (J @ qd)[2]
    force = np.array([0.0, 0.0, measured])
    target = ToolTarget(state.tool_position, np.zeros(3), np.zeros(3))
    command = controller.compute(state.q, qd, force, target)
    planned = command.force[2]
    if side == "upper":
        assert coasting > cfg.force_max - cfg.force_margin
        assert planned <= cfg.force_max - cfg.force_margin + 1e-4
    else:
        assert coasting < cfg.force_min + cfg.force_margin
        assert planned >= cfg.force_min + cfg.force_margin - 1e-4
    mu = cfg.friction
    assert abs(command.force[0]) <= mu * planned + 1e-4 and abs(command.force[1]) <= mu * planned + 1e-4


@pytest.fixture(scope="module")
def icub_in_contact(icub: ICubArmModel) -> tuple[TorqueQPController, ContactSimulation]:
    return start_in_contact(icub)


vectors3 = st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    jump=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    velocity=vectors3,
    acceleration=vectors3,
    force=st.lists(st.floats(-20.0, 60.0), min_size=3, max_size=3),
    ticks=st.integers(1, 4),
)
# a 1 cm step at the measured wiping force: the QP must solve it, so the checks below run
@example(jump=[0.01, 0.0, 0.0], velocity=[0.0] * 3, acceleration=[0.0] * 3, force=[0.0, 0.0, 6.0], ticks=4)
def test_torque_limits_hold_for_any_reference(
    icub_in_contact: tuple[TorqueQPController, ContactSimulation],
    jump: list[float],
    velocity: list[float],
    acceleration: list[float],
    force: list[float],
    ticks: int,
) -> None:
    controller, simulation = icub_in_contact
    start = simulation.state
    robot = simulation.robot
    target = ToolTarget(start.tool_position + np.array(jump), np.array(velocity), np.array(acceleration))
    try:
        state = start
        measured = np.array(force)
        for _ in range(ticks):
            command = controller.compute(state.q, state.qd, measured, target)
            assert np.all(np.abs(command.tau) <= robot.limits.effort)
            assert np.isfinite(command.tau).all()
            state = simulation.step(command.tau)
            measured = state.force
            # the predicted limits hold on the real next state too
            assert np.all(state.q >= robot.limits.lower - 1e-8) and np.all(
                state.q <= robot.limits.upper + 1e-8
            )
            assert np.all(robot.joint_inequalities.violation(state.q) <= 1e-8)
    except InfeasibleQPError as error:  # refusing is allowed; returning a bad command is not
        assert error.tick >= 0 and error.q_safe is not None
        assert jump != [0.01, 0.0, 0.0], "the QP refused a 1 cm step in contact"
    finally:
        simulation.reset(start.q, start.qd)


def jumping_reference(robot: RobotModel) -> ToolTrajectory:
    """1.5 s of a wipe circle whose reference then jumps between the reach band's corners every
    0.15 s, with no feed-forward: steps the contact model cannot follow."""
    if isinstance(robot, ICubArmModel):
        position = icub_circle(1.5).position.copy()
    else:
        position = circle_wipe(KUKA_CENTER, KUKA_RADIUS, 0.0, 1.5, turns=0.25).position.copy()
    ws = robot.workspace
    for k in range(300, len(position), 150):
        position[k:, 0] = ws.reach_x[(k // 150) % 2]
        position[k:, 1] = ws.reach_y[(k // 150 + 1) % 2]
    zero = np.zeros_like(position)
    return ToolTrajectory(position, zero, zero, 1e-3)


@pytest.mark.parametrize("arm", ["icub", "kuka"])
def test_a_reference_jumping_for_seconds_in_contact_keeps_every_limit(
    icub: ICubArmModel, kuka: KukaLwrModel, arm: str
) -> None:
    robot: RobotModel = icub if arm == "icub" else kuka
    report = simulate_wipe(robot, jumping_reference(robot))
    assert_safe(report)
    assert report.normal_force.max() <= F_MAX
    # the tool crosses the table at the capped speed, not at kp times a 20-40 cm error
    cfg = TorqueQPConfig()
    speed = np.linalg.norm(np.diff(report.tool_position[:, :2], axis=0), axis=1) / cfg.dt
    assert speed.max() <= 1.2 * cfg.tracking_speed_max
    assert speed.max() >= 0.5 * cfg.tracking_speed_max  # and it does cross


def test_a_table_above_the_start_is_refused(icub: ICubArmModel) -> None:
    with pytest.raises(ControlInputError, match="inside the table"):
        simulate_wipe(icub, icub_circle(0.5), table=TableContact(ICUB_HEIGHT + 0.02))


@pytest.mark.parametrize("field", ["q", "qd", "force", "position", "velocity", "acceleration"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, "short", "long", "text"])
def test_bad_inputs_raise_the_package_error(
    icub_in_contact: tuple[TorqueQPController, ContactSimulation], field: str, bad: object
) -> None:
    controller, simulation = icub_in_contact
    state = simulation.state
    values: dict[str, object] = {
        "q": state.q.copy(),
        "qd": state.qd.copy(),
        "force": state.force.copy(),
        "position": state.tool_position.copy(),
        "velocity": np.zeros(3),
        "acceleration": np.zeros(3),
    }
    good = values[field]
    assert isinstance(good, np.ndarray)
    if bad == "short":
        values[field] = good[:-1]
    elif bad == "long":
        values[field] = np.append(good, 0.0)
    elif bad == "text":
        values[field] = ["a"] * len(good)
    else:
        corrupted = good.copy()
        corrupted[len(good) // 2] = bad
        values[field] = corrupted
    tick = controller.tick
    target = ToolTarget(values["position"], values["velocity"], values["acceleration"])  # type: ignore[arg-type]
    with pytest.raises(ControlInputError):
        controller.compute(values["q"], values["qd"], values["force"], target)  # type: ignore[arg-type]
    assert controller.tick == tick  # refused before anything was solved


def test_an_infeasible_qp_raises_with_its_tick(icub: ICubArmModel) -> None:
    controller, simulation = start_in_contact(icub, ticks=0)
    state = simulation.state
    target = ToolTarget(state.tool_position, np.zeros(3), np.zeros(3))
    for _ in range(3):
        command = controller.compute(state.q, state.qd, state.force, target)
        state = simulation.step(command.tau)
    # the torso already turns at three times its velocity limit: no torque within the limits
    # brings it back under the limit in one tick
    qd = state.qd.copy()
    qd[0] = 3.0 * icub.limits.velocity[0]
    with pytest.raises(InfeasibleQPError) as caught:
        controller.compute(state.q, qd, state.force, target)
    assert caught.value.tick == 3
    assert isinstance(caught.value, TrackingError)  # the same family as the kinematic tracker's
    np.testing.assert_array_equal(caught.value.q_safe, state.q)


@pytest.mark.parametrize("lean", [True, False])
def test_a_state_beyond_osqps_infinity_raises_rather_than_repeat_the_last_command(
    icub: ICubArmModel, lean: bool
) -> None:
    """OSQP refuses an update whose bounds cross, and then solves its previous problem: a
    velocity of 1e16 rad/s puts the dynamics rows beyond +-1e30, where clipping crosses them."""
    controller, simulation = start_in_contact(icub, ticks=0)
    if not lean:
        controller._osqp_extension = None
    state = simulation.state
    target = ToolTarget(state.tool_position, np.zeros(3), np.zeros(3))
    controller.compute(state.q, state.qd, state.force, target)
    qd = state.qd.copy()
    qd[1] = 1e16
    with pytest.raises(InfeasibleQPError, match="cross on rows") as caught:
        controller.compute(state.q, qd, state.force, target)
    assert caught.value.tick == 1


@pytest.mark.parametrize(
    "changes",
    [
        {"force_min": 10.0, "force_max": 2.0},
        {"dt": 0.0},
        {"contact_stiffness": -1.0},
        {"friction": float("nan")},
        {"max_iterations": 0},
        {"solver": "cvxpy"},
        {"velocity_margin": 1.0},
        {"tracking_speed_max": 0.0},
        {"kd_position": 0.0},
    ],
)
def test_bad_configurations_are_refused(changes: dict[str, Any]) -> None:
    with pytest.raises(ControlInputError):
        dataclasses.replace(TorqueQPConfig(), **changes)


def test_the_lean_osqp_calls_give_the_public_interfaces_commands(icub: ICubArmModel) -> None:
    """The tick calls osqp's extension solver itself (``_solve_osqp``); with the installed osqp it
    does, and over a closed loop in and out of contact its commands are those of osqp.OSQP's
    public update and solve, to the bit."""
    trajectory = icub_circle(2.0)
    q0 = ToolPlacer(icub).place(trajectory.position[0] + [0.0, 0.0, 1e-3]).q
    lean = TorqueQPController(icub, posture=q0)
    public = TorqueQPController(icub, posture=q0)
    assert lean._osqp_extension is not None
    public._osqp_extension = None
    simulation = ContactSimulation(icub, TableContact(ICUB_HEIGHT), q0)
    state = simulation.state
    contact_ticks = 0
    for k in range(400):
        a = lean.compute(state.q, state.qd, state.force, trajectory.target(k))
        b = public.compute(state.q, state.qd, state.force, trajectory.target(k))
        assert np.array_equal(a.tau, b.tau) and np.array_equal(a.force, b.force)
        assert (a.iterations, a.solver) == (b.iterations, b.solver)
        contact_ticks += a.in_contact
        state = simulation.step(a.tau)
    assert contact_ticks > 200
