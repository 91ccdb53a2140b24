r"""The training loss of paper 1, eq. 7: a covariance-weighted error plus a covariance penalty.

    L = sum_n e(n)^T Sigma(n)^{-1} e(n) + gamma * (1 / N) sum_n ||Sigma(n)||_F^2,
    e(n) = T_xy(n) - mu(n),

with mu(n) and Sigma(n) the GMR mean and covariance at sample n (see
:mod:`tableclean.learning.gmr`) and gamma = 100 as in the paper. :func:`coverage_loss` is
an optional term beside it, not in the paper: how far the demonstrated points lie from the
planned path, whatever the timing.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from tableclean.errors import LearningInputError
from tableclean.learning.input_checks import check_finite, check_floating_tensor, check_shape
from tableclean.learning.small_linalg import cholesky_small, solve_lower_small

GAMMA_PAPER = 100.0
"""gamma of paper 1, eq. 7 (II-D): the gain of the covariance penalty."""


class TrajectoryLoss(NamedTuple):
    """Paper 1, eq. 7, per trajectory of the batch.

    Attributes:
        total: (B,) mahalanobis + gamma * covariance_penalty; train on ``total.mean()``.
        mahalanobis: (B,) sum over n of e^T Sigma^{-1} e [dimensionless].
        covariance_penalty: (B,) mean over n of ||Sigma(n)||_F^2 [m^4 for Sigma in m^2].
    """

    total: torch.Tensor
    mahalanobis: torch.Tensor
    covariance_penalty: torch.Tensor


def trajectory_loss(
    target: torch.Tensor,
    means: torch.Tensor,
    covariances: torch.Tensor,
    gamma: float = GAMMA_PAPER,
) -> TrajectoryLoss:
    r"""Paper 1, eq. 7, batched and differentiable.

    The first term weights the error by the inverse GMR covariance, so that
    the network is held to the points it is confident about. The second term
    stops the covariances from growing to shrink the first one.

    How the second term is read. The paper writes gamma * sum_n
    (T_Sigma,xy)^2(n) / N and calls it "the mean of the squared sum of the
    elements of each covariance". We read the square of a matrix as the sum
    of its squared elements, the squared Frobenius norm
    ||Sigma||_F^2 = sum_ij Sigma_ij^2 = trace(Sigma Sigma), averaged over the N
    samples. The other reading, (sum_ij Sigma_ij)^2, vanishes for
    Sigma = [[a, -a], [-a, a]] however large a grows, so it would not do what
    the paper says the term is for. Both terms are summed over n (the first)
    or averaged over n (the second) per trajectory, as in eq. 7; average the
    batch yourself.

    Numerics: e^T Sigma^{-1} e = |L^{-1} e|^2 with L the Cholesky factor of
    Sigma, by a triangular solve, never an inverse. Before the factorisation
    Sigma gets a jitter of 10 eps tr(Sigma) / D times the identity (eps of the
    working dtype: 1.2e-7 for float32, 2.2e-16 for float64). That bounds the
    condition number by about 1 / (10 eps), so the Cholesky cannot fail on a
    nearly singular GMR covariance from extreme network outputs, and it
    changes the loss of a well-conditioned covariance by a relative 1e-6 or
    less in float32. With the saturated exp of :class:`GmmParameterisation`,
    network outputs anywhere in [-100, 100] give a finite loss; in float64
    the gradient is finite too, and in float32 it can overflow to +-inf at
    the far corner (all outputs near -100) but never becomes NaN
    (``tests/test_trajectory_loss.py``).

    Args:
        target: (B, N, D_out) demonstrated points T_xy(n) [m].
        means: (B, N, D_out) GMR means mu(n) [m].
        covariances: (B, N, D_out, D_out) GMR covariances Sigma(n) [m^2].
        gamma: gain of the covariance penalty, >= 0. Default 100 (paper 1).

    Returns:
        TrajectoryLoss with total, mahalanobis and covariance_penalty, each (B,).

    Raises:
        LearningInputError: on wrong shapes or dtypes, non-finite values, or a negative gamma.
    """
    for name, value in (("target", target), ("means", means), ("covariances", covariances)):
        check_floating_tensor(name, value)
        check_finite(name, value)
    sizes = check_shape("target", target, ("B", "N", "D"))
    check_shape("means", means, (sizes["B"], sizes["N"], sizes["D"]))
    check_shape("covariances", covariances, (sizes["B"], sizes["N"], sizes["D"], sizes["D"]))
    if not 0.0 <= gamma < float("inf"):
        raise LearningInputError(f"gamma must be a finite number >= 0, got {gamma!r}")

    n_dims = sizes["D"]
    # entries as (B, N) tensors: reductions over 2 x 2 trailing axes are slow kernels
    entries = [row.unbind(-1) for row in covariances.unbind(-2)]
    trace = sum((entries[i][i] for i in range(1, n_dims)), entries[0][0])
    jitter = 10.0 * torch.finfo(covariances.dtype).eps / n_dims * trace
    chol = cholesky_small(covariances, diagonal_shift=jitter)
    whitened = solve_lower_small(chol, target - means).unbind(-1)  # L^{-1} e, D tensors (B, N)
    mahalanobis = sum((w.square() for w in whitened[1:]), whitened[0].square()).sum(-1)
    frobenius = sum(
        (entries[i][j].square() for i in range(n_dims) for j in range(n_dims)), torch.zeros_like(trace)
    )
    penalty = frobenius.mean(-1)
    return TrajectoryLoss(mahalanobis + gamma * penalty, mahalanobis, penalty)


COVERAGE_SCALE_M = 0.01
"""The distance that makes one demonstrated point's coverage term 1 [m] (:func:`coverage_loss`)."""


def coverage_loss(target: torch.Tensor, means: torch.Tensor, scale: float = COVERAGE_SCALE_M) -> torch.Tensor:
    r"""How far the demonstrated points lie from the planned path, whatever the timing.

        C = (1 / K) sum_k min_n |T_xy(k) - mu(n)|^2 / scale^2,

    the one-sided Chamfer distance from the demonstration to the plan. It is zero when
    every demonstrated point lies on the plan (a plan may be longer and still score zero)
    and grows as the plan leaves parts of the demonstration out. Eq. 7 compares the two
    paths sample by sample, so a network unsure of when a wipe's strokes turn regresses
    to their mean, a short stroke over the stain's middle; this term does not care when
    the plan passes a point, only that it does, which is what wiping ink off asks of
    the sponge. Not in paper 1: :class:`~tableclean.learning.train.TrainConfig`'s
    ``coverage_weight`` adds it to eq. 7.

    Args:
        target: (B, K, D) demonstrated points [m].
        means: (B, N, D) planned points [m].
        scale: the distance whose square is one unit of the term [m], > 0.

    Returns:
        (B,) the term per trajectory [dimensionless].

    Raises:
        LearningInputError: on wrong shapes or dtypes, non-finite values, or scale <= 0.
    """
    for name, value in (("target", target), ("means", means)):
        check_floating_tensor(name, value)
        check_finite(name, value)
    sizes = check_shape("target", target, ("B", "K", "D"))
    check_shape("means", means, (sizes["B"], "N", sizes["D"]))
    if not 0.0 < scale < float("inf"):
        raise LearningInputError(f"scale must be a finite distance > 0 [m], got {scale!r}")
    squared = (target[:, :, None, :] - means[:, None, :, :]).square().sum(-1)  # (B, K, N)
    return squared.min(dim=2).values.mean(dim=1) / scale**2
