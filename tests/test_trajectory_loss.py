"""The paper-1 loss, eq. 7."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tableclean.errors import LearningInputError
from tableclean.learning import GAMMA_PAPER, GmmParameterisation, gaussian_mixture_regression, trajectory_loss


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
