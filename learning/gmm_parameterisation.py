"""The network output head of paper 1 as a GMM: means and Cholesky factors (paper 1, II-B).

A planner network ends in ``n_outputs = K D + K D (D + 1) / 2`` numbers, 45 for
the paper's K = 5 components over D = 3 dimensions (t, x, y). This module maps
them to a batch of GMMs and back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import LearningInputError
from tableclean.learning.input_checks import (
    check_finite,
    check_float_array,
    check_floating_tensor,
    check_positive_int,
    check_shape,
    cholesky_of_covariances,
)


class GmmFactors(NamedTuple):
    """A batch of GMMs given by means and lower Cholesky factors, Sigma = L L^T.

    Attributes:
        means: (B, K, D) component means.
        scale_tril: (B, K, D, D) lower-triangular factors with a positive diagonal.
    """

    means: torch.Tensor
    scale_tril: torch.Tensor


@dataclass(frozen=True)
class GmmParameterisation:
    r"""Map network outputs (B, n_outputs) to K means and K Cholesky factors, and back.

    Paper 1, II-B: "the first 15 [outputs] correspond to the mixture components
    means, while the last 30 are the lower triangular and diagonal values of L
    for each mixture component", with Sigma = L L^T and the diagonal of L taken
    through exp so that it is positive. The order of the outputs is:

    - ``outputs[..., :K*D]``: the means, component after component:
      ``mu_k = outputs[..., k*D:(k+1)*D]``.
    - ``outputs[..., K*D:]``: K blocks of D (D + 1) / 2 entries, one block per
      component. Each block walks the lower triangle row by row,
      (0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2) for D = 3, which is the
      order of ``torch.tril_indices(D, D)``. The diagonal entries are
      log L_ii; the others are L_ij as they are.

    The exp is saturated: log L_ii is clamped to [log_diag_min, log_diag_max]
    before exp. An unbounded exp overflows float32 above 88 and gives
    infinities, then NaN in the Cholesky solves and in every gradient; with
    the clamp, extreme outputs give a finite GMM and a zero gradient through
    the saturated entries instead. L_ii is the standard deviation of
    dimension i given the dimensions before it, so the defaults (-8, 8)
    allow such spreads from 3.4e-4 to 3.0e3 in the units of the data (metres
    for x and y, whatever unit time has): sub-millimetre in space, and time
    in samples (0..199) or normalised to [0, 1] alike.

    Attributes:
        n_components: K, the number of components (>= 1). Default 5.
        n_dims: D, the dimension of each Gaussian (>= 1). Default 3: (t, x, y).
        log_diag_min: lower clamp of log L_ii. Default -8.
        log_diag_max: upper clamp of log L_ii. Default 8.
    """

    n_components: int = 5
    n_dims: int = 3
    log_diag_min: float = -8.0
    log_diag_max: float = 8.0

    def __post_init__(self) -> None:
        check_positive_int("n_components (K)", self.n_components)
        check_positive_int("n_dims (D)", self.n_dims)
        if not (np.isfinite(self.log_diag_min) and np.isfinite(self.log_diag_max)) or not (
            self.log_diag_min < self.log_diag_max
        ):
            raise LearningInputError(
                f"need finite log_diag_min < log_diag_max, got {self.log_diag_min} and {self.log_diag_max}"
            )

    @property
    def n_tril(self) -> int:
        """D (D + 1) / 2, the number of Cholesky entries per component."""
        return self.n_dims * (self.n_dims + 1) // 2

    @property
    def n_outputs(self) -> int:
        """K D + K D (D + 1) / 2, the size of the network output (45 for K = 5, D = 3)."""
        return self.n_components * (self.n_dims + self.n_tril)

    def _tril_layout(self) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        rows, cols = np.tril_indices(self.n_dims)  # row by row, as torch.tril_indices
        return rows, cols, rows == cols

    def to_gmm(self, outputs: torch.Tensor) -> GmmFactors:
        """Turn network outputs into GMM means and Cholesky factors; differentiable.

        Args:
            outputs: (B, n_outputs) network outputs, float32 or float64.

        Returns:
            GmmFactors with means (B, K, D) and scale_tril (B, K, D, D).

        Raises:
            LearningInputError: if outputs is not a floating tensor of shape
                (B, n_outputs) or holds NaN or infinity.
        """
        check_floating_tensor("outputs", outputs)
        check_shape("outputs", outputs, ("B", self.n_outputs))
        check_finite("outputs", outputs)
        k, d = self.n_components, self.n_dims
        rows, cols, on_diag = self._tril_layout()
        batch = outputs.shape[0]
        means = outputs[:, : k * d].reshape(batch, k, d)
        tril = outputs[:, k * d :].reshape(batch, k, self.n_tril)
        diag_mask = torch.as_tensor(on_diag, device=outputs.device)
        # clamp first, then exp: the clamp bounds the exponent, so exp cannot overflow.
        positive = torch.exp(tril.clamp(self.log_diag_min, self.log_diag_max))
        entries = torch.where(diag_mask, positive, tril)
        # Place the D(D+1)/2 entries by stacking, whose backward only slices: a matmul with a
        # 0/1 scatter matrix would multiply an overflowed gradient by 0 and make NaN.
        values = entries.unbind(-1)
        zero = torch.zeros_like(values[0])
        position = {(int(r), int(c)): n for n, (r, c) in enumerate(zip(rows, cols, strict=True))}
        scale_tril = torch.stack(
            [
                torch.stack([values[position[i, j]] if j <= i else zero for j in range(d)], -1)
                for i in range(d)
            ],
            -2,
        )
        return GmmFactors(means, scale_tril)

    def to_outputs(self, means: ArrayLike, covariances: ArrayLike) -> NDArray[np.float64]:
        """The inverse map: network outputs that reproduce a given GMM, e.g. one fitted by EM.

        Use it to initialise the bias of a network head so that training
        starts from a sensible trajectory model.

        Args:
            means: (K, D) or (B, K, D) component means.
            covariances: (K, D, D) or (B, K, D, D) symmetric positive definite covariances.

        Returns:
            (n_outputs,) or (B, n_outputs) outputs, float64.

        Raises:
            LearningInputError: on wrong shapes, non-finite values, or a Cholesky
                diagonal outside [exp(log_diag_min), exp(log_diag_max)], which
                the saturated exp could not reproduce.
            CovarianceError: if a covariance is not symmetric positive definite.
        """
        mu = check_float_array("means", means)
        sigma = check_float_array("covariances", covariances)
        single = mu.ndim == 2
        if single:
            mu, sigma = mu[None], sigma[None]
        k, d = self.n_components, self.n_dims
        check_shape("means", mu, ("B", k, d))
        check_shape("covariances", sigma, (mu.shape[0], k, d, d))
        scale_tril = cholesky_of_covariances("covariances", sigma)
        rows, cols, on_diag = self._tril_layout()
        entries = scale_tril[..., rows, cols]
        diag = entries[..., on_diag]
        low, high = np.exp(self.log_diag_min), np.exp(self.log_diag_max)
        if np.any(diag < low) or np.any(diag > high):
            raise LearningInputError(
                f"the Cholesky diagonal must lie in [{low:.3g}, {high:.3g}] to be representable, got "
                f"[{diag.min():.3g}, {diag.max():.3g}]; rescale the data or widen log_diag_min/log_diag_max"
            )
        entries[..., on_diag] = np.log(diag)
        outputs = np.concatenate([mu.reshape(mu.shape[0], k * d), entries.reshape(mu.shape[0], -1)], axis=1)
        return outputs[0] if single else outputs
