r"""Gaussian mixture regression (GMR): a batched, differentiable torch version and a numpy one.

Paper 1, II-C: a GMM over (t, x, y) is conditioned on t to give, for each query
time, a mean (x, y) and a covariance. Paper 2, II-B does the same with inputs
(s, task parameters) and outputs the DMP forcing terms. Both are this module.

Convention: the first D_in dimensions of the GMM are the inputs, the other
D_out = D - D_in the outputs. Write the Cholesky factor of a component with
the inputs first,

    L = [[L_ii, 0], [L_oi, L_oo]],  Sigma = L L^T.

Then, for an input x, the conditional of component k is

    mu_k(x)    = mu_o + L_oi L_ii^{-1} (x - mu_i)
    Sigma_k(x) = L_oo L_oo^T

(the Schur complement Sigma_oo - Sigma_oi Sigma_ii^{-1} Sigma_io equals
L_oo L_oo^T), the responsibilities are

    h_k(x) = pi_k N(x; mu_i, Sigma_ii) / sum_j pi_j N(x; mu_i,j, Sigma_ii,j)

and the mixture collapses to one Gaussian by the law of total covariance:

    mu(x)    = sum_k h_k mu_k(x)
    Sigma(x) = sum_k h_k Sigma_k + sum_k h_k (mu_k(x) - mu(x)) (mu_k(x) - mu(x))^T.

The second sum is written around mu(x) rather than as E[mu mu^T] - mu mu^T:
it is a sum of positive semidefinite terms, so the result stays positive
definite in floating point where the other form can cancel.
"""

from __future__ import annotations

import math
from typing import Generic, NamedTuple, TypeVar

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_triangular
from scipy.special import log_softmax

from tableclean.errors import LearningInputError
from tableclean.learning.input_checks import (
    check_finite,
    check_float_array,
    check_floating_tensor,
    check_positive_int,
    check_priors,
    check_query_array,
    check_shape,
    cholesky_of_covariances,
)
from tableclean.learning.small_linalg import solve_lower_small

ArrayT = TypeVar("ArrayT", torch.Tensor, NDArray[np.float64])

LOG_2PI = math.log(2.0 * math.pi)


class GmrResult(NamedTuple, Generic[ArrayT]):
    """The conditional Gaussian for each query.

    Attributes:
        means: (B, N, D_out) conditional means (or (N, D_out) for one numpy GMM).
        covariances: (B, N, D_out, D_out) conditional covariances, symmetric positive definite.
    """

    means: ArrayT
    covariances: ArrayT


def gaussian_mixture_regression(
    means: torch.Tensor,
    scale_tril: torch.Tensor,
    inputs: torch.Tensor,
    priors: torch.Tensor | None = None,
) -> GmrResult[torch.Tensor]:
    """GMR for a batch of GMMs in torch: batched over GMMs and queries, differentiable.

    See the module docstring for the equations. Responsibilities are computed
    in log space (a softmax of the log weights), so a query far from every component
    (where each density underflows to 0) still gets valid weights. Only
    triangular solves with L_ii are used, never an explicit inverse.

    Args:
        means: (B, K, D) component means, the first D_in entries being the inputs.
        scale_tril: (B, K, D, D) lower Cholesky factors of the covariances, for
            example from :meth:`GmmParameterisation.to_gmm` or
            ``torch.linalg.cholesky(covariances)``.
        inputs: the query points, floating point: (N,) when D_in = 1 (times),
            (N, D_in) shared by the batch, or (B, N, D_in) one set per GMM.
        priors: (K,) or (B, K) mixing weights > 0, normalised here. None
            (default) gives uniform priors 1/K, as in paper 1.

    Returns:
        GmrResult with means (B, N, D_out) and covariances (B, N, D_out, D_out).

    Raises:
        LearningInputError: on wrong shapes or dtypes, non-finite values,
            D_in >= D, or priors that are not positive.
    """
    check_floating_tensor("means", means)
    check_floating_tensor("scale_tril", scale_tril)
    check_floating_tensor("inputs", inputs)
    sizes = check_shape("means", means, ("B", "K", "D"))
    check_shape("scale_tril", scale_tril, (sizes["B"], sizes["K"], sizes["D"], sizes["D"]))
    batch, n_components, n_dims = sizes["B"], sizes["K"], sizes["D"]
    check_positive_int("K, the number of components", n_components)
    if inputs.ndim == 1:
        inputs = inputs[:, None]
    if inputs.ndim == 2:
        inputs = inputs[None]
    if inputs.ndim != 3 or inputs.shape[0] not in (1, batch):
        raise LearningInputError(
            f"inputs must have shape (N,), (N, D_in) or ({batch}, N, D_in), got {tuple(inputs.shape)}"
        )
    n_in = inputs.shape[-1]
    if not 1 <= n_in < n_dims:
        raise LearningInputError(f"inputs need 1 <= D_in < D = {n_dims} columns, got D_in = {n_in}")
    n_out = n_dims - n_in
    for name, value in (("means", means), ("scale_tril", scale_tril), ("inputs", inputs)):
        check_finite(name, value)
    diag = torch.diagonal(scale_tril, dim1=-2, dim2=-1)
    if bool((diag <= 0).any()):
        raise LearningInputError("scale_tril must have a positive diagonal; use the lower Cholesky factor")

    if priors is None:
        log_priors = means.new_full((1, n_components, 1), -math.log(n_components))
    else:
        check_floating_tensor("priors", priors)
        check_finite("priors", priors)
        if priors.shape not in ((n_components,), (batch, n_components)) or bool((priors <= 0).any()):
            raise LearningInputError(
                f"priors must be positive with shape ({n_components},) or ({batch}, {n_components}), "
                f"got shape {tuple(priors.shape)}"
            )
        log_priors = torch.log_softmax(torch.log(priors).reshape(-1, n_components), dim=-1)[..., None]

    # torch.linalg.cholesky returns column-major factors; the elementwise kernels below
    # run up to 50x slower on such strides, so copy once to row-major
    means, scale_tril, inputs = means.contiguous(), scale_tril.contiguous(), inputs.contiguous()
    scale_in = scale_tril[..., :n_in, :n_in]  # (B, K, Di, Di)
    scale_out_in = scale_tril[..., n_in:, :n_in]  # (B, K, Do, Di)
    scale_out = scale_tril[..., n_in:, n_in:]  # (B, K, Do, Do)
    diff = inputs[:, None, :, :] - means[:, :, None, :n_in]  # (B, K, N, Di)
    # z = L_ii^{-1} (x - mu_i) by forward substitution, not an inverse
    whitened = solve_lower_small(scale_in[:, :, None], diff)  # (B, K, N, Di)

    # log N(x; mu_i, L_ii L_ii^T) = -|z|^2 / 2 - sum log diag(L_ii) - D_in log(2 pi) / 2
    log_det_half = torch.log(torch.diagonal(scale_in, dim1=-2, dim2=-1)).sum(-1)  # (B, K)
    z = whitened.unbind(-1)  # D_in tensors (B, K, N)
    squared = sum((zi.square() for zi in z[1:]), z[0].square())
    log_density = -0.5 * squared - log_det_half[..., None] - 0.5 * n_in * LOG_2PI
    # responsibilities by a softmax over components of the log weights: no density is
    # exponentiated on its own, so none underflows to 0 / 0
    resp = torch.softmax(log_priors + log_density, dim=1)  # (B, K, N)

    # The output dimensions are unrolled into lists of (B, K, N) tensors: D_out is tiny (2 in
    # paper 1), and one elementwise kernel over the batch per matrix entry is far faster,
    # forward and backward, than broadcast products or matmuls over 2 x 2 matrices.
    lift = [row.unbind(-2) for row in scale_out_in[..., None].unbind(-3)]  # L_oi entries, each (B, K, 1)
    mu_out = means[..., n_in:, None].unbind(-2)  # D_out tensors (B, K, 1)
    comp_means = []  # mu_o + L_oi z, per output o: (B, K, N)
    for o in range(n_out):
        value = mu_out[o] + lift[o][0] * z[0]
        for i in range(1, n_in):
            value = value + lift[o][i] * z[i]
        comp_means.append(value)
    mixture_mean = [(resp * m).sum(1) for m in comp_means]  # (B, N)
    spread = [m - mu[:, None] for m, mu in zip(comp_means, mixture_mean, strict=True)]
    weighted = [resp * d for d in spread]
    comp_covs = scale_out @ scale_out.transpose(-1, -2)  # L_oo L_oo^T: (B, K, Do, Do), independent of x
    within = torch.bmm(resp.transpose(1, 2), comp_covs.flatten(2)).unflatten(2, (n_out, n_out))
    between = [[(weighted[o] * spread[p]).sum(1) for p in range(o + 1)] for o in range(n_out)]
    rows = [torch.stack([between[max(o, p)][min(o, p)] for p in range(n_out)], -1) for o in range(n_out)]
    cov = within + torch.stack(rows, -2)  # (B, N, Do, Do)
    return GmrResult(torch.stack(mixture_mean, -1), cov)  # (B, N, Do), (B, N, Do, Do)


def gaussian_mixture_regression_numpy(
    means: ArrayLike,
    covariances: ArrayLike,
    inputs: ArrayLike,
    priors: ArrayLike | None = None,
) -> GmrResult[NDArray[np.float64]]:
    """GMR of one GMM in numpy, for use without torch; the same equations as the torch version.

    Args:
        means: (K, D) component means, the first D_in entries being the inputs.
        covariances: (K, D, D) symmetric positive definite covariances.
        inputs: (N,) query times (D_in = 1) or (N, D_in) query points, floating point.
        priors: (K,) mixing weights > 0, normalised here; None (default) gives 1/K.

    Returns:
        GmrResult with means (N, D_out) and covariances (N, D_out, D_out), float64.

    Raises:
        LearningInputError: on wrong shapes or dtypes, non-finite values, or
            D_in >= D.
        CovarianceError: if a covariance is not symmetric positive definite.
    """
    mu = check_float_array("means", means)
    sizes = check_shape("means", mu, ("K", "D"))
    n_components, n_dims = sizes["K"], sizes["D"]
    check_positive_int("K, the number of components", n_components)
    sigma = check_float_array("covariances", covariances)
    check_shape("covariances", sigma, (n_components, n_dims, n_dims))
    x = check_query_array("inputs", inputs)
    if x.ndim == 1:
        x = x[:, None]
    n_in = x.shape[1]
    if not 1 <= n_in < n_dims:
        raise LearningInputError(f"inputs need 1 <= D_in < D = {n_dims} columns, got D_in = {n_in}")
    pi = np.full(n_components, 1.0 / n_components) if priors is None else check_priors(priors, n_components)
    scale_tril = cholesky_of_covariances("covariances", sigma)

    scale_in = scale_tril[:, :n_in, :n_in]
    diff = x[None, :, :] - mu[:, None, :n_in]  # (K, N, Di)
    # z = L_ii^{-1} (x - mu_i): a triangular solve per component instead of inverting Sigma_ii
    whitened = np.stack(
        [solve_triangular(scale_in[k], diff[k].T, lower=True).T for k in range(n_components)]
    )  # (K, N, Di)
    log_det_half = np.log(np.diagonal(scale_in, axis1=-2, axis2=-1)).sum(-1)
    log_density = -0.5 * np.square(whitened).sum(-1) - log_det_half[:, None] - 0.5 * n_in * LOG_2PI
    resp = np.exp(log_softmax(np.log(pi)[:, None] + log_density, axis=0))  # (K, N)

    comp_means = mu[:, None, n_in:] + whitened @ np.swapaxes(scale_tril[:, n_in:, :n_in], -1, -2)
    scale_out = scale_tril[:, n_in:, n_in:]
    comp_covs = scale_out @ np.swapaxes(scale_out, -1, -2)
    mean = np.einsum("kn,kno->no", resp, comp_means)
    spread = comp_means - mean[None]
    cov = np.einsum("kn,kop->nop", resp, comp_covs) + np.einsum("kn,kno,knp->nop", resp, spread, spread)
    return GmrResult(mean, cov)
