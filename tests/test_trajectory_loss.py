"""The paper-1 loss, eq. 7, and the coverage term beside it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tableclean.errors import LearningInputError
from tableclean.learning import (
    GAMMA_PAPER,
    GmmParameterisation,
    coverage_loss,
    gaussian_mixture_regression,
    trajectory_loss,
)
from tableclean.learning.planner_evaluation import uncovered


def random_batch(seed: int, b: int = 3, n: int = 7) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    target = torch.randn(b, n, 2, generator=gen, dtype=torch.float64)
    means = torch.randn(b, n, 2, generator=gen, dtype=torch.float64)
    a = torch.randn(b, n, 2, 2, generator=gen, dtype=torch.float64)
    return target, means, a @ a.transpose(-1, -2) + 0.1 * torch.eye(2, dtype=torch.float64)


def test_loss_matches_eq7_written_out_with_an_inverse() -> None:
    target, means, covs = random_batch(0)
    loss = trajectory_loss(target, means, covs)
    e, sigma = (target - means).numpy(), covs.numpy()
    expected_first = np.einsum("bni,bnij,bnj->b", e, np.linalg.inv(sigma), e)
    expected_second = (sigma**2).sum(axis=(-1, -2)).mean(-1)
    np.testing.assert_allclose(loss.mahalanobis.numpy(), expected_first, rtol=1e-12)
    np.testing.assert_allclose(loss.covariance_penalty.numpy(), expected_second, rtol=1e-12)
    np.testing.assert_allclose(loss.total.numpy(), expected_first + GAMMA_PAPER * expected_second, rtol=1e-12)


def test_penalty_is_the_squared_frobenius_norm_and_grows_with_anticorrelated_spread() -> None:
    target = torch.zeros(1, 1, 2, dtype=torch.float64)
    penalties = []
    for a in (1.0, 2.0):
        cov = torch.tensor([[[[a, -a], [-a, a]]]], dtype=torch.float64) + 1e-3 * torch.eye(
            2, dtype=torch.float64
        )
        penalties.append(float(trajectory_loss(target, target, cov, gamma=1.0).covariance_penalty[0]))
    # (sum_ij Sigma_ij)^2 would stay at (0.002)^2; the Frobenius norm grows like 4 a^2
    assert penalties[1] > 3.9 * penalties[0] > 3.9


def test_gamma_weights_only_the_penalty() -> None:
    target, means, covs = random_batch(1)
    zero = trajectory_loss(target, means, covs, gamma=0.0)
    ten = trajectory_loss(target, means, covs, gamma=10.0)
    torch.testing.assert_close(zero.total, zero.mahalanobis)
    torch.testing.assert_close(ten.total - zero.total, 10.0 * zero.covariance_penalty)


def test_loss_gradients_match_finite_differences_wrt_the_45_outputs() -> None:
    param = GmmParameterisation()
    gen = torch.Generator().manual_seed(2)
    outputs = (0.5 * torch.randn(2, 45, generator=gen, dtype=torch.float64)).requires_grad_()
    times = torch.linspace(-1.0, 1.0, 8, dtype=torch.float64)
    target = torch.randn(2, 8, 2, generator=gen, dtype=torch.float64)

    def loss_of(out: torch.Tensor) -> torch.Tensor:
        gmm = param.to_gmm(out)
        gmr = gaussian_mixture_regression(gmm.means, gmm.scale_tril, times)
        return trajectory_loss(target, gmr.means, gmr.covariances).total

    assert torch.autograd.gradcheck(loss_of, (outputs,), eps=1e-6, atol=1e-5, rtol=1e-4)


def loss_gradient(outputs: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The gradient of the mean paper-1 loss wrt the network outputs; asserts the loss is finite."""
    raw = outputs.clone().requires_grad_()
    gmm = GmmParameterisation().to_gmm(raw)
    times = torch.linspace(0.0, 1.0, target.shape[1], dtype=raw.dtype)
    gmr = gaussian_mixture_regression(gmm.means, gmm.scale_tril, times)
    loss = trajectory_loss(target, gmr.means, gmr.covariances).total.mean()
    assert bool(torch.isfinite(loss))
    loss.backward()
    assert raw.grad is not None
    return raw.grad


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float32, (4, 45), elements=st.floats(-100.0, 100.0, width=32)),
    arrays(np.float32, (4, 20, 2), elements=st.floats(-1.0, 1.0, width=32)),
)
@example(np.full((4, 45), -27.0, np.float32), np.zeros((4, 20, 2), np.float32))
@example(np.full((4, 45), -100.0, np.float32), np.zeros((4, 20, 2), np.float32))
def test_extreme_float32_outputs_give_a_finite_loss_and_no_nan_gradient(
    outputs: np.ndarray, target: np.ndarray
) -> None:
    # |outputs| > 8 saturates the exp; at the far corner (all outputs near -100) the float32
    # gradient may overflow to +-inf, but it never turns into NaN
    grad = loss_gradient(torch.as_tensor(outputs), torch.as_tensor(target))
    assert not bool(torch.isnan(grad).any())


@settings(max_examples=30, deadline=None)
@given(
    arrays(np.float64, (4, 45), elements=st.floats(-100.0, 100.0)),
    arrays(np.float64, (4, 20, 2), elements=st.floats(-1.0, 1.0)),
)
@example(np.full((4, 45), -100.0), np.zeros((4, 20, 2)))
def test_extreme_float64_outputs_give_a_finite_loss_and_gradient(
    outputs: np.ndarray, target: np.ndarray
) -> None:
    grad = loss_gradient(torch.as_tensor(outputs), torch.as_tensor(target))
    assert bool(torch.isfinite(grad).all())


@settings(max_examples=30, deadline=None)
@given(arrays(np.float32, (4, 45), elements=st.floats(-10.0, 10.0, width=32)))
def test_moderate_float32_outputs_give_finite_gradients(outputs: np.ndarray) -> None:
    # +-10 already saturates the exp at both ends (log L_ii is clamped to [-8, 8])
    grad = loss_gradient(torch.as_tensor(outputs), torch.zeros(4, 20, 2))
    assert bool(torch.isfinite(grad).all())


def test_bad_input_raises_the_package_error() -> None:
    target, means, covs = random_batch(3)
    with pytest.raises(LearningInputError, match="shape"):
        trajectory_loss(target, means[:, :3], covs)
    with pytest.raises(LearningInputError, match="finite"):
        trajectory_loss(target * float("nan"), means, covs)
    with pytest.raises(LearningInputError, match="gamma"):
        trajectory_loss(target, means, covs, gamma=-1.0)
    with pytest.raises(LearningInputError, match="floating"):
        trajectory_loss(target.long(), means, covs)


def wipe_path(points: int = 200) -> torch.Tensor:
    """Three back-and-forth strokes 12 cm long, 3 cm apart [m], as (1, points, 2)."""
    t = torch.linspace(0.0, 1.0, points, dtype=torch.float64)
    x = -0.3 + 0.03 * torch.floor(torch.clamp(3.0 * t, max=2.999))
    y = 0.06 * torch.cos(3.0 * torch.pi * t)
    return torch.stack([x, y], dim=1)[None]


def test_coverage_is_the_mean_squared_distance_to_the_nearest_planned_point() -> None:
    target, means, _ = random_batch(4, b=2, n=9)
    means = means[:, :5]  # a plan may have another number of points than the demo
    got = coverage_loss(target, means, scale=0.5).numpy()
    d2 = ((target.numpy()[:, :, None, :] - means.numpy()[:, None, :, :]) ** 2).sum(-1)
    np.testing.assert_allclose(got, d2.min(axis=2).mean(axis=1) / 0.25, rtol=1e-12)
    # evaluate-planner's measure of the same, in m^2
    np.testing.assert_allclose(uncovered(means.numpy(), target.numpy()), 0.25 * got, rtol=1e-12)


def test_coverage_ignores_timing_and_penalises_a_shrunk_wipe() -> None:
    demo = wipe_path()
    reversed_in_time = demo.flip(1)
    longer = torch.cat([demo, demo[:, :50] + torch.tensor([0.0, 0.05], dtype=torch.float64)], dim=1)
    centre = demo.mean(dim=1, keepdim=True)
    shrunk = centre + 0.5 * (demo - centre)
    assert float(coverage_loss(demo, reversed_in_time)) == pytest.approx(0.0, abs=1e-20)
    assert float(coverage_loss(demo, longer)) == pytest.approx(0.0, abs=1e-20)
    # Sample by sample the reversed wipe is far off; eq. 7 with unit covariances says so.
    unit = torch.eye(2, dtype=torch.float64).expand(1, 200, 2, 2)
    assert float(trajectory_loss(demo, reversed_in_time, 1e-4 * unit, gamma=0.0).total) > 1e3
    # Half the wipe's size leaves its ends 1.5-3 cm from the plan: several (1 cm)^2 units.
    assert float(coverage_loss(demo, shrunk)) > 1.0
    assert float(coverage_loss(demo, shrunk)) > 10.0 * float(coverage_loss(demo, demo + 1e-3))


def test_coverage_gradient_pulls_the_nearest_planned_points_out_to_the_demo() -> None:
    demo = wipe_path()
    centre = demo.mean(dim=1, keepdim=True)
    shrunk = (centre + 0.5 * (demo - centre)).requires_grad_(True)
    coverage_loss(demo, shrunk).backward()
    assert shrunk.grad is not None and torch.isfinite(shrunk.grad).all()
    step = shrunk.detach() - 1e-6 * shrunk.grad
    assert float(coverage_loss(demo, step)) < float(coverage_loss(demo, shrunk.detach()))
    outward = ((shrunk.detach() - centre) * -shrunk.grad).sum(-1)  # descent direction along the radius
    assert float(outward.sum()) > 0.0


def test_coverage_bad_input_raises_the_package_error() -> None:
    target, means, _ = random_batch(5)
    with pytest.raises(LearningInputError, match="shape"):
        coverage_loss(target, means[:2])
    with pytest.raises(LearningInputError, match="shape"):
        coverage_loss(target, means[..., :1])
    with pytest.raises(LearningInputError, match="finite"):
        coverage_loss(target, means * float("nan"))
    with pytest.raises(LearningInputError, match="scale"):
        coverage_loss(target, means, scale=0.0)
    with pytest.raises(LearningInputError, match="floating"):
        coverage_loss(target.long(), means)
