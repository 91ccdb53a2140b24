r"""Dynamic movement primitives (DMPs), paper 2, eqs. 1-2, in numpy and batched torch.

One DMP per degree of freedom (DoF); all DoFs share the clock s. With tau the
duration of the movement [s], x the position and v = tau dx/dt:

    tau ds/dt = -alpha_s s                                             (1)
    tau dv/dt = k (g - x) - d v - k (g - x0) s + s k F(s)
    tau dx/dt = v                                                      (2)

with d = 2 sqrt(k) (critical damping) and the forcing term

    F(s) = sum_i psi_i(s) w_i / sum_i psi_i(s),  psi_i(s) = exp(-h_i (s - c_i)^2).

F has the unit of x (metres for a position): it is multiplied by k s, not
by (g - x0). This is the form of Pastor et al. (2009) that paper 2 uses,
and it is what keeps the case start ~ goal well posed (see :class:`Dmp`).

Integration. For a given sequence of forcing samples, eq. 2 is a linear
time-invariant system in z = (x, v) driven by the input
u(t) = k g - k (g - x0) s(t) + s(t) k F(s(t)). The rollout integrates it
exactly for u linear between samples (a first-order hold):

    z_{n+1} = Phi z_n + gamma_0 u_n + gamma_1 u_{n+1},

with Phi, gamma_0, gamma_1 from one 4 x 4 matrix exponential (Van Loan's
method). There is no step-size restriction and no sub-stepping; the only
error is the linear interpolation of u between samples, O(dt^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Generic, NamedTuple, TypeVar

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from tableclean.errors import LearningInputError, NotFittedError
from tableclean.learning.input_checks import (
    check_finite,
    check_float_array,
    check_floating_tensor,
    check_positive,
    check_positive_int,
    check_shape,
)

ArrayT = TypeVar("ArrayT", torch.Tensor, NDArray[np.float64])


@dataclass(frozen=True)
class DmpConfig:
    """Constants of the DMP; k, s_end and overlap are ``movement_primitives``' defaults.

    Attributes:
        n_basis: Gaussian basis functions per DoF. Default 20: enough for a
            table-cleaning stroke with a few turns.
        stiffness: k of eq. 2 [-]; the spring constant in time is k / tau^2
            [1/s^2]. Default 156.25 = 25 x 6.25, movement_primitives' alpha_y beta_y.
        s_end: the clock value at t = tau, which sets alpha_s = -ln(s_end).
            Default 0.01: F acts until the end, and k (g - x0) s has decayed to 1 %.
        overlap: value of a basis function at the centre of its neighbour.
            Default 0.8, as movement_primitives.
        ridge: Tikhonov weight of the least-squares fit, relative to the
            largest diagonal entry of the normal matrix. Default 1e-10: it
            only keeps the fit defined when some bases see no samples.
    """

    n_basis: int = 20
    stiffness: float = 156.25
    s_end: float = 0.01
    overlap: float = 0.8
    ridge: float = 1e-10

    def __post_init__(self) -> None:
        check_positive_int("n_basis", self.n_basis, minimum=2)
        check_positive("stiffness", self.stiffness)
        if not 0.0 <= self.ridge < 1.0:
            raise LearningInputError(f"ridge must lie in [0, 1), got {self.ridge}")
        if not (0.0 < self.s_end < 1.0 and 0.0 < self.overlap < 1.0):
            raise LearningInputError(
                f"s_end and overlap must lie in (0, 1), got s_end={self.s_end}, overlap={self.overlap}"
            )

    @property
    def damping(self) -> float:
        """d = 2 sqrt(k), critical damping [-]."""
        return 2.0 * math.sqrt(self.stiffness)

    @property
    def alpha_s(self) -> float:
        """alpha_s of eq. 1, -ln(s_end)."""
        return -math.log(self.s_end)

    def centres(self) -> NDArray[np.float64]:
        """Basis centres c_i (n_basis,): the clock at equally spaced times over [0, tau]."""
        return np.exp(-self.alpha_s * np.linspace(0.0, 1.0, self.n_basis))

    def widths(self) -> NDArray[np.float64]:
        """Basis widths h_i (n_basis,): psi_i is ``overlap`` at the next centre; the last one copies."""
        gaps = np.diff(self.centres())
        widths = -math.log(self.overlap) / gaps**2
        return np.append(widths, widths[-1])


def clock(times: ArrayLike, tau: float, config: DmpConfig) -> NDArray[np.float64]:
    """The canonical system, eq. 1, solved: s(t) = exp(-alpha_s t / tau), shape of ``times`` [s]."""
    return np.exp(-config.alpha_s * np.asarray(times, dtype=np.float64) / tau)


def basis_activations(s: NDArray[np.float64], config: DmpConfig) -> NDArray[np.float64]:
    """Normalised basis psi_i(s) / sum_j psi_j(s), shape (..., n_basis) for s of shape (...)."""
    # log-space normalisation: far from every centre each psi underflows, their ratio does not
    log_psi = -config.widths() * (s[..., None] - config.centres()) ** 2
    log_psi -= log_psi.max(axis=-1, keepdims=True)
    psi = np.exp(log_psi)
    return psi / psi.sum(axis=-1, keepdims=True)


def basis_forcing(weights: torch.Tensor, s: torch.Tensor, config: DmpConfig) -> torch.Tensor:
    """F(s) of a batch of DMPs in torch, (B, N, D) [m].

    Args:
        weights: (B, D, n_basis) basis weights w [m].
        s: (B, N) or (N,) clock samples.
        config: the DMP constants (basis centres and widths).
    """
    check_floating_tensor("weights", weights)
    check_floating_tensor("s", s)
    check_shape("weights", weights, ("B", "D", config.n_basis))
    centres = torch.as_tensor(config.centres(), dtype=weights.dtype, device=weights.device)
    widths = torch.as_tensor(config.widths(), dtype=weights.dtype, device=weights.device)
    activations = torch.softmax(-widths * (s[..., None] - centres) ** 2, dim=-1)  # (B or 1, N, n_basis)
    return activations @ weights.transpose(1, 2)


class Discretisation(NamedTuple):
    """Exact first-order-hold step of eq. 2: z_{n+1} = phi z_n + gamma_0 u_n + gamma_1 u_{n+1}, z = (x, v).

    Attributes:
        phi: (2, 2) state transition.
        gamma_0: (2,) weight of the input at the start of the step.
        gamma_1: (2,) weight of the input at the end of the step.
    """

    phi: NDArray[np.float64]
    gamma_0: NDArray[np.float64]
    gamma_1: NDArray[np.float64]


def discretise(tau: float, dt: float, config: DmpConfig) -> Discretisation:
    """Phi, gamma_0, gamma_1 for a step dt [s] of the DMP of duration tau [s].

    Van Loan: the augmented state (x, v, u, du/dt) with du/dt constant over
    the step evolves by one 4 x 4 linear system, so a single matrix
    exponential gives the exact step for an input u that is linear in time.
    """
    k, d = config.stiffness, config.damping
    system = np.zeros((4, 4))
    system[0, 1] = 1.0 / tau  # tau dx/dt = v
    system[1, :3] = [-k / tau, -d / tau, 1.0 / tau]  # tau dv/dt = -k x - d v + u
    system[2, 3] = 1.0  # du/dt = (u_{n+1} - u_n) / dt over the step
    step = expm(system * dt)
    gamma_slope = step[:2, 3] / dt
    return Discretisation(step[:2, :2], step[:2, 2] - gamma_slope, gamma_slope)


class DmpRollout(NamedTuple, Generic[ArrayT]):
    """A rolled-out DMP.

    Attributes:
        t: (N,) sample times [s], from 0.
        s: (N,) clock values, or (B, N) for a torch batch.
        x: (N, D) positions [m], or (B, N, D).
        v: (N, D) scaled velocities v = tau dx/dt [m], or (B, N, D).
    """

    t: ArrayT
    s: ArrayT
    x: ArrayT
    v: ArrayT


def _input_samples(forcing: ArrayT, s: ArrayT, x0: ArrayT, goal: ArrayT, stiffness: float) -> ArrayT:
    # u = k g - k (g - x0) s + s k F(s); broadcasting serves numpy (N, D) and torch (B, N, D) alike
    return stiffness * (
        goal[..., None, :] - (goal - x0)[..., None, :] * s[..., None] + s[..., None] * forcing
    )


def rollout(
    forcing: ArrayLike,
    x0: ArrayLike,
    goal: ArrayLike,
    tau: float,
    dt: float,
    config: DmpConfig | None = None,
    v0: ArrayLike | None = None,
) -> DmpRollout[NDArray[np.float64]]:
    """Roll out one DMP (all its DoFs) in numpy, driven by given forcing samples.

    The forcing samples are F(s_n) at the clock samples s_n = s(n dt); take
    them from a fitted :class:`Dmp`, from GMR (TP-DMP), or from a network
    (D-DMP), or add them up. The number of samples N sets the run time
    (N - 1) dt, which may differ from tau.

    Args:
        forcing: (N, D) forcing term F at each sample [m].
        x0: (D,) start position [m].
        goal: (D,) goal position [m].
        tau: duration of the movement [s], > 0.
        dt: sample period [s], > 0.
        config: DMP constants; default DmpConfig().
        v0: (D,) initial scaled velocity tau dx/dt [m]; default zero.

    Returns:
        DmpRollout with t, s (N,) and x, v (N, D).

    Raises:
        LearningInputError: on wrong shapes, non-finite values or non-positive tau, dt.
    """
    cfg = config or DmpConfig()
    f = check_float_array("forcing", forcing)
    sizes = check_shape("forcing", f, ("N", "D"))
    n_steps, n_dofs = sizes["N"], sizes["D"]
    start = check_float_array("x0", x0)
    end = check_float_array("goal", goal)
    check_shape("x0", start, (n_dofs,))
    check_shape("goal", end, (n_dofs,))
    vel = np.zeros(n_dofs) if v0 is None else check_float_array("v0", v0)
    check_shape("v0", vel, (n_dofs,))
    tau, dt = check_positive("tau", tau), check_positive("dt", dt)

    t = np.arange(n_steps, dtype=np.float64) * dt
    s = clock(t, tau, cfg)
    u = _input_samples(f, s, start, end, cfg.stiffness)
    step = discretise(tau, dt, cfg)
    drive = step.gamma_0[:, None, None] * u[:-1] + step.gamma_1[:, None, None] * u[1:]  # (2, N-1, D)
    x = np.empty((n_steps, n_dofs))
    v = np.empty((n_steps, n_dofs))
    x[0], v[0] = start, vel
    (p00, p01), (p10, p11) = step.phi
    for n in range(n_steps - 1):
        x[n + 1] = p00 * x[n] + p01 * v[n] + drive[0, n]
        v[n + 1] = p10 * x[n] + p11 * v[n] + drive[1, n]
    return DmpRollout(t, s, x, v)


def rollout_torch(
    forcing: torch.Tensor,
    x0: torch.Tensor,
    goal: torch.Tensor,
    tau: torch.Tensor | float,
    dt: float,
    config: DmpConfig | None = None,
) -> DmpRollout[torch.Tensor]:
    """Roll out a batch of B DMPs with D DoFs each in torch, in one pass over the N samples.

    Every step updates all B x D DoFs at once; the result is differentiable
    with respect to the forcing samples, the starts and the goals (not tau).
    Each DMP may have its own tau; the step matrices are computed once per
    distinct value.

    Args:
        forcing: (B, N, D) forcing term F at each clock sample [m], e.g. from
            :func:`basis_forcing` or a D-DMP network.
        x0: (B, D) start positions [m]; they start at rest.
        goal: (B, D) goal positions [m].
        tau: (B,) durations [s], or one float for all.
        dt: sample period [s], shared by the batch.
        config: DMP constants; default DmpConfig().

    Returns:
        DmpRollout with t (N,), s (B, N), x and v (B, N, D).

    Raises:
        LearningInputError: on wrong shapes or dtypes, non-finite values or non-positive tau, dt.
    """
    cfg = config or DmpConfig()
    for name, value in (("forcing", forcing), ("x0", x0), ("goal", goal)):
        check_floating_tensor(name, value)
        check_finite(name, value)
    sizes = check_shape("forcing", forcing, ("B", "N", "D"))
    batch, n_steps = sizes["B"], sizes["N"]
    check_shape("x0", x0, (batch, sizes["D"]))
    check_shape("goal", goal, (batch, sizes["D"]))
    dt = check_positive("dt", dt)
    taus = np.broadcast_to(np.asarray(tau.detach().cpu() if isinstance(tau, torch.Tensor) else tau), (batch,))
    if not np.all(np.isfinite(taus)) or np.any(taus <= 0):
        raise LearningInputError(f"tau must be finite and > 0 for every DMP, got {taus}")

    unique, index = np.unique(taus, return_inverse=True)
    steps = [discretise(float(value), dt, cfg) for value in unique]

    def tensor(value: NDArray[np.float64]) -> torch.Tensor:
        return torch.as_tensor(value, dtype=forcing.dtype, device=forcing.device)

    phi = tensor(np.stack([st.phi for st in steps])[index])  # (B, 2, 2)
    gamma_0 = tensor(np.stack([st.gamma_0 for st in steps])[index])  # (B, 2)
    gamma_1 = tensor(np.stack([st.gamma_1 for st in steps])[index])

    t_np = np.arange(n_steps, dtype=np.float64) * dt
    s = tensor(np.exp(-cfg.alpha_s * t_np[None] / taus[:, None]))  # (B, N)
    u = _input_samples(forcing, s, x0, goal, cfg.stiffness)  # (B, N, D)
    drive_x = gamma_0[:, 0, None, None] * u[:, :-1] + gamma_1[:, 0, None, None] * u[:, 1:]  # (B, N-1, D)
    drive_v = gamma_0[:, 1, None, None] * u[:, :-1] + gamma_1[:, 1, None, None] * u[:, 1:]
    p00, p01, p10, p11 = (phi[:, i, j, None] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))  # (B, 1)
    xs, vs = [x0], [torch.zeros_like(x0)]
    for n in range(n_steps - 1):
        x, v = xs[-1], vs[-1]
        xs.append(torch.addcmul(torch.addcmul(drive_x[:, n], p00, x), p01, v))
        vs.append(torch.addcmul(torch.addcmul(drive_v[:, n], p10, x), p11, v))
    return DmpRollout(tensor(t_np), s, torch.stack(xs, 1), torch.stack(vs, 1))


@dataclass
class Dmp:
    r"""A DMP learned from one demonstration, paper 2 II-A, for any number of DoFs.

    ``fit(t, x)`` computes, with v = tau dx/dt from the demonstration,

        F_tar(s) = (tau dv/dt - k (g - x) + d v + k (g - x0) s) / (s k)

    and the weights w that minimise paper 2's criterion
    J = sum_n (F_tar(s_n) - F(s_n))^2. F is linear in w, with the
    basis-weighted regressors psi_i(s) / sum_j psi_j(s), so this is one
    weighted linear least-squares problem, solved by its normal equations
    with a tiny ridge. (movement_primitives fits s k F instead, which
    weights the error by (s k)^2 and so trusts the end of the movement less.)

    A demonstration should end at rest, with zero velocity and
    acceleration: the DMP starts and ends at rest, so a demonstration that
    still accelerates at t = tau is followed until tau and then overshoots
    while the DMP settles on the goal.

    ``rollout`` reproduces the movement, for a new goal, start, duration tau
    (the path is the same, traversed tau'/tau times slower), or with an
    extra forcing term added per clock sample (how a D-DMP network drives it).

    Start ~ goal. Eq. 2 never divides by (g - x0) and never multiplies F by
    it: the term k (g - x0) s simply vanishes when the start meets the goal,
    and F still shapes the path, so a closed stroke (a wipe that returns to
    its start) is learned and reproduced like any other. This is the guard:
    the formulation of Ijspeert et al. (2002), where the forcing term is
    multiplied by (g - x0), loses the shape when g = x0, mirrors it when
    g - x0 changes sign, and a goal-ratio rescaling (g' - x0') / (g - x0)
    explodes for a demonstration with g ~ x0. Here a goal change moves the
    attractor and the forcing stays in metres, so nothing can blow up;
    ``tests/test_dmp.py`` checks that a start ~ goal rollout stays bounded.

    Compared with ``movement_primitives.dmp.DMP(smooth_scaling=True)``, which
    implements the same eq. 2 (with alpha_y = d, alpha_y beta_y = k, and its
    forcing term equal to s k F), these differences remain:

    - integration: exact first-order hold here; RK4 on the sample grid there;
    - derivatives of the demonstration: ``np.gradient`` with second-order
      edges here; first-order edges and a final velocity forced to zero there;
    - fit: least squares on F with a tiny relative ridge here; least
      squares on s k F, through the pseudo-inverse of the normal equations, there;
    - parameters: the basis models F here and s k F there, so its weights are k times ours.

    Attributes:
        config: the DMP constants.
        weights_: (D, n_basis) basis weights w [m], after fit.
        x0_: (D,) start of the demonstration [m].
        goal_: (D,) end of the demonstration [m].
        tau_: duration of the demonstration [s].
        dt_: mean sample period of the demonstration [s].
        n_samples_: N, the number of demonstration samples.
    """

    config: DmpConfig = field(default_factory=DmpConfig)
    weights_: NDArray[np.float64] | None = field(default=None, init=False)
    x0_: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0), init=False)
    goal_: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0), init=False)
    tau_: float = field(default=0.0, init=False)
    dt_: float = field(default=0.0, init=False)
    n_samples_: int = field(default=0, init=False)

    def fit(self, t: ArrayLike, x: ArrayLike) -> Dmp:
        """Learn the forcing term from one demonstration.

        Args:
            t: (N,) strictly increasing sample times [s], N >= 3.
            x: (N, D) demonstrated positions [m].

        Returns:
            self.

        Raises:
            LearningInputError: on wrong shapes, non-finite values or times that do not increase.
        """
        targets = forcing_targets(t, x, self.config)
        activations = basis_activations(targets.s, self.config)  # (N, n_basis)
        # J = sum_n (F_tar(s_n) - F(s_n))^2 is quadratic in w: solve the normal equations,
        # with a small ridge for bases that few samples reach
        normal = activations.T @ activations
        normal += self.config.ridge * np.max(np.diag(normal)) * np.eye(self.config.n_basis)
        self.weights_ = np.linalg.solve(normal, activations.T @ targets.forcing).T.astype(np.float64)
        self.x0_, self.goal_, self.tau_ = targets.x0, targets.goal, targets.tau
        times = np.asarray(t, dtype=float)
        self.n_samples_ = times.shape[0]
        self.dt_ = self.tau_ / (self.n_samples_ - 1)
        return self

    def forcing_term(self, s: ArrayLike) -> NDArray[np.float64]:
        """F(s) of the fitted DMP, (N, D) [m] for clock values s of shape (N,)."""
        weights = self._fitted()
        clock_values = check_float_array("s", s)
        check_shape("s", clock_values, ("N",))
        return basis_activations(clock_values, self.config) @ weights.T

    def rollout(
        self,
        n_steps: int | None = None,
        *,
        tau: float | None = None,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        external_forcing: ArrayLike | None = None,
    ) -> DmpRollout[NDArray[np.float64]]:
        """Reproduce the movement, optionally with a new tau, start, goal or added forcing.

        Args:
            n_steps: samples N of the rollout; default the demonstration's.
                The sample period is tau / (N_demo - 1), so a larger N runs
                past tau and lets the DMP settle.
            tau: duration [s]; default the demonstration's.
            x0: (D,) start [m]; default the demonstration's.
            goal: (D,) goal [m]; default the demonstration's.
            external_forcing: (N, D) forcing samples [m] added to the learned
                F at each clock sample; default none.

        Returns:
            DmpRollout with t, s (N,) and x, v (N, D).
        """
        weights = self._fitted()
        steps = self.n_samples_ if n_steps is None else check_positive_int("n_steps", n_steps, minimum=2)
        duration = self.tau_ if tau is None else check_positive("tau", tau)
        dt = self.dt_ * duration / self.tau_
        s = clock(np.arange(steps) * dt, duration, self.config)
        forcing = basis_activations(s, self.config) @ weights.T
        if external_forcing is not None:
            extra = check_float_array("external_forcing", external_forcing)
            check_shape("external_forcing", extra, (steps, weights.shape[0]))
            forcing = forcing + extra
        start = self.x0_ if x0 is None else x0
        end = self.goal_ if goal is None else goal
        return rollout(forcing, start, end, duration, dt, self.config)

    def _fitted(self) -> NDArray[np.float64]:
        if self.weights_ is None:
            raise NotFittedError("this Dmp has not been fitted; call fit(t, x) with a demonstration first")
        return self.weights_


class ForcingTargets(NamedTuple):
    """F_tar of one demonstration (paper 2, II-A).

    Attributes:
        s: (N,) clock at the samples.
        forcing: (N, D) F_tar(s) [m].
        x0: (D,) start [m].
        goal: (D,) goal, the last sample [m].
        tau: duration t[-1] - t[0] [s].
    """

    s: NDArray[np.float64]
    forcing: NDArray[np.float64]
    x0: NDArray[np.float64]
    goal: NDArray[np.float64]
    tau: float


def forcing_targets(t: ArrayLike, x: ArrayLike, config: DmpConfig) -> ForcingTargets:
    """F_tar(s) = (tau dv/dt - k (g - x) + d v + k (g - x0) s) / (s k) of a demonstration, v = tau dx/dt.

    The derivatives are central differences (``np.gradient``, second order
    at the edges too). s >= s_end > 0 on [0, tau], so the division is safe.

    Args:
        t: (N,) strictly increasing times [s], N >= 3.
        x: (N, D) positions [m].
        config: DMP constants.

    Returns:
        ForcingTargets.

    Raises:
        LearningInputError: on wrong shapes, non-finite values or times that do not increase.
    """
    times = check_float_array("t", t)
    n = check_shape("t", times, ("N",))["N"]
    pos = check_float_array("x", x)
    check_shape("x", pos, (n, "D"))
    if n < 3 or np.any(np.diff(times) <= 0):
        raise LearningInputError(
            f"t must be strictly increasing with at least 3 samples, got {n} samples; sort the demonstration"
        )
    times = times - times[0]
    tau = float(times[-1])
    k, d = config.stiffness, config.damping
    vel = tau * np.gradient(pos, times, axis=0, edge_order=2)
    tau_dv = tau * np.gradient(vel, times, axis=0, edge_order=2)
    s = clock(times, tau, config)[:, None]
    x0, goal = pos[0], pos[-1]
    forcing = (tau_dv - k * (goal - pos) + d * vel + k * (goal - x0) * s) / (s * k)
    return ForcingTargets(s[:, 0], forcing, x0, goal, tau)
