"""The network-output parameterisation of the GMM (paper 1, II-B)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tableclean.errors import CovarianceError, LearningInputError
from tableclean.learning import GmmParameterisation


def random_gmm(rng: np.random.Generator, k: int = 5, d: int = 3) -> tuple[np.ndarray, np.ndarray]:
    means = rng.normal(size=(k, d))
    a = rng.normal(size=(k, d, d))
    return means, a @ a.transpose(0, 2, 1) + 0.3 * np.eye(d)


def test_paper_head_has_45_outputs_in_the_documented_order() -> None:
    param = GmmParameterisation()
    assert param.n_outputs == 45
    outputs = torch.arange(45, dtype=torch.float64)[None] / 100.0
    gmm = param.to_gmm(outputs)
    # the first 15 are the means, component after component
    np.testing.assert_allclose(gmm.means[0, 1].numpy(), [0.03, 0.04, 0.05])
    # then 6 entries per component, row by row: (0,0), (1,0), (1,1), (2,0), (2,1), (2,2)
    block = outputs[0, 15 + 6 : 15 + 12].numpy()
    l1 = gmm.scale_tril[0, 1].numpy()
    np.testing.assert_allclose(
        [l1[0, 0], l1[1, 0], l1[1, 1], l1[2, 0], l1[2, 1], l1[2, 2]],
        [np.exp(block[0]), block[1], np.exp(block[2]), block[3], block[4], np.exp(block[5])],
    )
    assert np.all(np.triu(l1, 1) == 0.0)


def test_inverse_map_reproduces_a_fitted_gmm() -> None:
    param = GmmParameterisation()
    means, covs = random_gmm(np.random.default_rng(0))
    outputs = param.to_outputs(means, covs)
    assert outputs.shape == (45,)
    gmm = param.to_gmm(torch.as_tensor(outputs)[None])
    np.testing.assert_allclose(gmm.means[0].numpy(), means, atol=1e-12)
    sigma = gmm.scale_tril[0] @ gmm.scale_tril[0].transpose(-1, -2)
    np.testing.assert_allclose(sigma.numpy(), covs, atol=1e-12)


def test_component_count_and_dimension_are_parameters() -> None:
    param = GmmParameterisation(n_components=3, n_dims=2)
    assert param.n_outputs == 3 * 2 + 3 * 3
    means, covs = random_gmm(np.random.default_rng(1), 3, 2)
    batch = param.to_outputs(np.stack([means, means]), np.stack([covs, covs]))
    gmm = param.to_gmm(torch.as_tensor(batch))
    assert gmm.means.shape == (2, 3, 2) and gmm.scale_tril.shape == (2, 3, 2, 2)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (4, 45), elements=st.floats(-20.0, 20.0)))
def test_covariances_are_always_symmetric_positive_definite(outputs: np.ndarray) -> None:
    gmm = GmmParameterisation().to_gmm(torch.as_tensor(outputs))
    # Sigma = L L^T with L lower triangular and diag(L) > 0 is positive definite:
    # x^T Sigma x = |L^T x|^2 > 0 for x != 0, since L^T is invertible
    diag = torch.diagonal(gmm.scale_tril, dim1=-2, dim2=-1)
    assert bool((diag > 0).all()) and bool(torch.isfinite(diag).all())
    assert torch.equal(gmm.scale_tril, torch.tril(gmm.scale_tril))
    sigma = gmm.scale_tril @ gmm.scale_tril.transpose(-1, -2)
    assert torch.equal(sigma, sigma.transpose(-1, -2))
    # and where the conditioning allows it, LAPACK agrees (outputs near +-20 give
    # condition numbers beyond 1e16, positive definite only in exact arithmetic)
    moderate = GmmParameterisation().to_gmm(torch.as_tensor(outputs / 7.0)).scale_tril
    sigma = moderate @ moderate.transpose(-1, -2)
    assert bool((torch.linalg.cholesky_ex(sigma).info == 0).all())


def test_saturated_exp_keeps_extreme_float32_outputs_finite() -> None:
    outputs = torch.full((2, 45), 1e4, dtype=torch.float32, requires_grad=True)
    gmm = GmmParameterisation().to_gmm(outputs)
    assert bool(torch.isfinite(gmm.scale_tril).all())
    assert float(torch.diagonal(gmm.scale_tril.detach(), dim1=-2, dim2=-1).max()) == pytest.approx(
        np.exp(8.0), rel=1e-6
    )
    gmm.scale_tril.sum().backward()
    assert outputs.grad is not None and bool(torch.isfinite(outputs.grad).all())


def test_bad_input_raises_the_package_error() -> None:
    param = GmmParameterisation()
    with pytest.raises(LearningInputError, match="shape"):
        param.to_gmm(torch.zeros(2, 44))
    with pytest.raises(LearningInputError, match="finite"):
        param.to_gmm(torch.full((1, 45), float("nan")))
    with pytest.raises(LearningInputError, match="floating"):
        param.to_gmm(torch.zeros(1, 45, dtype=torch.int64))
    with pytest.raises(LearningInputError, match="n_components"):
        GmmParameterisation(n_components=0)
    means, covs = random_gmm(np.random.default_rng(2))
    covs[0] = -covs[0]
    with pytest.raises(CovarianceError, match="positive definite"):
        param.to_outputs(means, covs)
    with pytest.raises(LearningInputError, match="representable"):
        param.to_outputs(means, np.broadcast_to(1e-12 * np.eye(3), (5, 3, 3)))
