"""DMPs (paper 2, eqs. 1-2): reproduction, generalisation, and movement_primitives as a reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from movement_primitives.dmp import DMP

from tableclean.errors import LearningInputError, NotFittedError
from tableclean.learning import Dmp, DmpConfig, basis_forcing, clock, rollout, rollout_torch

N = 480
TAU = 2.0  # [s]


def cosine_demo() -> tuple[np.ndarray, np.ndarray]:
    """The movement_primitives test signal: (cos(pi p), -cos(pi p)) over p in [0, 1], at rest at both ends."""
    t = np.linspace(0.0, TAU, N)
    phase = np.pi * t / TAU
    return t, 0.2 * np.column_stack([np.cos(phase), -np.cos(phase), np.sin(phase) ** 2])


def smooth_stroke() -> tuple[np.ndarray, np.ndarray]:
    """A wipe with zero velocity and acceleration at both ends (minimum-jerk timing) [m]."""
    t = np.linspace(0.0, TAU, N)
    p = t / TAU
    sigma = 10 * p**3 - 15 * p**4 + 6 * p**5
    return t, np.column_stack([0.3 * sigma, 0.05 * np.sin(2 * np.pi * sigma), 0.02 * np.sin(np.pi * sigma)])


def test_fitting_a_cosine_reproduces_it() -> None:
    t, x = cosine_demo()
    dmp = Dmp().fit(t, x)
    path = dmp.rollout()
    assert path.x.shape == x.shape
    np.testing.assert_allclose(path.t, t, atol=1e-12)
    np.testing.assert_allclose(path.x, x, atol=1e-3)
    np.testing.assert_allclose(path.s[[0, -1]], [1.0, 0.01])


def test_rollout_solves_eqs_1_2_as_an_accurate_ode_solver_does() -> None:
    """The first-order-hold rollout against scipy's DOP853 at tight tolerances on eqs. 1-2
    with the continuous F(s); the rollout's only error is the hold's O(dt^2)."""
    from scipy.integrate import solve_ivp

    t, x = smooth_stroke()
    dmp = Dmp().fit(t, x)
    goal, x0 = x[-1] + np.array([0.05, -0.03, 0.02]), x[0]
    path = dmp.rollout(goal=goal)
    cfg = dmp.config
    k, d, alpha = cfg.stiffness, cfg.damping, cfg.alpha_s

    def dynamics(time: float, state: np.ndarray) -> np.ndarray:
        position, velocity = state[:3], state[3:]
        clock_value = np.exp(-alpha * time / TAU)
        forcing = dmp.forcing_term(np.array([clock_value]))[0]
        accel = (
            k * (goal - position) - d * velocity - k * (goal - x0) * clock_value + clock_value * k * forcing
        )
        return np.concatenate([velocity, accel]) / TAU

    reference = solve_ivp(
        dynamics, (0.0, TAU), np.concatenate([x0, np.zeros(3)]), "DOP853", t_eval=t, rtol=1e-11, atol=1e-13
    )
    assert reference.success
    error = np.abs(path.x - reference.y[:3].T).max()
    assert error < 1e-5  # measured 2.1e-6 m (dt = 4.2 ms), on a 0.35 m movement
    np.testing.assert_allclose(path.v, reference.y[3:].T, rtol=0, atol=2e-4)  # measured 3.4e-5 of 0.62


def test_a_new_goal_is_reached() -> None:
    t, x = smooth_stroke()
    dmp = Dmp().fit(t, x)
    goal = x[-1] + np.array([0.1, -0.05, 0.08])
    # the approach is asymptotic: at 1.5 tau the clock is at 0.001 and the spring has settled
    path = dmp.rollout(n_steps=N * 3 // 2, goal=goal)
    np.testing.assert_allclose(path.x[-1], goal, atol=1e-3)
    np.testing.assert_allclose(path.x[0], x[0])


def test_doubling_tau_doubles_the_duration_on_the_same_path() -> None:
    t, x = smooth_stroke()
    dmp = Dmp().fit(t, x)
    fast, slow = dmp.rollout(), dmp.rollout(tau=2 * TAU)
    assert slow.t[-1] == pytest.approx(2 * fast.t[-1])
    # exactly: the integration steps with the phase, so the path's samples are the same
    np.testing.assert_allclose(slow.x, fast.x, rtol=0, atol=1e-12)
    # the same path at half the speed: v = tau dx/dt is unchanged, dx/dt halves
    np.testing.assert_allclose(slow.v, fast.v, rtol=0, atol=1e-12)


def test_a_new_start_is_left_and_the_goal_still_reached() -> None:
    t, x = smooth_stroke()
    dmp = Dmp().fit(t, x)
    start = x[0] + np.array([-0.05, 0.03, 0.0])
    path = dmp.rollout(n_steps=N * 3 // 2, x0=start)
    np.testing.assert_allclose(path.x[0], start)
    np.testing.assert_allclose(path.x[-1], x[-1], atol=1e-3)


def test_start_near_goal_stays_bounded_and_keeps_the_shape() -> None:
    # a closed wipe: out and back to where it started, so g - x0 = 0
    t = np.linspace(0.0, TAU, N)
    p = t / TAU
    sigma = 10 * p**3 - 15 * p**4 + 6 * p**5
    loop = np.column_stack([0.1 * np.sin(np.pi * sigma) ** 2, 0.05 * np.sin(2 * np.pi * sigma)])
    dmp = Dmp().fit(t, loop)
    np.testing.assert_allclose(dmp.rollout().x, loop, atol=1e-3)
    amplitude = np.abs(loop).max()
    for goal_shift in (1e-9, -1e-6, 1e-3):
        path = dmp.rollout(n_steps=2 * N, goal=loop[0] + goal_shift)
        assert np.isfinite(path.x).all()
        assert np.abs(path.x).max() < 1.05 * amplitude + abs(goal_shift)
        np.testing.assert_allclose(path.x[:N], loop, atol=2e-3)


def test_paths_agree_with_movement_primitives() -> None:
    """NRMS under 2 % against ``movement_primitives.dmp.DMP(smooth_scaling=True)``.

    That class integrates the same eq. 2 (alpha_y = d, alpha_y beta_y = k) with the same
    clock (s_end = 0.01) and basis (centres at equal times, overlap 0.8). Remaining
    differences: RK4 there, exact first-order hold here; first-order edge derivatives
    and a zeroed final velocity there, second-order edges here; pinv normal equations
    there, least squares with a 1e-10 relative ridge here. They give well under 1 %.
    """
    t, x = cosine_demo()
    ours = Dmp(DmpConfig(n_basis=10)).fit(t, x).rollout()
    reference = DMP(n_dims=3, execution_time=TAU, dt=TAU / (N - 1), n_weights_per_dim=10, smooth_scaling=True)
    reference.imitate(t, x)
    _, ref_x = reference.open_loop()
    ref_x = ref_x[:N]
    nrms = np.sqrt(np.mean((ours.x - ref_x) ** 2, axis=0)) / np.ptp(x, axis=0)
    assert nrms.max() < 0.02
    # and with a new goal, where both use the same k (g - x0) s term
    goal = x[-1] + 0.1
    reference.configure(goal_y=goal)
    _, ref_new = reference.open_loop()
    ours_new = Dmp(DmpConfig(n_basis=10)).fit(t, x).rollout(goal=goal).x
    assert (np.sqrt(np.mean((ours_new - ref_new[:N]) ** 2, axis=0)) / np.ptp(ref_new, axis=0)).max() < 0.02


def test_external_forcing_drives_the_dmp_like_learned_forcing() -> None:
    t, x = smooth_stroke()
    dmp = Dmp().fit(t, x)
    learned = dmp.rollout()
    forcing = dmp.forcing_term(learned.s)
    # an unlearned DMP driven by per-step forcing samples, as the D-DMP network does
    driven = rollout(forcing, x[0], x[-1], TAU, TAU / (N - 1))
    np.testing.assert_allclose(driven.x, learned.x, atol=1e-12)
    np.testing.assert_array_equal(dmp.rollout(external_forcing=np.zeros_like(x)).x, learned.x)
    pushed = dmp.rollout(external_forcing=np.full_like(x, 0.01))
    assert np.all(pushed.x[N // 2] > learned.x[N // 2])


def test_torch_batch_matches_numpy_rollouts_with_own_tau_start_and_goal() -> None:
    cfg = DmpConfig()
    gen = torch.Generator().manual_seed(0)
    batch, dofs, n = 5, 3, 120
    weights = 0.1 * torch.randn(batch, dofs, cfg.n_basis, generator=gen, dtype=torch.float64)
    x0 = torch.randn(batch, dofs, generator=gen, dtype=torch.float64)
    goal = torch.randn(batch, dofs, generator=gen, dtype=torch.float64)
    taus = np.array([1.0, 2.0, 1.0, 0.5, 3.0])
    dt = 0.01
    s = torch.as_tensor(np.stack([clock(np.arange(n) * dt, tau, cfg) for tau in taus]))
    forcing = basis_forcing(weights, s, cfg)
    out = rollout_torch(forcing, x0, goal, torch.as_tensor(taus), dt, cfg)
    assert out.x.shape == (batch, n, dofs) and out.s.shape == (batch, n)
    for b, tau in enumerate(taus):
        ref = rollout(forcing[b].numpy(), x0[b].numpy(), goal[b].numpy(), float(tau), dt, cfg)
        np.testing.assert_allclose(out.x[b].numpy(), ref.x, atol=1e-12)
        np.testing.assert_allclose(out.v[b].numpy(), ref.v, atol=1e-12)
    meta = torch.device("meta")  # stands in for CUDA: a CPU tensor mixed in raises on both
    assert basis_forcing(weights.to(meta), s.to(meta), cfg).device == meta


def test_torch_rollout_is_differentiable_in_the_forcing() -> None:
    gen = torch.Generator().manual_seed(1)
    forcing = torch.randn(2, 12, 2, generator=gen, dtype=torch.float64, requires_grad=True)
    x0 = torch.zeros(2, 2, dtype=torch.float64)
    goal = torch.ones(2, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda f, g: rollout_torch(f, x0, g, 1.0, 0.05).x, (forcing, goal))


def test_bad_input_raises_the_package_error() -> None:
    t, x = smooth_stroke()
    with pytest.raises(NotFittedError, match="fit"):
        Dmp().rollout()
    with pytest.raises(LearningInputError, match="increasing"):
        Dmp().fit(t[::-1], x)
    with pytest.raises(LearningInputError, match="shape"):
        Dmp().fit(t, x[:-1])
    with pytest.raises(LearningInputError, match="finite"):
        Dmp().fit(t, np.where(x > 0.2, np.nan, x))
    dmp = Dmp().fit(t, x)
    with pytest.raises(LearningInputError, match="tau"):
        dmp.rollout(tau=0.0)
    with pytest.raises(LearningInputError, match="shape"):
        dmp.rollout(goal=np.zeros(2))
    with pytest.raises(LearningInputError, match="external_forcing"):
        dmp.rollout(external_forcing=np.zeros((N - 1, 3)))
    with pytest.raises(LearningInputError, match="n_basis"):
        DmpConfig(n_basis=1)
    forcing = torch.zeros(2, 10, 3)
    with pytest.raises(LearningInputError, match="shape"):
        rollout_torch(forcing, torch.zeros(2, 2), torch.zeros(2, 3), 1.0, 0.1)
    with pytest.raises(LearningInputError, match="tau"):
        rollout_torch(forcing, torch.zeros(2, 3), torch.zeros(2, 3), torch.tensor([1.0, -1.0]), 0.1)
    with pytest.raises(LearningInputError, match="floating"):
        rollout_torch(forcing.long(), torch.zeros(2, 3), torch.zeros(2, 3), 1.0, 0.1)
