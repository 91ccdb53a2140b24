"""A torque-level QP controller whose contact force is a variable bounded to [f_min, f_max].

Every control tick (1 kHz) solves one quadratic program in x = [qdd, tau, f]:
joint accelerations qdd (n,) [rad/s^2], joint torques tau (n,) [N m] and the 3-D
force f = (f_x, f_y, f_n) (3,) [N] that the table puts on the tool frame origin,
in the world (root) frame; the table normal is +z, so f_n = f_z.

Hard constraints:

- rigid-body dynamics, M(q) qdd + h(q, qd) = tau + J(q)^T f, with J the tool frame's
  (3, n) linear Jacobian (LOCAL_WORLD_ALIGNED) and h the Coriolis, centrifugal and
  gravity terms;
- the contact model (below), which ties f_n to the motion;
- f_lo <= f_n <= f_hi, normally [f_min + margin, f_max - margin];
- the friction pyramid |f_x| <= mu f_n, |f_y| <= mu f_n: four faces, the full mu on
  each, no mu/sqrt(2) inner approximation. It circumscribes the isotropic Coulomb
  cone |f_t| <= mu f_n of the table, so every friction force the table can apply is
  admissible; the controller does not use friction as an actuator (the tangential
  force is tied to the measured friction, below), so it needs no inner pyramid;
- |tau| <= tau_max (the URDF effort limits);
- joint position limits through the predicted position q + T qd + T^2 qdd for
  T = dt (the next tick, with semi-implicit Euler) and for T = ``limit_horizon`` (a
  braking preview, so that the arm never arrives at a limit faster than its torques
  can stop it), both inside the limits tightened by ``limit_margin``, so that the
  contact model's one-tick error cannot push a joint past its real limit; joint
  velocity limits through qd + dt qdd, inside (1 - ``velocity_margin``) of them;
- the iCub shoulder cable constraints A q <= b - margin on the same two predictions.

A position bound that the measured state already passes is relaxed to "no further"
(the bound becomes q itself), so a disturbance never makes the QP infeasible.

The contact model. In a compliant contact the force is not free: the table
produces whatever its spring-damper gives for the motion. The controller assumes a
spring-damper of estimated stiffness k_c [N/m] and damping d_c [N s/m] and predicts
the normal force one tick ahead from the measured force f_meas (so the table
height need not be known):

    v_z' = v_z + dt (J_z qdd + a0_z)           (tool z velocity at the next tick)
    f_n  = f_meas_n - k_c dt v_z' - d_c (v_z' - v_z),

that is f_n + (k_c dt^2 + d_c dt) J_z qdd = f_meas_n - k_c dt v_z - (k_c dt^2 + d_c dt) a0_z,
where a0 = Jdot qd is the tool's acceleration drift. This equality row is what
makes the bound on f a bound on the real force. The tangential force is not
modelled as free either: a soft cost keeps f_t at r f_n, with r = f_t,meas / f_n,meas
the measured friction ratio (clipped into the pyramid).

A new contact starts below the band: there the lower bound is the measured force
(the force may not drop while the force cost raises it), and above the band the
upper bound comes back to f_max by at most ``force_rate`` dt per tick, so the QP
stays feasible when the tool first touches (f_meas ~ 0) or when model error left
the force just outside the band. Out of contact (f_meas,n <= ``contact_threshold``)
f = 0 and the tool task drives the tool down, at most at ``approach_speed``, to the
depth f_goal / k_c under the reference height.

Soft costs (weighted least squares):

- tool position task with feed-forward: J_p qdd + a0 = a_ref + Kp (p_ref - p) + Kd (v_ref - v)
  on x and y always, and on z only out of contact (in contact z follows the force). In the
  plane it is written a_ref + Kd (v_goal - v), v_goal = v_ref + Kp / Kd (p_ref - p), with
  |v_goal| capped to ``tracking_speed_max`` and the whole demand to
  ``tracking_acceleration_max`` (the same law wherever the reference is near the tool): a
  reference step pulls the tool across the table at a bounded speed, where the contact
  model still predicts the force;
- palm-down orientation: J_w,xy qdd + w0_xy = Kp e_xy - Kd w_xy with e = z_tool x (-z),
  the rotation about the table normal (yaw) left free;
- posture damping: qdd = Kp_q (q_posture - q) - Kd_q qd;
- force: f_n = f_meas,n + (dt / T_f) (f_goal - f_meas,n), a first-order approach
  (its step capped at ``force_rate`` dt) to f_goal, the desired force clipped to
  ``force_goal_inset`` inside the hard bounds (a command of 20 N aims at 9.25 N;
  the hard bound still catches every overshoot);
- regularisation of qdd, tau and f.

The QP is solved with OSQP in one workspace built once with a fixed sparsity
pattern (dense blocks for M, J, the task Hessian); each tick only calls
``update(Px, q, Ax, l, u)`` and ``solve``, warm-started from the last solution. The
variables are preconditioned by a fixed diagonal scaling (qdd by 1/sqrt(M_ii), tau
by its effort limit). On a tick where OSQP stops without a solution within
``max_iterations`` (ADMM crawls when many torque bounds are active at once, after a
reference jump or an unexpected force), the same QP is solved by DAQP, a dense dual
active-set solver that is exact on it in a few iterations; only if DAQP fails too is
the QP declared infeasible (:class:`~tableclean.errors.InfeasibleQPError`, with the tick).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import daqp
import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import ControlInputError, InfeasibleQPError
from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]

#: OSQP's infinity: bounds at or beyond it are treated as absent.
OSQP_INF = 1e30

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_OSQP_SOLVED = osqp.SolverStatus.OSQP_SOLVED
#: DAQP's ``sense`` flag of an equality row.
_DAQP_EQUALITY = 5

#: OSQP settings that are not tuning values of the controller.
OSQP_SETTINGS: dict[str, float | bool] = {
    "warm_starting": True,
    "polishing": False,
    "verbose": False,
    "check_termination": 5,
}


@dataclass(frozen=True)
class TorqueQPConfig:
    """Settings of :class:`TorqueQPController`, with units and reasons.

    Attributes:
        dt: control period [s]; the 1 kHz loop of the iCub and the KUKA FRI.
        force_min: lowest normal force [N]; below it the sponge slides over dirt without cleaning.
        force_max: highest normal force [N]; above it the sponge squashes flat and the iCub
            wrist (0.45-0.65 N m) saturates.
        force_desired: target normal force [N], the middle of the band.
        force_margin: the hard bounds are [force_min + margin, force_max - margin] [N], to
            absorb the one-tick prediction error (stiffness estimate, linearisation).
        force_goal_inset: the force cost aims at force_desired clipped to this far inside the
            hard bounds [N], so a command outside the band (20 N, 0 N) is met by the nearest
            force the band allows without keeping the hard bound active on every tick.
        friction: friction coefficient mu of the pyramid [-]; a sponge on laminate.
        contact_stiffness: estimated table-sponge stiffness k_c [N/m]; a kitchen sponge is 2-5 kN/m.
        contact_damping: estimated contact damping d_c [N s/m].
        contact_threshold: measured f_n above this [N] means in contact (sensor noise floor).
        force_time_constant: T_f [s] of the first-order approach of f_n to the desired force;
            10 ticks, slow enough for the wrist torques.
        force_rate: [N/s] top rate of the force goal, and of the upper bound's return to the
            band when model error left the force above it; at k_c = 3 kN/m, 100 N/s is a
            penetration speed of 3 cm/s, which the wrist torques can make.
        limit_horizon: braking preview T [s] of the joint position and shoulder limits.
        limit_margin: the next tick and the preview keep this far inside the position and
            shoulder limits [rad], room for what the model does not predict (contact
            impacts, stick-slip, the contact force's one-tick error).
        approach_speed: top tool speed toward the table out of contact [m/s]; slow enough that
            the impact (d_c v) stays well under force_min.
        velocity_margin: the next tick's joint speeds stay within (1 - margin) of the velocity
            limits [-], room for the contact model's one-tick error (a 10 N misprediction on
            the iCub wrist is a few percent of its limit in one tick).
        tracking_speed_max: top tool speed the position task asks for in the table plane
            [m/s]: the velocity goal v_ref + kp / kd (p_ref - p) is capped to it, so a
            reference step (a jump of the plan, a far first point) is crossed at this speed
            rather than at kp times the error; 2.5 times the path timing's speed cap.
        tracking_acceleration_max: top tool acceleration the position task asks for in the
            table plane [m/s^2]; 20 times the path timing's cap.
        kp_position: tool position stiffness [1/s^2]; 20 rad/s bandwidth.
        kd_position: tool velocity gain [1/s]; critical damping of kp_position.
        kp_orientation: palm-down stiffness [1/s^2].
        kd_orientation: palm-down damping [1/s].
        kp_posture: pull toward the reference posture [1/s^2]; weak, it only shapes the null space.
        kd_posture: joint velocity damping [1/s].
        weight_position: weight of the tool position task [(s^2/m)^2].
        weight_orientation: weight of the palm-down task [(s^2/rad)^2].
        weight_force: weight of the force task [1/N^2].
        weight_friction: weight of the tangential-force tie f_t = r f_n [1/N^2].
        weight_posture: weight of the posture task [(s^2/rad)^2].
        regularization: weight on qdd, tau and f, keeps the Hessian positive definite.
        eps: OSQP absolute and relative tolerance.
        max_iterations: iteration cap of each solver; no tick can hang (300 OSQP
            iterations are ~0.3 ms; a nominal tick takes 10-25).
        solver: ``osqp`` (one warm-started workspace, the default) or ``daqp`` (dense
            dual active-set, every tick).
        daqp_fallback: when OSQP stops without a solution (its cap, or a doubtful
            infeasibility), solve the same QP with DAQP before giving up.
    """

    dt: float = 1e-3
    force_min: float = 2.0
    force_max: float = 10.0
    force_desired: float = 6.0
    force_margin: float = 0.25
    force_goal_inset: float = 0.5
    friction: float = 0.5
    contact_stiffness: float = 3000.0
    contact_damping: float = 30.0
    contact_threshold: float = 0.05
    force_time_constant: float = 0.01
    force_rate: float = 100.0
    limit_horizon: float = 0.02
    limit_margin: float = 0.01
    velocity_margin: float = 0.05
    approach_speed: float = 0.03
    tracking_speed_max: float = 0.5
    tracking_acceleration_max: float = 10.0
    kp_position: float = 400.0
    kd_position: float = 40.0
    kp_orientation: float = 400.0
    kd_orientation: float = 40.0
    kp_posture: float = 4.0
    kd_posture: float = 8.0
    weight_position: float = 1.0
    weight_orientation: float = 0.1
    weight_force: float = 10.0
    weight_friction: float = 10.0
    weight_posture: float = 1e-3
    regularization: float = 1e-6
    eps: float = 1e-6
    max_iterations: int = 300
    solver: str = "osqp"
    daqp_fallback: bool = True

    def __post_init__(self) -> None:
        positive = {
            "dt": self.dt,
            "contact_stiffness": self.contact_stiffness,
            "force_time_constant": self.force_time_constant,
            "force_rate": self.force_rate,
            "limit_horizon": self.limit_horizon,
            "approach_speed": self.approach_speed,
            "kd_position": self.kd_position,
            "tracking_speed_max": self.tracking_speed_max,
            "tracking_acceleration_max": self.tracking_acceleration_max,
            "eps": self.eps,
            "max_iterations": float(self.max_iterations),
        }
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise ControlInputError(f"TorqueQPConfig.{name} must be finite and > 0; got {value}")
        if not self.velocity_margin < 1.0:
            raise ControlInputError(
                f"TorqueQPConfig.velocity_margin must be in [0, 1); got {self.velocity_margin}"
            )
        if self.solver not in ("osqp", "daqp"):
            raise ControlInputError(f"TorqueQPConfig.solver must be 'osqp' or 'daqp'; got {self.solver!r}")
        values = [getattr(self, name) for name in self.__dataclass_fields__ if name != "solver"]
        if not all(np.isfinite(v) and v >= 0 for v in values):
            raise ControlInputError(f"every TorqueQPConfig value must be finite and >= 0; got {self}")
        lo, hi = self.force_min + self.force_margin, self.force_max - self.force_margin
        if not 0 < lo < hi:
            raise ControlInputError(
                f"need 0 < force_min + force_margin < force_max - force_margin [N]; got [{lo}, {hi}]"
            )


class ToolTarget(NamedTuple):
    """Reference of the tool frame origin at one tick, in the root frame.

    Attributes:
        position: (3,) p_ref [m]; its z is the table height the tool presses on.
        velocity: (3,) v_ref [m/s], feed-forward.
        acceleration: (3,) a_ref [m/s^2], feed-forward.
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


class TorqueCommand(NamedTuple):
    """Output of one :meth:`TorqueQPController.compute` tick.

    Attributes:
        tau: (n,) joint torques to apply [N m], inside the effort limits.
        qdd: (n,) planned joint accelerations [rad/s^2].
        force: (3,) planned contact force on the tool, world frame [N].
        in_contact: the tick used the contact model (measured f_n above the threshold).
        tick: index of this tick since the last reset.
        iterations: solver iterations of this tick (OSQP's, plus DAQP's if it was called).
        solver: ``osqp`` or ``daqp``, the solver whose answer this is.
        solve_time: wall time of the whole tick, matrices included [s].
    """

    tau: FloatArray
    qdd: FloatArray
    force: FloatArray
    in_contact: bool
    tick: int
    iterations: int
    solver: str
    solve_time: float


def _fixed_pattern(mask: NDArray[np.bool_], values: FloatArray) -> tuple[sp.csc_matrix, NDArray[np.intp]]:
    """A CSC matrix holding every entry of ``mask`` (explicit zeros kept), and the flat
    indices that read its data out of a dense C-ordered array: ``dense.ravel()[idx]``.

    The pattern never changes, so OSQP's workspace (and its factorisation's symbolic
    structure) stays valid when the values change each tick.
    """
    cols, rows = np.nonzero(mask.T)  # column-major order, rows ascending in each column
    idx = rows * mask.shape[1] + cols
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=mask.shape[1]))])
    matrix = sp.csc_matrix((values.ravel()[idx], rows, indptr), shape=mask.shape)
    return matrix, idx


def _as_vector(value: ArrayLike, size: int, name: str) -> FloatArray:
    """Shape check only (finiteness is checked by the caller, for several vectors at once)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        arr = value
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ControlInputError(f"{name} must be {size} numbers; got {value!r}") from exc
    if arr.shape != (size,):
        raise ControlInputError(f"{name} must have shape ({size},); got shape {arr.shape}")
    return arr


def check_vector(value: ArrayLike, size: int, name: str) -> FloatArray:
    """Validate a finite float vector of shape (size,) where it enters; raise ControlInputError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControlInputError(f"{name} must be {size} numbers; got {value!r}") from exc
    if arr.shape != (size,):
        raise ControlInputError(f"{name} must have shape ({size},); got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ControlInputError(f"{name} must be finite; got {arr.tolist()}")
    return arr


class TorqueQPController:
    """Task-space torque control with a bounded contact force, one OSQP QP per tick.

    See the module docstring for the problem, the contact model and the costs.

    Args:
        robot: the arm; its effort, position and velocity limits and joint
            inequalities (the iCub shoulder) are hard constraints.
        config: gains, weights, force band and contact estimates.
        posture: (n,) reference posture of the posture damping [rad]; default
            the robot's neutral configuration.
    """

    def __init__(
        self, robot: RobotModel, config: TorqueQPConfig | None = None, posture: ArrayLike | None = None
    ) -> None:
        self.robot = robot
        self.config = cfg = config or TorqueQPConfig()
        n = robot.nq
        self.n = n
        self._model = robot.model
        self._data = robot.model.createData()
        self._frame = robot.model.getFrameId(robot.tool_frame)
        self._zero = np.zeros(n)
        self.posture = robot.neutral() if posture is None else robot.check_q(posture, name="posture")
        lim = robot.limits
        self._lower, self._upper = lim.lower, lim.upper
        self._vmax, self._effort = lim.velocity * (1.0 - cfg.velocity_margin), lim.effort
        ineq = robot.joint_inequalities
        self._A_sh, self._b_sh = ineq.A, ineq.b
        m_sh = len(ineq.b)

        # --- variable and row layout -----------------------------------------------
        nx = 2 * n + 3
        self._iq, self._it, self._if = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + 3)
        ifn = 2 * n + 2  # column of f_n
        r_dyn = slice(0, n)
        self._r_contact = n
        r_tau = slice(n + 1, 2 * n + 1)
        r_box = slice(2 * n + 1, 3 * n + 1)
        self._r_fn = 3 * n + 1
        r_pyr = slice(3 * n + 2, 3 * n + 6)
        r_sh1 = slice(3 * n + 6, 3 * n + 6 + m_sh)
        r_sh2 = slice(3 * n + 6 + m_sh, 3 * n + 6 + 2 * m_sh)
        m = 3 * n + 6 + 2 * m_sh
        self._r_dyn, self._r_tau, self._r_box = r_dyn, r_tau, r_box
        self._r_pyr, self._r_sh1, self._r_sh2 = r_pyr, r_sh1, r_sh2

        # Constraint matrix: a dense array whose structural non-zeros are fixed once;
        # each tick writes M, J and the contact row into it and sends A[mask] in CSC order.
        A = np.zeros((m, nx))
        mask = np.zeros((m, nx), dtype=bool)
        mask[r_dyn, :n] = True  # M
        A[r_dyn, n : 2 * n] = -np.eye(n)
        mask[r_dyn, n : 2 * n] = np.eye(n, dtype=bool)
        mask[r_dyn, 2 * n :] = True  # -J^T
        mask[n, :n] = True  # J_z; the row is divided by c = k_c dt^2 + d_c dt
        A[n, ifn] = 1.0 / (cfg.contact_stiffness * cfg.dt**2 + cfg.contact_damping * cfg.dt)
        mask[n, ifn] = True
        A[r_tau, n : 2 * n] = np.eye(n)
        mask[r_tau, n : 2 * n] = np.eye(n, dtype=bool)
        A[r_box, :n] = np.eye(n)
        mask[r_box, :n] = np.eye(n, dtype=bool)
        A[self._r_fn, ifn] = 1.0
        mask[self._r_fn, ifn] = True
        mu = cfg.friction
        for k, (axis, sign) in enumerate([(0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0)]):
            row = 3 * n + 2 + k
            A[row, 2 * n + axis] = 1.0
            A[row, ifn] = sign * mu
            mask[row, [2 * n + axis, ifn]] = True
        T, dt = cfg.limit_horizon, cfg.dt
        if m_sh:
            A[r_sh1, :n] = ineq.A * dt**2
            A[r_sh2, :n] = ineq.A * T**2
            mask[r_sh1, :n] = ineq.A != 0
            mask[r_sh2, :n] = ineq.A != 0
        self._A = A
        A_csc, self._A_idx = _fixed_pattern(mask, A)

        # Hessian: upper triangle of a dense qdd block, diagonal tau, f block with f_t-f_n coupling.
        Pmask = np.zeros((nx, nx), dtype=bool)
        Pmask[:n, :n] = np.triu(np.ones((n, n), dtype=bool))
        Pmask[n : 2 * n, n : 2 * n] = np.eye(n, dtype=bool)
        Pmask[2 * n :, 2 * n :] = np.eye(3, dtype=bool)
        Pmask[2 * n, ifn] = Pmask[2 * n + 1, ifn] = True
        self._P = np.zeros((nx, nx))
        P_csc, self._P_idx = _fixed_pattern(Pmask, np.eye(nx))
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._lin = np.zeros(nx)
        self._nx, self._m = nx, m

        # constant parts of the bounds and costs, and per-tick constants
        self._l[r_tau], self._u[r_tau] = -self._effort, self._effort
        self._l[r_pyr] = (-OSQP_INF, 0.0, -OSQP_INF, 0.0)
        self._u[r_pyr] = (0.0, OSQP_INF, 0.0, OSQP_INF)
        self._l[r_sh1] = self._l[r_sh2] = -OSQP_INF
        self._m_sh = m_sh
        self._T = T
        margin = cfg.limit_margin
        self._lower_m, self._upper_m = self._lower + margin, self._upper - margin
        self._b_sh_m = self._b_sh - margin
        self._inv_dt, self._inv_dt2, self._inv_T2 = 1.0 / dt, 1.0 / dt**2, 1.0 / T**2
        self._c_contact = cfg.contact_stiffness * dt**2 + cfg.contact_damping * dt
        self._band_lo = cfg.force_min + cfg.force_margin
        self._band_hi = cfg.force_max - cfg.force_margin
        self._force_gain = dt / cfg.force_time_constant
        self._kp_kd = cfg.kp_position / cfg.kd_position
        self._speed_cap, self._accel_cap = cfg.tracking_speed_max, cfg.tracking_acceleration_max
        self._force_step = cfg.force_rate * dt
        inset = min(cfg.force_goal_inset, 0.5 * (self._band_hi - self._band_lo))
        self._f_target = min(max(cfg.force_desired, self._band_lo + inset), self._band_hi - inset)
        self._sqrt_wp = float(np.sqrt(cfg.weight_position))
        sqrt_wo = float(np.sqrt(cfg.weight_orientation))
        self._sw = np.array([self._sqrt_wp, self._sqrt_wp, self._sqrt_wp, sqrt_wo, sqrt_wo])
        self._bt = np.zeros(5)
        self._w_diag = cfg.weight_posture + cfg.regularization
        i0 = 2 * n
        self._P[n : 2 * n, n : 2 * n].flat[:: n + 1] = cfg.regularization
        self._P[i0, i0] = self._P[i0 + 1, i0 + 1] = cfg.weight_friction + cfg.regularization

        # Fixed diagonal preconditioner x = s z: qdd by 1/sqrt(M_ii) at the posture (the
        # wrist's inertia is 1000 times the torso's smaller), tau by its effort limit. On
        # ticks where a force bound is active it cuts OSQP's iterations about fourfold.
        M0 = pin.crba(self._model, self._data, self.posture)
        self._scale = np.ones(nx)
        self._scale[:n] = 1.0 / np.sqrt(np.diag(M0))
        self._scale[n : 2 * n] = np.maximum(self._effort, 1e-3)
        self._ss = np.outer(self._scale, self._scale)
        self._P_scaled = np.zeros((nx, nx))
        self._A_scaled = np.zeros((m, nx))
        A_csc.data *= self._scale[np.asarray(self._A_idx % nx)]

        self._solver = osqp.OSQP()
        self._solver.setup(
            P_csc,
            self._lin,
            A_csc,
            -np.ones(m),
            np.ones(m),
            eps_abs=cfg.eps,
            eps_rel=cfg.eps,
            max_iter=cfg.max_iterations,
            **OSQP_SETTINGS,
        )
        # osqp.OSQP's update and solve wrap the extension's solver: they also keep a copy of
        # the problem for its derivatives and copy every info field into a new namespace, an
        # eighth of a tick (277 -> 240 us on the benchmark's wipe). The tick calls the
        # extension's solver the same way itself (_solve_osqp), and falls back to the public
        # calls on an osqp without it.
        extension = getattr(self._solver, "_solver", None)
        lean = all(hasattr(extension, name) for name in ("update_data_vec", "update_data_mat", "solve"))
        self._osqp_extension = extension if lean else None
        self.tick = 0

    def _solve_osqp(
        self, Px: FloatArray, q: FloatArray, Ax: FloatArray, lo: FloatArray, up: FloatArray
    ) -> tuple[bool, int, str, FloatArray | None]:
        """Update the OSQP problem's values (its sparsity is fixed) and solve it.

        OSQP refuses an update whose bounds cross (l > u) and then solves the problem it
        had, the previous tick's: bounds beyond +-OSQP_INF, clipped there, can cross. Such
        an update, or any other it refuses, is reported unsolved, never the old answer.

        Returns:
            (solved, iterations, status text, solution x or None).
        """
        lo, up = np.maximum(lo, -OSQP_INF), np.minimum(up, OSQP_INF)  # as osqp.OSQP.update clips
        if (lo > up).any():
            rows = np.flatnonzero(lo > up)[:5].tolist()
            return False, 0, f"bounds beyond +-{OSQP_INF:g} cross on rows {rows}", None
        extension = self._osqp_extension
        if extension is None:
            self._solver.update(Px=Px, q=q, Ax=Ax, l=lo, u=up)
            result = self._solver.solve(raise_error=False)
            info, x = result.info, result.x
        else:  # what osqp.OSQP.update and .solve call, in their order
            refused = extension.update_data_vec(q=q, l=lo, u=up)
            refused = refused or extension.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
            if refused:
                return False, 0, f"OSQP refused the problem data (error {refused})", None
            extension.solve()
            info, x = extension.info, extension.solution.x
        return info.status_val == _OSQP_SOLVED, int(info.iter), str(info.status), x

    def reset(self, posture: ArrayLike | None = None) -> None:
        """Restart the tick count; optionally set a new (n,) reference posture [rad]."""
        if posture is not None:
            self.posture = self.robot.check_q(posture, name="posture")
        self.tick = 0

    def compute(self, q: ArrayLike, qd: ArrayLike, force: ArrayLike, target: ToolTarget) -> TorqueCommand:
        """Solve one tick of the QP.

        Args:
            q: (n,) measured joint positions [rad].
            qd: (n,) measured joint velocities [rad/s].
            force: (3,) measured contact force on the tool, world frame [N].
            target: the tool reference of this tick.

        Returns:
            The torques to apply, with the planned accelerations and force.

        Raises:
            ControlInputError: an input of the wrong shape or not finite; no command is returned.
            InfeasibleQPError: OSQP found no solution; it carries the tick and the configuration.
        """
        start = time.perf_counter()
        n, cfg = self.n, self.config
        q = _as_vector(q, n, "q [rad]")
        qd = _as_vector(qd, n, "qd [rad/s]")
        f_meas = _as_vector(force, 3, "measured force [N]")
        p_ref = _as_vector(target.position, 3, "target position [m]")
        v_ref = _as_vector(target.velocity, 3, "target velocity [m/s]")
        a_ref = _as_vector(target.acceleration, 3, "target acceleration [m/s^2]")
        # one finiteness check for all six (the message names the culprit only on failure)
        if not np.isfinite(np.concatenate((q, qd, f_meas, p_ref, v_ref, a_ref))).all():
            for value, name in ((q, "q"), (qd, "qd"), (f_meas, "force"), (p_ref, "target position")):
                check_vector(value, len(value), name)
            check_vector(v_ref, 3, "target velocity")
            check_vector(a_ref, 3, "target acceleration")
        tick = self.tick
        self.tick += 1

        model, data, fid = self._model, self._data, self._frame
        pin.computeAllTerms(model, data, q, qd)
        pin.forwardKinematics(model, data, q, qd, self._zero)
        oMf = pin.updateFramePlacement(model, data, fid)
        J6 = pin.getFrameJacobian(model, data, fid, _LWA)
        drift = pin.getFrameClassicalAcceleration(model, data, fid, _LWA).vector  # (linear, angular)
        J = J6[:3]
        p, z_tool = oMf.translation, oMf.rotation[:, 2]
        vel = J6[:5] @ qd  # tool linear velocity (3,) and angular velocity about x, y (2,)
        dt = cfg.dt
        fn_meas = float(f_meas[2])
        in_contact = fn_meas > cfg.contact_threshold

        # --- constraints -----------------------------------------------------------
        A, lo, up = self._A, self._l, self._u
        A[:n, :n] = data.M
        A[:n, 2 * n :] = -J.T
        np.negative(data.nle, out=lo[:n])
        up[:n] = lo[:n]
        A[n, :n] = J[2]
        rb = self._r_box
        q1 = q + dt * qd
        qT = q + self._T * qd
        box_lo, box_hi = lo[rb], up[rb]
        # the next tick and the preview inside the limits tightened by the margin, room for
        # the one-tick error of the contact model (the real limits then hold even when the
        # reference pulls a joint onto its bound for seconds). A bound the state already
        # passes becomes "no further" (max(bound, q)), so the QP stays feasible after a
        # disturbance and the posture task brings the joint back.
        lower, upper = self._lower_m, self._upper_m
        np.maximum(
            (np.minimum(lower, q) - q1) * self._inv_dt2,
            (np.minimum(self._lower_m, q) - qT) * self._inv_T2,
            out=box_lo,
        )
        np.maximum(box_lo, (-self._vmax - qd) * self._inv_dt, out=box_lo)
        np.minimum(
            (np.maximum(upper, q) - q1) * self._inv_dt2,
            (np.maximum(self._upper_m, q) - qT) * self._inv_T2,
            out=box_hi,
        )
        np.minimum(box_hi, (self._vmax - qd) * self._inv_dt, out=box_hi)
        if self._m_sh:
            Aq = self._A_sh @ q
            up[self._r_sh1] = np.maximum(self._b_sh_m, Aq) - self._A_sh @ q1
            up[self._r_sh2] = np.maximum(self._b_sh_m, Aq) - self._A_sh @ qT
        r_fn, r_c = self._r_fn, n
        if in_contact:
            lo[r_c] = up[r_c] = (fn_meas - cfg.contact_stiffness * dt * vel[2]) / self._c_contact - drift[2]
            lo[r_fn] = min(self._band_lo, fn_meas)
            up[r_fn] = max(self._band_hi, fn_meas - self._force_step)
        else:
            lo[r_c], up[r_c] = -OSQP_INF, OSQP_INF
            lo[r_fn] = up[r_fn] = 0.0

        # --- costs: sum of w ||rows x - target||^2 ------------------------------------
        kp, kd = cfg.kp_position, cfg.kd_position
        bt = self._bt
        # in the plane: a_ref + kp e + kd (v_ref - v) written as a_ref + kd (v_goal - v) with
        # v_goal = v_ref + kp / kd e, both capped; z is set below
        gx = float(v_ref[0]) + self._kp_kd * float(p_ref[0] - p[0])
        gy = float(v_ref[1]) + self._kp_kd * float(p_ref[1] - p[1])
        speed = math.hypot(gx, gy)
        if speed > self._speed_cap:
            gx, gy = gx * self._speed_cap / speed, gy * self._speed_cap / speed
        ax = float(a_ref[0]) + kd * (gx - float(vel[0]))
        ay = float(a_ref[1]) + kd * (gy - float(vel[1]))
        accel = math.hypot(ax, ay)
        if accel > self._accel_cap:
            ax, ay = ax * self._accel_cap / accel, ay * self._accel_cap / accel
        bt[0], bt[1] = ax, ay
        if in_contact:
            bt[2] = 0.0
            w_z = 0.0
        else:
            # toward the depth that gives the desired force, at most at the approach speed
            z_goal = p_ref[2] - self._f_target / cfg.contact_stiffness
            speed = cfg.approach_speed
            v_goal = min(max(kp / kd * (z_goal - p[2]), -speed), speed)
            bt[2] = kd * (v_goal - vel[2])
            w_z = self._sqrt_wp
        # palm-down: e = z_tool x (0, 0, -1) = (-z_tool_y, z_tool_x, 0); yaw is free
        bt[3] = -cfg.kp_orientation * z_tool[1] - cfg.kd_orientation * vel[3]
        bt[4] = cfg.kp_orientation * z_tool[0] - cfg.kd_orientation * vel[4]
        bt -= drift[:5]
        sw = self._sw
        sw[2] = w_z
        bt *= sw
        Jt = J6[:5] * sw[:, None]
        P, lin = self._P, self._lin
        Hq = P[:n, :n]
        np.matmul(Jt.T, Jt, out=Hq)
        Hq.flat[:: n + 1] += self._w_diag
        wq = cfg.weight_posture
        lin[:n] = Jt.T @ bt
        lin[:n] += wq * (cfg.kp_posture * (self.posture - q) - cfg.kd_posture * qd)
        np.negative(lin[:n], out=lin[:n])
        # force: wf (f_n - f_goal)^2 + wt ||f_t - r f_n||^2 + reg ||f||^2
        wf, wt, i0 = cfg.weight_force, cfg.weight_friction, 2 * n
        if in_contact:
            step = self._force_gain * (self._f_target - fn_meas)
            f_goal = fn_meas + min(max(step, -self._force_step), self._force_step)
            mu = cfg.friction
            rx = min(max(float(f_meas[0]) / fn_meas, -mu), mu)
            ry = min(max(float(f_meas[1]) / fn_meas, -mu), mu)
        else:
            f_goal = rx = ry = 0.0
        P[i0, i0 + 2] = -wt * rx
        P[i0 + 1, i0 + 2] = -wt * ry
        P[i0 + 2, i0 + 2] = wf + wt * (rx * rx + ry * ry) + cfg.regularization
        lin[i0 + 2] = -wf * f_goal

        # the solvers work on z = x / s (see _scale); the constraint rows are those of x
        Ps = np.multiply(P, self._ss, out=self._P_scaled)
        As = np.multiply(A, self._scale, out=self._A_scaled)
        lin_s = lin * self._scale
        up = np.maximum(up, lo)
        z, iterations, solver_name = None, 0, cfg.solver
        osqp_status = "not used"
        if cfg.solver == "osqp":
            solved, iterations, osqp_status, x_osqp = self._solve_osqp(
                Ps.ravel()[self._P_idx], lin_s, As.ravel()[self._A_idx], lo, up
            )
            if solved and x_osqp is not None and np.isfinite(x_osqp).all():
                z = x_osqp
        if z is None and (cfg.solver == "daqp" or cfg.daqp_fallback):
            # OSQP's ADMM crawls when many torque bounds are active at once (a reference
            # jump, an unexpected force); DAQP's dual active-set method solves the same
            # QP exactly in a few iterations. OSQP is then warm-started from its answer.
            z, daqp_iterations, daqp_status = self._solve_daqp(Ps, lin_s, As, lo, up)
            iterations += daqp_iterations
            solver_name = "daqp"
            if z is not None and cfg.solver == "osqp":
                self._solver.warm_start(x=z)
            osqp_status = f"{osqp_status}; DAQP: {daqp_status}"
        if z is None:
            raise InfeasibleQPError(
                f"{self.robot.name}: the torque QP has no solution at tick {tick} "
                f"(OSQP: {osqp_status}). Stop the motion at the last configuration; "
                "check the force band against the effort limits and the state against the joint limits.",
                tick=tick,
                status=osqp_status,
                q_safe=q.copy(),
            )
        x = z * self._scale
        tau = np.minimum(np.maximum(x[n : 2 * n], -self._effort), self._effort)
        return TorqueCommand(
            tau,
            x[:n].copy(),
            x[2 * n :].copy(),
            in_contact,
            tick,
            iterations,
            solver_name,
            time.perf_counter() - start,
        )

    def _solve_daqp(
        self, P: FloatArray, lin: FloatArray, A: FloatArray, lo: FloatArray, up: FloatArray
    ) -> tuple[FloatArray | None, int, str]:
        """The same (scaled) QP with DAQP, dense: (z or None, iterations, status text)."""
        H = np.triu(P) + np.triu(P, 1).T  # P holds the upper triangle (and the full qdd block)
        sense = np.where(lo == up, _DAQP_EQUALITY, 0).astype(np.int32)
        z, _, exitflag, info = daqp.solve(
            H,
            lin,
            A,
            np.minimum(up, OSQP_INF),
            np.maximum(lo, -OSQP_INF),
            sense,
            iter_limit=self.config.max_iterations,
        )
        iterations = int(info["iterations"])
        if exitflag != 1 or not np.isfinite(z).all():
            return None, iterations, f"exit flag {exitflag}"
        return np.asarray(z, dtype=float), iterations, "solved"

    def equality_residual(self, q: ArrayLike, qd: ArrayLike, command: TorqueCommand) -> FloatArray:
        """(n,) residual M qdd + h - tau - J^T f of a command at (q, qd) [N m].

        It is zero up to the solver tolerance (and the clipping of tau into the limits).
        """
        q = check_vector(q, self.n, "q [rad]")
        qd = check_vector(qd, self.n, "qd [rad/s]")
        data = self._data
        M = pin.crba(self._model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(self._model, data, q, qd)
        J = pin.computeFrameJacobian(self._model, data, q, self._frame, _LWA)[:3]
        return np.asarray(M @ command.qdd + h - command.tau - J.T @ command.force)
