"""A Gaussian mixture model fitted by expectation-maximisation (EM), numpy, sklearn-like.

Used for the TP-DMP teacher (paper 2, II-B), for baselines, and to initialise
the planner head of paper 1 (through :meth:`GmmParameterisation.to_outputs`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_triangular
from scipy.special import logsumexp

from tableclean.errors import LearningInputError, NotFittedError
from tableclean.learning.gmr import GmrResult, gaussian_mixture_regression_numpy
from tableclean.learning.input_checks import (
    check_float_array,
    check_positive,
    check_positive_int,
    check_shape,
)


class _EmRun(NamedTuple):
    log_likelihood: float
    priors: NDArray[np.float64]
    means: NDArray[np.float64]
    covariances: NDArray[np.float64]
    n_iter: int
    converged: bool


class GaussianMixture:
    r"""GMM p(x) = sum_k pi_k N(x; mu_k, Sigma_k), fitted by EM with k-means++ initialisation.

    EM alternates the responsibilities r_nk = pi_k N(x_n; mu_k, Sigma_k) / p(x_n)
    (E-step) and the weighted means and covariances (M-step),
    Sigma_k = sum_n r_nk (x_n - mu_k)(x_n - mu_k)^T / N_k + reg_covar I. The
    regularisation keeps every covariance positive definite, also for a
    component that holds fewer than D + 1 samples.

    Numerics: the E-step works with log densities from the Cholesky factor of
    each Sigma_k (a triangular solve L z = x - mu, and log det = 2 sum log L_ii),
    and normalises with logsumexp, so far-away samples do not underflow to 0 / 0.

    Args:
        n_components: K >= 1.
        reg_covar: added to the diagonal of each covariance [data unit^2], > 0.
            Default 1e-6, i.e. a floor of 1 mm standard deviation for data in metres.
        max_iter: maximum EM iterations per initialisation. Default 200.
        tol: stop when the mean log-likelihood per sample improves by less. Default 1e-7.
        n_init: number of k-means++ initialisations; the best log-likelihood wins. Default 1.
        random_state: seed or numpy Generator for the initialisation.

    Attributes:
        priors_: (K,) mixing weights, after fit.
        means_: (K, D) component means.
        covariances_: (K, D, D) covariances.
        log_likelihood_: mean log-likelihood per sample at the end of the fit.
        n_iter_: EM iterations of the retained run.
        converged_: whether the retained run met ``tol``.
    """

    def __init__(
        self,
        n_components: int,
        *,
        reg_covar: float = 1e-6,
        max_iter: int = 200,
        tol: float = 1e-7,
        n_init: int = 1,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.n_components = check_positive_int("n_components (K)", n_components)
        self.reg_covar = check_positive("reg_covar", reg_covar)
        self.max_iter = check_positive_int("max_iter", max_iter)
        self.tol = check_positive("tol", tol)
        self.n_init = check_positive_int("n_init", n_init)
        self.random_state = random_state
        self.priors_: NDArray[np.float64] | None = None
        self.means_: NDArray[np.float64] | None = None
        self.covariances_: NDArray[np.float64] | None = None
        self.log_likelihood_ = -math.inf
        self.n_iter_ = 0
        self.converged_ = False

    def fit(self, X: ArrayLike, init_labels: ArrayLike | None = None) -> GaussianMixture:
        """Fit the mixture to samples by EM.

        Args:
            X: (N, D) samples, N >= K.
            init_labels: (N,) optional component index of each sample, in
                [0, K), for the first M-step instead of k-means++ (for
                example equal time bins, to spread the components along a
                trajectory). Then n_init is ignored: the start is fixed.

        Returns:
            self.

        Raises:
            LearningInputError: on a wrong shape, non-finite values or fewer samples than components.
        """
        data = check_float_array("X", X)
        n_samples = check_shape("X", data, ("N", "D"))["N"]
        if n_samples < self.n_components:
            raise LearningInputError(
                f"need at least K = {self.n_components} samples, got {n_samples}; use fewer components"
            )
        rng = np.random.default_rng(self.random_state)
        if init_labels is not None:
            labels = np.asarray(init_labels)
            if (
                labels.shape != (n_samples,)
                or not np.issubdtype(labels.dtype, np.integer)
                or labels.min() < 0
                or labels.max() >= self.n_components
            ):
                raise LearningInputError(
                    f"init_labels must be ({n_samples},) integers in [0, {self.n_components}), "
                    f"got shape {labels.shape} and dtype {labels.dtype}"
                )
            runs = [self._run_em(data, rng, labels)]
        else:
            runs = [self._run_em(data, rng) for _ in range(self.n_init)]
        best = max(runs, key=lambda run: run.log_likelihood)
        self.priors_, self.means_, self.covariances_ = best.priors, best.means, best.covariances
        self.log_likelihood_, self.n_iter_, self.converged_ = best.log_likelihood, best.n_iter, best.converged
        return self

    def _run_em(
        self, data: NDArray[np.float64], rng: np.random.Generator, labels: NDArray[np.integer] | None = None
    ) -> _EmRun:
        if labels is None:
            centres = kmeans_plusplus(data, self.n_components, rng)
            labels = ((data[:, None, :] - centres[None]) ** 2).sum(-1).argmin(1)
        resp = np.eye(self.n_components)[labels]  # hard assignment to start the M-step
        priors, means, covs = self._m_step(data, resp)
        previous = -math.inf
        for n_iter in range(1, self.max_iter + 1):
            log_resp, log_likelihood = _e_step(data, priors, means, covs)
            if log_likelihood - previous < self.tol:
                return _EmRun(log_likelihood, priors, means, covs, n_iter, True)
            priors, means, covs = self._m_step(data, np.exp(log_resp))
            previous = log_likelihood
        return _EmRun(_e_step(data, priors, means, covs)[1], priors, means, covs, self.max_iter, False)

    def _m_step(
        self, data: NDArray[np.float64], resp: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        # 10 eps keeps an empty component from dividing by zero; its covariance is then reg_covar I
        weight = resp.sum(0) + 10.0 * np.finfo(float).eps
        means = (resp.T @ data) / weight[:, None]
        centred = data[None] - means[:, None]  # (K, N, D)
        covs = np.einsum("kn,kni,knj->kij", resp.T, centred, centred) / weight[:, None, None]
        covs += self.reg_covar * np.eye(data.shape[1])
        return weight / weight.sum(), means, covs

    def log_responsibilities(self, X: ArrayLike) -> NDArray[np.float64]:
        """log r_nk, (N, K), of samples X (N, D) under the fitted mixture."""
        priors, means, covs = self._fitted()
        data = check_float_array("X", X)
        check_shape("X", data, ("N", means.shape[1]))
        return _e_step(data, priors, means, covs)[0]

    def score(self, X: ArrayLike) -> float:
        """Mean log-likelihood per sample of X (N, D)."""
        priors, means, covs = self._fitted()
        data = check_float_array("X", X)
        check_shape("X", data, ("N", means.shape[1]))
        return _e_step(data, priors, means, covs)[1]

    def regress(self, inputs: ArrayLike) -> GmrResult[NDArray[np.float64]]:
        """GMR on the fitted mixture; the first D_in dimensions are the inputs.

        Args:
            inputs: (N,) or (N, D_in) query points, floating point.

        Returns:
            GmrResult with means (N, D_out) and covariances (N, D_out, D_out).
        """
        priors, means, covs = self._fitted()
        return gaussian_mixture_regression_numpy(means, covs, inputs, priors)

    def _fitted(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        if self.priors_ is None or self.means_ is None or self.covariances_ is None:
            raise NotFittedError("this GaussianMixture has not been fitted; call fit(X) first")
        return self.priors_, self.means_, self.covariances_


def kmeans_plusplus(
    data: NDArray[np.float64], n_centres: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Greedy k-means++ seeding (Arthur and Vassilvitskii 2007, with the local trials of scikit-learn).

    The first centre is a uniformly drawn sample. Each next one is the best of
    2 + ln K candidates drawn with probability proportional to D^2, the squared
    distance to the closest centre so far: the candidate that lowers the sum
    of D^2 the most. Plain k-means++ (one candidate) puts two centres in one
    cluster far more often.

    Args:
        data: (N, D) samples.
        n_centres: K <= N.
        rng: the random generator.

    Returns:
        (K, D) centres, chosen among the samples.
    """
    n_trials = 2 + int(math.log(n_centres))
    centres = [data[rng.integers(len(data))]]
    closest = ((data - centres[0]) ** 2).sum(-1)
    for _ in range(1, n_centres):
        total = closest.sum()
        if total <= 0.0:  # every sample sits on a centre: any choice is as good
            candidates = rng.integers(len(data), size=n_trials)
        else:
            candidates = rng.choice(len(data), size=n_trials, p=closest / total)
        distances = ((data[None] - data[candidates][:, None]) ** 2).sum(-1)  # (trials, N)
        potentials = np.minimum(closest[None], distances)
        best = int(potentials.sum(1).argmin())
        centres.append(data[candidates[best]])
        closest = potentials[best]
    return np.stack(centres)


def _e_step(
    data: NDArray[np.float64],
    priors: NDArray[np.float64],
    means: NDArray[np.float64],
    covs: NDArray[np.float64],
) -> tuple[NDArray[np.float64], float]:
    """Log responsibilities (N, K) and the mean log-likelihood per sample."""
    n_dims = data.shape[1]
    log_weighted = np.empty((data.shape[0], len(priors)))
    for k, (mean, cov) in enumerate(zip(means, covs, strict=True)):
        chol = np.linalg.cholesky(cov)
        # solve L z = (x - mu)^T instead of inverting Sigma
        z = solve_triangular(chol, (data - mean).T, lower=True)
        log_det = 2.0 * np.log(np.diag(chol)).sum()
        log_weighted[:, k] = np.log(priors[k]) - 0.5 * (
            np.square(z).sum(0) + log_det + n_dims * math.log(2 * math.pi)
        )
    log_norm = logsumexp(log_weighted, axis=1, keepdims=True)
    return log_weighted - log_norm, float(log_norm.mean())
