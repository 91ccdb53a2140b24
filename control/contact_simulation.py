"""A 1 kHz contact simulation of an arm pressing its tool on a compliant table, and a
closed-loop runner for the torque QP controller on it.

The arm follows Pinocchio's forward dynamics (articulated-body algorithm, ``pin.aba``,
with the contact force as an external force) integrated by semi-implicit Euler:

    qdd_k = aba(q_k, qd_k, tau_k, f_k),  qd_{k+1} = qd_k + dt qdd_k,  q_{k+1} = q_k + dt qd_{k+1}.

The table is the plane z = h of the root frame; the contact point is the tool frame
origin p (the sponge face or the brush tip). With the penetration delta = h - p_z
and the tool velocity v = J qd, the table pushes with

    f_n = max(0, k delta - d v_z)        if delta > 0, else 0     (never pulls)
    f_t = -mu f_n tanh(|v_t| / v_s) v_t / |v_t|                     (regularised Coulomb)

so |f_t| <= mu f_n always; below the stick velocity v_s the friction is a stiff
viscous stick region, above it Coulomb sliding. The force acting during a tick is
evaluated at the end-of-tick state (linearised backward Euler: v_{k+1} = v_free + dt G f
with G = J M^-1 J^T the contact's inverse inertia), solved by Newton's method on the
3-vector f. Explicit evaluation would be unstable here: the iCub wrist's inertia is
4e-4 kg m^2, and the stick region's viscous gain mu f_n / v_s (600 N s/m) times dt G
exceeds 2. The force reported for a tick is the one that acted during it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from tableclean.control.tool_placement import ToolPlacer
from tableclean.control.torque_qp_controller import (
    ToolTarget,
    TorqueQPConfig,
    TorqueQPController,
    check_vector,
)
from tableclean.errors import ControlInputError
from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: Tolerance of the violation counts [rad]: round-off, not physics.
VIOLATION_TOLERANCE = 1e-8


@dataclass(frozen=True)
class TableContact:
    """The compliant table the simulator uses.

    Attributes:
        height: table plane z = h in the root frame [m].
        stiffness: k [N/m]; a kitchen sponge pressed on a table is 2-5 kN/m. The default
            is deliberately not the controller's estimate (3000 N/m), so closed-loop
            checks include a model error.
        damping: d [N s/m]; about 0.3 of critical damping for a 0.5 kg tool mass (the
            controller assumes 30).
        friction: Coulomb coefficient mu [-] of the sponge on laminate.
        stick_velocity: v_s [m/s], the width of the regularised stick region.
    """

    height: float
    stiffness: float = 3500.0
    damping: float = 25.0
    friction: float = 0.5
    stick_velocity: float = 0.005

    def __post_init__(self) -> None:
        if not np.isfinite(self.height):
            raise ControlInputError(f"table height must be finite [m]; got {self.height}")
        for name in ("stiffness", "damping", "friction", "stick_velocity"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ControlInputError(f"TableContact.{name} must be finite and >= 0; got {value}")
        if self.stick_velocity <= 0:
            raise ControlInputError(f"stick_velocity must be > 0 [m/s]; got {self.stick_velocity}")


class SimulationState(NamedTuple):
    """State of the simulated arm after a tick.

    Attributes:
        q: (n,) joint positions [rad].
        qd: (n,) joint velocities [rad/s].
        force: (3,) contact force the table put on the tool during the last tick, world frame [N].
        tool_position: (3,) tool frame origin at ``q`` [m].
        tick: ticks simulated since the last reset.
    """

    q: FloatArray
    qd: FloatArray
    force: FloatArray
    tool_position: FloatArray
    tick: int


class ContactSimulation:
    """Forward dynamics of an arm whose tool touches a compliant table, at a fixed rate.

    Args:
        robot: the arm (its pinocchio model is the true plant).
        table: the table's contact model.
        q: (n,) initial joint positions [rad].
        qd: (n,) initial joint velocities [rad/s]; default zero.
        dt: time step [s]; 1 ms (1 kHz).
    """

    def __init__(
        self,
        robot: RobotModel,
        table: TableContact,
        q: ArrayLike,
        qd: ArrayLike | None = None,
        dt: float = 1e-3,
    ) -> None:
        if not (np.isfinite(dt) and 0 < dt <= 0.01):
            raise ControlInputError(f"dt must be in (0, 0.01] [s]; got {dt}")
        self.robot = robot
        self.table = table
        self.dt = float(dt)
        self._model = robot.model
        self._data = robot.model.createData()
        self._frame = robot.model.getFrameId(robot.tool_frame)
        self._joint = robot.model.frames[self._frame].parentJoint
        self._fext = [pin.Force.Zero() for _ in range(robot.model.njoints)]
        self._zero = np.zeros(robot.nq)
        self.reset(q, qd)

    def reset(self, q: ArrayLike, qd: ArrayLike | None = None) -> SimulationState:
        """Put the arm at (q, qd) [rad, rad/s]; the reported force is the explicit contact law there."""
        n = self.robot.nq
        self._q = check_vector(q, n, "q [rad]").copy()
        self._qd = np.zeros(n) if qd is None else check_vector(qd, n, "qd [rad/s]").copy()
        self._tick = 0
        self._force = self.contact_force(self._q, self._qd)
        self._p = self._tool_position(self._q)
        return self.state

    @property
    def state(self) -> SimulationState:
        """The current state (copies)."""
        return SimulationState(
            self._q.copy(), self._qd.copy(), self._force.copy(), self._p.copy(), self._tick
        )

    def contact_force(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """(3,) the contact law evaluated explicitly at (q, qd), world frame [N]."""
        n = self.robot.nq
        q, qd = check_vector(q, n, "q [rad]"), check_vector(qd, n, "qd [rad/s]")
        J = pin.computeFrameJacobian(self._model, self._data, q, self._frame, _LWA)[:3]
        p = self._data.oMf[self._frame].translation
        force, _ = self._law(self.table.height - p[2], J @ qd, 0.0)
        return force

    def step(self, tau: ArrayLike) -> SimulationState:
        """Advance one tick with joint torques ``tau`` (n,) [N m]; returns the new state."""
        tau = check_vector(tau, self.robot.nq, "tau [N m]")
        model, data, fid, dt = self._model, self._data, self._frame, self.dt
        q, qd = self._q, self._qd
        pin.forwardKinematics(model, data, q, qd, self._zero)
        oMf = pin.updateFramePlacement(model, data, fid)
        p = oMf.translation.copy()
        v = pin.getFrameVelocity(model, data, fid, _LWA).linear
        a0 = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).linear
        penetration = self.table.height - p[2]
        qdd_free = pin.aba(model, data, q, qd, tau).copy()
        J = pin.computeFrameJacobian(model, data, q, fid, _LWA)[:3]
        v_free = v + dt * (J @ qdd_free + a0)
        if penetration - dt * v_free[2] <= 0.0:
            # The tool ends the tick above the table even without a force: no contact.
            force = np.zeros(3)
            qdd = qdd_free
        else:
            Minv = pin.computeMinverse(model, data, q)
            Minv = np.triu(Minv) + np.triu(Minv, 1).T
            G = J @ Minv @ J.T
            force = self._solve_contact(penetration, v_free, G)
            oMi = data.oMi[self._joint]
            moment = np.array(  # p x f: the wrench about the world origin (np.cross is slow on 3-vectors)
                [
                    p[1] * force[2] - p[2] * force[1],
                    p[2] * force[0] - p[0] * force[2],
                    p[0] * force[1] - p[1] * force[0],
                ]
            )
            self._fext[self._joint] = oMi.actInv(pin.Force(force, moment))
            qdd = pin.aba(model, data, q, qd, tau, self._fext).copy()
            self._fext[self._joint] = pin.Force.Zero()
        self._qd = qd + dt * qdd
        self._q = q + dt * self._qd
        self._force = force
        self._p = self._tool_position(self._q)
        self._tick += 1
        return self.state

    def _tool_position(self, q: FloatArray) -> FloatArray:
        pin.forwardKinematics(self._model, self._data, q)
        return np.array(pin.updateFramePlacement(self._model, self._data, self._frame).translation)

    def _solve_contact(self, penetration: float, v_free: FloatArray, G: FloatArray) -> FloatArray:
        """The end-of-tick force (3,) [N]: f = law(v_free + dt G f), by damped Newton.

        The start is the last tick's force (the contact varies little in 1 ms); each
        Newton step is halved until the residual norm decreases, which keeps the
        iteration from cycling in the steep stick region of the friction law.
        """
        dt = self.dt
        eye = np.eye(3)
        dtG = dt * G

        def residual(f: FloatArray) -> tuple[FloatArray, FloatArray, float]:
            phi, D = self._law(penetration, v_free + dtG @ f, dt)
            r = f - phi
            return r, D, float(r @ r)

        candidates = [self._force, self._law(penetration, v_free, dt)[0]]
        force = min(candidates, key=lambda f: residual(f)[2])
        r, D, norm2 = residual(force)
        for _ in range(50):
            if norm2 < 1e-20:
                break
            step = np.linalg.solve(eye - D @ dtG, r)
            alpha = 1.0
            for _ in range(20):
                trial = force - alpha * step
                r_t, D_t, norm2_t = residual(trial)
                if norm2_t < norm2:
                    break
                alpha *= 0.5
            force, r, D, norm2 = trial, r_t, D_t, norm2_t
        return force - r  # = law(v(force)): a force the contact law produces, f_n >= 0 and |f_t| <= mu f_n

    def _law(self, penetration: float, v: FloatArray, shift: float) -> tuple[FloatArray, FloatArray]:
        """Contact force (3,) [N] for tool velocity v (3,) [m/s] and its Jacobian d f / d v (3, 3).

        The penetration used is ``penetration - shift v_z``: shift = dt gives the
        end-of-tick penetration after the semi-implicit position update, 0 the current one.
        """
        # scalar arithmetic: this runs several times per tick, and numpy's per-call
        # overhead on 3-vectors would dominate
        table = self.table
        vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
        delta = penetration - shift * vz
        fn = table.stiffness * delta - table.damping * vz
        if delta <= 0.0 or fn <= 0.0:
            return np.zeros(3), np.zeros((3, 3))
        dfn_dvz = -(table.stiffness * shift + table.damping)
        vs, mu = table.stick_velocity, table.friction
        speed = math.hypot(vx, vy)
        s = math.tanh(speed / vs)
        if speed > 1e-12:
            ux, uy = vx / speed, vy / speed
            gx, gy = s * ux, s * uy
            # d(s(|v|) u)/dv = (s / |v|) (I - u u^T) + s'(|v|) u u^T
            a, b = s / speed, (1.0 - s * s) / vs
            dxx, dxy, dyy = a + (b - a) * ux * ux, (b - a) * ux * uy, a + (b - a) * uy * uy
        else:
            gx, gy = vx / vs, vy / vs
            dxx, dxy, dyy = 1.0 / vs, 0.0, 1.0 / vs
        m = mu * fn
        force = np.array([-m * gx, -m * gy, fn])
        D = np.array(
            [
                [-m * dxx, -m * dxy, -mu * gx * dfn_dvz],
                [-m * dxy, -m * dyy, -mu * gy * dfn_dvz],
                [0.0, 0.0, dfn_dvz],
            ]
        )
        return force, D


class ToolTrajectory(NamedTuple):
    """A tool reference sampled at every control tick, in the root frame.

    Attributes:
        position: (N, 3) tool positions [m]; z is the table height.
        velocity: (N, 3) [m/s].
        acceleration: (N, 3) [m/s^2].
        dt: sample period [s].
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    dt: float

    @classmethod
    def from_positions(cls, position: ArrayLike, dt: float) -> ToolTrajectory:
        """Velocities and accelerations of (N, 3) positions [m] by central differences (N >= 3)."""
        p = np.asarray(position, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 3 or not np.isfinite(p).all():
            raise ControlInputError(f"positions must be a finite (N >= 3, 3) array [m]; got shape {p.shape}")
        if not (np.isfinite(dt) and dt > 0):
            raise ControlInputError(f"dt must be > 0 [s]; got {dt}")
        v = np.gradient(p, dt, axis=0)
        return cls(p, v, np.gradient(v, dt, axis=0), float(dt))

    def target(self, tick: int) -> ToolTarget:
        """The reference of one tick."""
        return ToolTarget(self.position[tick], self.velocity[tick], self.acceleration[tick])


def resample_tool_path(positions: ArrayLike, dt: float, rate_dt: float = 1e-3) -> ToolTrajectory:
    """A tool path sampled at ``dt`` (e.g. the kinematic tracker's) as a 1 kHz reference.

    A cubic spline through the (N, 3) samples [m] with zero end velocities
    (clamped), so the reference starts and ends at rest; velocities and
    accelerations are the spline's own derivatives.

    Args:
        positions: (N >= 2, 3) tool positions [m] at period dt.
        dt: their period [s].
        rate_dt: the control period of the result [s].
    """
    from scipy.interpolate import CubicSpline

    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2 or not np.isfinite(p).all():
        raise ControlInputError(f"positions must be a finite (N >= 2, 3) array [m]; got shape {p.shape}")
    if not (np.isfinite(dt) and dt > 0 and np.isfinite(rate_dt) and 0 < rate_dt <= dt):
        raise ControlInputError(f"need 0 < rate_dt <= dt [s]; got dt={dt}, rate_dt={rate_dt}")
    t = np.arange(len(p)) * dt
    spline = CubicSpline(t, p, axis=0, bc_type="clamped")
    ticks = np.arange(0.0, t[-1] + 0.5 * rate_dt, rate_dt)
    return ToolTrajectory(spline(ticks), spline(ticks, 1), spline(ticks, 2), float(rate_dt))


def _min_jerk_phase(duration: float, dt: float) -> FloatArray:
    """Min-jerk phase in [0, 1] on ticks 0..N-1: 10 s^3 - 15 s^4 + 6 s^5 of s = t / duration.

    It starts and stops at rest (zero velocity and acceleration).
    """
    if not (np.isfinite(duration) and duration > 0 and np.isfinite(dt) and 0 < dt < duration):
        raise ControlInputError(f"need 0 < dt < duration [s]; got dt={dt}, duration={duration}")
    t = np.arange(round(duration / dt)) * dt / duration
    return np.asarray(10 * t**3 - 15 * t**4 + 6 * t**5)


def circle_wipe(
    center: ArrayLike, radius: float, height: float, duration: float, dt: float = 1e-3, turns: float = 2.0
) -> ToolTrajectory:
    """A circular wipe starting and ending at rest (min-jerk timing of the angle).

    Args:
        center: (2,) circle centre on the table [m].
        radius: [m].
        height: table height z [m].
        duration: [s].
        dt: sample period [s].
        turns: number of turns.
    """
    c = check_vector(center, 2, "circle centre [m]")
    angle = 2 * np.pi * turns * _min_jerk_phase(duration, dt)
    xyz = np.stack(
        [c[0] + radius * np.cos(angle), c[1] + radius * np.sin(angle), np.full_like(angle, height)]
    )
    return ToolTrajectory.from_positions(xyz.T, dt)


def zigzag_wipe(
    start: ArrayLike,
    length: float,
    amplitude: float,
    strokes: int,
    height: float,
    duration: float,
    dt: float = 1e-3,
) -> ToolTrajectory:
    """A zig-zag wipe: advance ``length`` along y while sweeping +-``amplitude`` along x.

    x = x0 + amplitude sin(pi strokes s), y = y0 + length s, with s the min-jerk phase,
    so each stroke is a smooth half-sine and the motion starts and ends at rest.

    Args:
        start: (2,) first point on the table [m].
        length: advance along y [m].
        amplitude: stroke half-width along x [m].
        strokes: number of strokes.
        height: table height z [m].
        duration: [s].
        dt: sample period [s].
    """
    p0 = check_vector(start, 2, "zig-zag start [m]")
    s = _min_jerk_phase(duration, dt)
    x = p0[0] + amplitude * np.sin(np.pi * strokes * s)
    xyz = np.stack([x, p0[1] + length * s, np.full_like(s, height)])
    return ToolTrajectory.from_positions(xyz.T, dt)


class ClosedLoopReport(NamedTuple):
    """What a closed-loop run measured, per 1 kHz tick (N ticks).

    Attributes:
        force: (N, 3) contact force on the tool during each tick, world frame [N].
        normal_force: (N,) its z component f_n [N].
        tracking_error: (N,) distance in the table plane between the tool and the reference [m].
        tool_position: (N, 3) tool frame origin at the start of each tick [m].
        q: (N, n) joint positions at the start of each tick [rad].
        tau: (N, n) applied torques [N m].
        qp_time: (N,) wall time of each controller tick [s].
        first_contact_tick: the first tick with f_n > 0, or None.
        joint_limit_violations: ticks with a joint outside its position limits.
        velocity_limit_violations: ticks with a joint faster than its velocity limit.
        shoulder_violations: ticks violating the robot's joint inequalities (iCub shoulder).
        torque_limit_violations: ticks with a torque beyond the effort limits.
        daqp_ticks: ticks whose QP DAQP solved (OSQP's fallback, or every tick with solver="daqp").
    """

    force: FloatArray
    normal_force: FloatArray
    tracking_error: FloatArray
    tool_position: FloatArray
    q: FloatArray
    tau: FloatArray
    qp_time: FloatArray
    first_contact_tick: int | None
    joint_limit_violations: int
    velocity_limit_violations: int
    shoulder_violations: int
    torque_limit_violations: int
    daqp_ticks: int

    def in_contact_force(self) -> FloatArray:
        """(M,) f_n [N] from the first contact tick on (empty without contact)."""
        if self.first_contact_tick is None:
            return np.zeros(0)
        return self.normal_force[self.first_contact_tick :]

    def summary(self, band: tuple[float, float] = (2.0, 10.0)) -> str:
        """Force, tracking and limit statistics as a few lines of text, for examples and logs."""
        f = self.in_contact_force()
        force = f"{f.min():.2f}-{f.max():.2f} N" if len(f) else "no contact"
        return "\n".join(
            [
                f"{len(self.normal_force)} ticks: normal force {force} after first contact, "
                f"{100 * self.fraction_in_band(*band):.2f} % of ticks in [{band[0]:g}, {band[1]:g}] N",
                f"tracking error median {np.median(self.tracking_error) * 1e3:.3f} mm, "
                f"max {self.tracking_error.max() * 1e3:.3f} mm; "
                f"QP median {np.median(self.qp_time) * 1e6:.0f} us",
                f"violations: joint limits {self.joint_limit_violations}, velocity "
                f"{self.velocity_limit_violations}, shoulder {self.shoulder_violations}, "
                f"torque {self.torque_limit_violations}",
            ]
        )

    def fraction_in_band(self, low: float, high: float) -> float:
        """Fraction of the ticks after first contact with low <= f_n <= high; 0 without contact."""
        f = self.in_contact_force()
        return float(np.mean((f >= low) & (f <= high))) if len(f) else 0.0


def run_closed_loop(
    controller: TorqueQPController, simulation: ContactSimulation, trajectory: ToolTrajectory
) -> ClosedLoopReport:
    """Run the controller on the simulator along a reference, one QP per tick.

    Each tick the controller gets the simulator's q, qd and last contact force and
    the reference of the tick; its torques drive the next simulation step.

    Raises:
        ControlInputError: the three rates differ.
        InfeasibleQPError: a tick's QP failed; the simulation stops there (it carries the tick).
    """
    dt = controller.config.dt
    if not (np.isclose(simulation.dt, dt) and np.isclose(trajectory.dt, dt)):
        raise ControlInputError(
            f"controller, simulation and trajectory need one rate; got dt = {dt}, {simulation.dt}, "
            f"{trajectory.dt} [s]"
        )
    robot = simulation.robot
    N, n = len(trajectory.position), robot.nq
    force = np.zeros((N, 3))
    tool = np.zeros((N, 3))
    qs = np.zeros((N, n))
    qds = np.zeros((N, n))
    taus = np.zeros((N, n))
    times = np.zeros(N)
    daqp_ticks = 0
    controller.reset()
    state = simulation.state
    for k in range(N):
        qs[k], qds[k], tool[k] = state.q, state.qd, state.tool_position
        command = controller.compute(state.q, state.qd, state.force, trajectory.target(k))
        taus[k], times[k] = command.tau, command.solve_time
        daqp_ticks += command.solver == "daqp"
        state = simulation.step(command.tau)
        force[k] = state.force
    lim = robot.limits
    tol = VIOLATION_TOLERANCE
    contact = np.flatnonzero(force[:, 2] > 0.0)
    return ClosedLoopReport(
        force=force,
        normal_force=force[:, 2].copy(),
        tracking_error=np.linalg.norm(tool[:, :2] - trajectory.position[:, :2], axis=1),
        tool_position=tool,
        q=qs,
        tau=taus,
        qp_time=times,
        first_contact_tick=int(contact[0]) if len(contact) else None,
        joint_limit_violations=int(np.any((qs < lim.lower - tol) | (qs > lim.upper + tol), axis=1).sum()),
        velocity_limit_violations=int(np.any(np.abs(qds) > lim.velocity + tol, axis=1).sum()),
        shoulder_violations=int(np.any(robot.joint_inequalities.violation(qs) > tol, axis=1).sum()),
        torque_limit_violations=int(np.any(np.abs(taus) > lim.effort * (1 + 1e-12), axis=1).sum()),
        daqp_ticks=daqp_ticks,
    )


def simulate_wipe(
    robot: RobotModel,
    trajectory: ToolTrajectory,
    *,
    config: TorqueQPConfig | None = None,
    table: TableContact | None = None,
    gap: float = 1e-3,
) -> ClosedLoopReport:
    """Place the tool ``gap`` [m] above the first reference point, then run the wipe in contact.

    Args:
        robot: the arm.
        trajectory: the tool reference; its first z is the table height.
        config: controller settings (default :class:`TorqueQPConfig`).
        table: the simulated table (default :class:`TableContact` at the reference height).
        gap: start height of the tool above the table [m].

    Raises:
        ControlInputError: the tool would start inside the table.
    """
    start = trajectory.position[0] + np.array([0.0, 0.0, gap])
    table = table or TableContact(height=float(trajectory.position[0, 2]))
    if start[2] < table.height:
        raise ControlInputError(
            f"the tool would start {table.height - start[2]:.4f} m inside the table (start z "
            f"{start[2]:.4f} m, table {table.height:.4f} m): lower the table or raise the reference"
        )
    q0 = ToolPlacer(robot).place(start, require_convergence=True).q
    controller = TorqueQPController(robot, config, posture=q0)
    simulation = ContactSimulation(robot, table, q0, dt=controller.config.dt)
    return run_closed_loop(controller, simulation, trajectory)
