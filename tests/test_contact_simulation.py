"""The 1 kHz contact simulation: forward dynamics, the table's spring-damper and friction."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from tableclean.control.contact_simulation import (
    ContactSimulation,
    TableContact,
    ToolTrajectory,
    circle_wipe,
    run_closed_loop,
    zigzag_wipe,
)
from tableclean.control.tool_placement import ToolPlacer
from tableclean.control.torque_qp_controller import TorqueQPConfig, TorqueQPController
from tableclean.errors import ControlInputError
from tableclean.robots import ICubArmModel, KukaLwrModel, RobotModel

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
HEIGHT = -0.10


@pytest.fixture(scope="module")
def icub() -> ICubArmModel:
    return ICubArmModel("right")


@pytest.fixture(scope="module")
def q_touch(icub: ICubArmModel) -> np.ndarray:
    """iCub right arm with the sponge exactly on the table at HEIGHT, palm-down."""
    return ToolPlacer(icub).place([-0.38, 0.15, HEIGHT], require_convergence=True).q


def tool_height(robot: RobotModel, q: np.ndarray) -> float:
    return float(robot.tool_pose(q)[2, 3])


def tool_jacobian(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    data = robot.model.createData()
    return np.asarray(
        pin.computeFrameJacobian(robot.model, data, q, robot.model.getFrameId(robot.tool_frame), LWA)[:3]
    )


def integrate_free(robot: RobotModel, q0: np.ndarray, dt: float, duration: float) -> np.ndarray:
    sim = ContactSimulation(robot, TableContact(height=-10.0), q0, dt=dt)
    tau = np.zeros(robot.nq)
    for _ in range(round(duration / dt)):
        state = sim.step(tau)
        assert not state.force.any()
    return sim.state.q


def test_free_fall_converges_to_the_aba_ode_solution(icub: ICubArmModel) -> None:
    q0 = icub.neutral()
    data = icub.model.createData()
    n = icub.nq

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[n:], pin.aba(icub.model, data, y[:n], y[n:], np.zeros(n))])

    duration = 0.2
    exact = solve_ivp(rhs, (0.0, duration), np.concatenate([q0, np.zeros(n)]), rtol=1e-10, atol=1e-12).y[
        :n, -1
    ]
    error_1ms = np.abs(integrate_free(icub, q0, 1e-3, duration) - exact).max()
    error_half = np.abs(integrate_free(icub, q0, 5e-4, duration) - exact).max()
    assert np.abs(exact - q0).max() > 0.05  # the arm really falls
    assert error_1ms < 5e-3
    # semi-implicit Euler is first order: halving dt halves the error
    assert 1.6 < error_1ms / error_half < 2.5


def test_static_contact_force_is_stiffness_times_penetration(icub: ICubArmModel, q_touch: np.ndarray) -> None:
    for depth in (0.5e-3, 2e-3, 4e-3):
        table = TableContact(height=tool_height(icub, q_touch) + depth)
        sim = ContactSimulation(icub, table, q_touch)
        np.testing.assert_allclose(sim.state.force, [0.0, 0.0, table.stiffness * depth], atol=1e-9)
        # holding the arm with tau = g - J^T f keeps it at rest, and the implicit step reproduces k delta
        f = np.array([0.0, 0.0, table.stiffness * depth])
        data = icub.model.createData()
        tau = pin.computeGeneralizedGravity(icub.model, data, q_touch) - tool_jacobian(icub, q_touch).T @ f
        state = sim.step(tau)
        np.testing.assert_allclose(state.force, f, atol=1e-6)
        assert np.abs(state.qd).max() < 1e-9


def test_the_table_never_pulls(icub: ICubArmModel, q_touch: np.ndarray) -> None:
    J = tool_jacobian(icub, q_touch)
    lift = np.linalg.pinv(J) @ np.array([0.0, 0.0, 0.5])  # leaving the table at 0.5 m/s
    sim = ContactSimulation(icub, TableContact(height=tool_height(icub, q_touch) + 1e-3), q_touch, lift)
    assert not sim.state.force.any()  # k delta - d v_z < 0: zero, not a pull
    above = ContactSimulation(icub, TableContact(height=tool_height(icub, q_touch) - 1e-3), q_touch)
    assert not above.state.force.any()  # no penetration, no force


def test_friction_opposes_sliding_and_stays_inside_the_cone(icub: ICubArmModel, q_touch: np.ndarray) -> None:
    rng = np.random.default_rng(7)
    table = TableContact(height=tool_height(icub, q_touch) + 2e-3)
    J = tool_jacobian(icub, q_touch)
    data = icub.model.createData()
    gravity = pin.computeGeneralizedGravity(icub.model, data, q_touch)
    for _ in range(40):
        v_t = rng.normal(size=2)
        v_t *= rng.uniform(0.0005, 0.2) / np.linalg.norm(v_t)  # from the stick region to fast sliding
        qd = np.linalg.pinv(J) @ np.array([v_t[0], v_t[1], 0.0])
        sim = ContactSimulation(icub, table, q_touch, qd)
        for force in (sim.state.force, sim.step(gravity).force):  # explicit law, then the implicit step
            f_t, f_n = force[:2], force[2]
            assert f_n > 0
            assert np.linalg.norm(f_t) <= table.friction * f_n + 1e-12
        explicit = sim.contact_force(q_touch, qd)
        assert explicit[:2] @ v_t < 0
        speed = np.linalg.norm(v_t)
        expected = table.friction * explicit[2] * np.tanh(speed / table.stick_velocity)
        np.testing.assert_allclose(np.linalg.norm(explicit[:2]), expected, rtol=1e-9)
        # after the implicit step the force opposes the tool's new tangential velocity
        state = sim.state
        v_new = (J @ state.qd)[:2]
        if np.linalg.norm(v_new) > 1e-3:
            assert state.force[:2] @ v_new < 0


def test_aba_with_the_contact_force_matches_the_operational_space_formula(
    icub: ICubArmModel, q_touch: np.ndarray
) -> None:
    rng = np.random.default_rng(3)
    sim = ContactSimulation(
        icub,
        TableContact(height=tool_height(icub, q_touch) + 3e-3),
        q_touch,
        rng.normal(scale=0.05, size=icub.nq),
    )
    start = sim.state
    tau = rng.normal(scale=0.1, size=icub.nq)
    state = sim.step(tau)
    assert state.force[2] > 1.0
    data = icub.model.createData()
    M = pin.crba(icub.model, data, start.q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(icub.model, data, start.q, start.qd)
    J = tool_jacobian(icub, start.q)
    qdd = np.linalg.solve(M, tau - h + J.T @ state.force)  # M qdd + h = tau + J^T f
    np.testing.assert_allclose((state.qd - start.qd) / sim.dt, qdd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(state.q, start.q + sim.dt * state.qd, atol=1e-15)


def test_kuka_brush_rests_on_its_table() -> None:
    kuka = KukaLwrModel()
    q = ToolPlacer(kuka).place([0.55, 0.0, 0.0], require_convergence=True).q
    table = TableContact(height=tool_height(kuka, q) + 0.002)
    sim = ContactSimulation(kuka, table, q)
    np.testing.assert_allclose(sim.state.force, [0.0, 0.0, table.stiffness * 0.002], atol=1e-6)


def test_references_start_and_end_at_rest_on_the_table() -> None:
    for trajectory in (
        circle_wipe([-0.38, 0.15], 0.04, HEIGHT, 2.0),
        zigzag_wipe([-0.38, 0.1], 0.1, 0.03, 4, HEIGHT, 2.0),
    ):
        assert trajectory.position.shape == (2000, 3)
        np.testing.assert_allclose(trajectory.position[:, 2], HEIGHT)
        assert np.abs(trajectory.velocity[[0, -1]]).max() < 1e-3
        # the finite-difference velocity integrates back to the path
        recon = trajectory.position[0] + np.cumsum(trajectory.velocity, axis=0) * trajectory.dt
        assert np.abs(recon - trajectory.position).max() < 2e-3


def test_closed_loop_report_on_a_zigzag(icub: ICubArmModel) -> None:
    trajectory = zigzag_wipe([-0.40, 0.10], 0.08, 0.03, 3, HEIGHT, 2.0)
    q0 = ToolPlacer(icub).place(trajectory.position[0] + [0.0, 0.0, 1e-3]).q
    controller = TorqueQPController(icub, TorqueQPConfig(), posture=q0)
    sim = ContactSimulation(icub, TableContact(HEIGHT), q0)
    report = run_closed_loop(controller, sim, trajectory)
    assert report.force.shape == (2000, 3) and report.q.shape == (2000, icub.nq)
    assert report.first_contact_tick is not None
    assert not report.normal_force[: report.first_contact_tick].any()
    assert report.fraction_in_band(2.0, 10.0) >= 0.98
    assert report.joint_limit_violations == report.shoulder_violations == 0
    assert np.median(report.tracking_error) < 1e-3


@pytest.mark.parametrize(
    "kwargs",
    [{"height": float("nan")}, {"height": 0.0, "stiffness": -1.0}, {"height": 0.0, "stick_velocity": 0.0}],
)
def test_bad_table_and_inputs_are_refused(icub: ICubArmModel, kwargs: dict[str, float]) -> None:
    with pytest.raises(ControlInputError):
        TableContact(**kwargs)


def test_bad_simulation_inputs_are_refused(icub: ICubArmModel, q_touch: np.ndarray) -> None:
    sim = ContactSimulation(icub, TableContact(HEIGHT), q_touch)
    with pytest.raises(ControlInputError):
        sim.step(np.full(icub.nq, np.nan))
    with pytest.raises(ControlInputError):
        sim.step(np.zeros(3))
    with pytest.raises(ControlInputError):
        ContactSimulation(icub, TableContact(HEIGHT), q_touch, dt=0.0)
    with pytest.raises(ControlInputError):
        ToolTrajectory.from_positions(np.zeros((2, 3)), 1e-3)
    controller = TorqueQPController(icub, TorqueQPConfig(dt=2e-3), posture=q_touch)
    with pytest.raises(ControlInputError, match="one rate"):
        run_closed_loop(controller, sim, circle_wipe([-0.38, 0.15], 0.04, HEIGHT, 0.1))
