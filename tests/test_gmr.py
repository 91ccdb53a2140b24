"""Gaussian mixture regression, torch and numpy, against the gmr library."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gmr import GMM
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tableclean.errors import CovarianceError, LearningInputError
from tableclean.learning import (
    GmmParameterisation,
    gaussian_mixture_regression,
    gaussian_mixture_regression_numpy,
)


def random_gmm(rng: np.random.Generator, k: int = 5, d: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A well-conditioned random GMM: eigenvalues of each covariance in [0.3, ~3]."""
    means = rng.normal(size=(k, d))
    a = rng.normal(size=(k, d, d)) / np.sqrt(d)
    priors = rng.uniform(0.2, 1.0, size=k)
    return means, a @ a.transpose(0, 2, 1) + 0.3 * np.eye(d), priors / priors.sum()


def reference(
    means: np.ndarray, covs: np.ndarray, priors: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, ...]:
    gmm = GMM(len(priors), priors=priors, means=means, covariances=covs, random_state=0)
    n_in = x.shape[1]
    mvns = [gmm.condition(list(range(n_in)), xi).to_mvn() for xi in x]
    return np.array([m.mean for m in mvns]), np.array([m.covariance for m in mvns])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_gmr_matches_reference_library(seed: int) -> None:
    rng = np.random.default_rng(seed)
    means, covs, priors = random_gmm(rng)
    times = np.linspace(-2.5, 2.5, 9)
    ref_mean, ref_cov = reference(means, covs, priors, times[:, None])

    ours = gaussian_mixture_regression_numpy(means, covs, times, priors)
    np.testing.assert_allclose(ours.means, ref_mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.covariances, ref_cov, rtol=0, atol=1e-10)

    chol = torch.linalg.cholesky(torch.as_tensor(covs))[None]
    batched = gaussian_mixture_regression(
        torch.as_tensor(means)[None], chol, torch.as_tensor(times), torch.as_tensor(priors)
    )
    np.testing.assert_allclose(batched.means[0].numpy(), ref_mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(batched.covariances[0].numpy(), ref_cov, rtol=0, atol=1e-10)


def test_uniform_priors_are_the_default_and_match_reference() -> None:
    means, covs, _ = random_gmm(np.random.default_rng(4))
    uniform = np.full(5, 0.2)
    times = np.linspace(-1.0, 1.0, 5)
    ref_mean, ref_cov = reference(means, covs, uniform, times[:, None])
    ours = gaussian_mixture_regression_numpy(means, covs, times)
    np.testing.assert_allclose(ours.means, ref_mean, atol=1e-10)
    np.testing.assert_allclose(ours.covariances, ref_cov, atol=1e-10)


def test_several_inputs_per_gmm_match_reference_library() -> None:
    rng = np.random.default_rng(5)
    means, covs, priors = random_gmm(rng, k=4, d=5)
    x = rng.normal(size=(6, 2))
    ref_mean, ref_cov = reference(means, covs, priors, x)
    ours = gaussian_mixture_regression_numpy(means, covs, x, priors)
    np.testing.assert_allclose(ours.means, ref_mean, atol=1e-10)
    np.testing.assert_allclose(ours.covariances, ref_cov, atol=1e-10)
    chol = torch.linalg.cholesky(torch.as_tensor(covs))
    batched = gaussian_mixture_regression(
        torch.as_tensor(means)[None].repeat(2, 1, 1),
        chol[None].repeat(2, 1, 1, 1),
        torch.as_tensor(np.stack([x, x[::-1]])),
        torch.as_tensor(priors),
    )
    np.testing.assert_allclose(batched.means[0].numpy(), ref_mean, atol=1e-10)
    np.testing.assert_allclose(batched.means[1].numpy(), ref_mean[::-1], atol=1e-10)
    np.testing.assert_allclose(batched.covariances[1].numpy(), ref_cov[::-1], atol=1e-10)


def test_batch_members_are_independent() -> None:
    rng = np.random.default_rng(6)
    gmms = [random_gmm(rng) for _ in range(3)]
    means = torch.as_tensor(np.stack([g[0] for g in gmms]))
    chol = torch.linalg.cholesky(torch.as_tensor(np.stack([g[1] for g in gmms])))
    times = torch.linspace(-1, 1, 11, dtype=torch.float64)
    batched = gaussian_mixture_regression(means, chol, times)
    for b, (mu, cov, _) in enumerate(gmms):
        single = gaussian_mixture_regression_numpy(mu, cov, times.numpy())
        np.testing.assert_allclose(batched.means[b].numpy(), single.means, atol=1e-12)
        np.testing.assert_allclose(batched.covariances[b].numpy(), single.covariances, atol=1e-12)


def test_gmr_gradients_match_finite_differences_wrt_the_45_outputs() -> None:
    param = GmmParameterisation()
    gen = torch.Generator().manual_seed(0)
    outputs = (0.5 * torch.randn(2, 45, generator=gen, dtype=torch.float64)).requires_grad_()
    times = torch.linspace(-1.0, 1.0, 6, dtype=torch.float64)

    def mean_and_cov(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        gmm = param.to_gmm(out)
        result = gaussian_mixture_regression(gmm.means, gmm.scale_tril, times)
        return result.means, result.covariances

    assert torch.autograd.gradcheck(mean_and_cov, (outputs,), eps=1e-6, atol=1e-6)


def test_far_query_keeps_finite_responsibilities() -> None:
    means, covs, _ = random_gmm(np.random.default_rng(7))
    times = np.array([-1e4, 1e4])
    result = gaussian_mixture_regression_numpy(means, covs, times)
    assert np.isfinite(result.means).all() and np.isfinite(result.covariances).all()
    chol = torch.linalg.cholesky(torch.as_tensor(covs))[None]
    torch_result = gaussian_mixture_regression(torch.as_tensor(means)[None], chol, torch.as_tensor(times))
    assert bool(torch.isfinite(torch_result.covariances).all())


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, (3, 45), elements=st.floats(-4.0, 4.0)))
def test_gmr_covariances_are_positive_definite(outputs: np.ndarray) -> None:
    gmm = GmmParameterisation().to_gmm(torch.as_tensor(outputs))
    result = gaussian_mixture_regression(
        gmm.means, gmm.scale_tril, torch.linspace(-3, 3, 13, dtype=torch.float64)
    )
    cov = result.covariances
    torch.testing.assert_close(cov, cov.transpose(-1, -2))
    assert bool((torch.linalg.eigvalsh(cov) > 0).all())


def test_bad_input_raises_the_package_error() -> None:
    means, covs, _ = random_gmm(np.random.default_rng(8))
    chol = torch.linalg.cholesky(torch.as_tensor(covs))[None]
    mu = torch.as_tensor(means)[None]
    with pytest.raises(LearningInputError, match="floating"):
        gaussian_mixture_regression(mu, chol, torch.arange(5))
    with pytest.raises(LearningInputError, match="inputs must have shape"):
        gaussian_mixture_regression(mu, chol, torch.zeros(2, 3, 4, 1, dtype=torch.float64))
    with pytest.raises(LearningInputError, match="D_in"):
        gaussian_mixture_regression(mu, chol, torch.zeros(4, 3, dtype=torch.float64))
    with pytest.raises(LearningInputError, match="finite"):
        gaussian_mixture_regression(mu * float("inf"), chol, torch.zeros(4, dtype=torch.float64))
    with pytest.raises(LearningInputError, match="shape"):
        gaussian_mixture_regression(mu, chol[:, :4], torch.zeros(4, dtype=torch.float64))
    with pytest.raises(LearningInputError, match="K"):
        gaussian_mixture_regression(mu[:, :0], chol[:, :0], torch.zeros(4, dtype=torch.float64))
    with pytest.raises(LearningInputError, match="floating"):
        gaussian_mixture_regression_numpy(means, covs, np.arange(4))
    with pytest.raises(LearningInputError, match=r"\(N,\) or \(N, D_in\)"):
        gaussian_mixture_regression_numpy(means, covs, np.zeros((2, 2, 1)))
    with pytest.raises(LearningInputError, match="finite"):
        gaussian_mixture_regression_numpy(means, covs, np.array([0.0, np.nan]))
    with pytest.raises(LearningInputError, match="K"):
        gaussian_mixture_regression_numpy(means[:0], covs[:0], np.zeros(3))
    not_pd = covs.copy()
    not_pd[2] = np.diag([1.0, -1.0, 1.0])
    with pytest.raises(CovarianceError, match="positive definite"):
        gaussian_mixture_regression_numpy(means, not_pd, np.zeros(3))
    asymmetric = covs.copy()
    asymmetric[0, 0, 1] += 0.5
    with pytest.raises(CovarianceError, match="symmetric"):
        gaussian_mixture_regression_numpy(means, asymmetric, np.zeros(3))
