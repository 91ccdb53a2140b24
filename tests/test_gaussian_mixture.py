"""EM fitting of a Gaussian mixture."""

from __future__ import annotations

import numpy as np
import pytest
from gmr import GMM
from scipy.optimize import linear_sum_assignment

from tableclean.errors import LearningInputError, NotFittedError
from tableclean.learning import GaussianMixture, kmeans_plusplus

# five (t, x, y) components of a cleaning stroke [s, m, m], 20 cm apart, 2 cm spread
TRUE_MEANS = np.array(
    [[0.1, -0.30, 0.00], [0.3, -0.25, 0.10], [0.5, -0.35, 0.05], [0.7, -0.30, 0.15], [0.9, -0.20, 0.00]]
)


def sample_mixture(seed: int, n: int = 2000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scales = np.array([0.02, 0.015, 0.02])
    return np.concatenate([rng.normal(m, scales, size=(n // 5, 3)) for m in TRUE_MEANS])


def matched_errors(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    cost = np.linalg.norm(found[:, None] - truth[None], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_em_recovers_the_means_of_a_known_mixture_to_1_cm(seed: int) -> None:
    gmm = GaussianMixture(5, random_state=seed).fit(sample_mixture(seed))
    assert gmm.means_ is not None and gmm.converged_
    assert matched_errors(gmm.means_, TRUE_MEANS).max() < 0.01
    assert gmm.priors_ is not None
    np.testing.assert_allclose(gmm.priors_, 0.2, atol=0.01)


@pytest.mark.parametrize("seed", [0, 1])
def test_em_fits_at_least_as_well_as_the_gmr_library_and_stops_at_a_fixed_point(seed: int) -> None:
    data = sample_mixture(seed) + np.random.default_rng(seed + 10).normal(0.0, 0.02, (2000, 3))  # overlapping
    ours = GaussianMixture(5, random_state=seed).fit(data)
    assert ours.priors_ is not None and ours.means_ is not None and ours.covariances_ is not None
    theirs = GMM(5, random_state=seed).from_samples(data)
    log_theirs = float(np.mean(np.log(theirs.to_probability_density(data))))
    assert ours.score(data) >= log_theirs - 1e-3  # mean log-likelihood per sample
    # EM's fixed point: one more M-step on the fit's own responsibilities gives back its priors and means
    r = np.exp(ours.log_responsibilities(data))
    np.testing.assert_allclose(r.mean(0), ours.priors_, atol=1e-8)  # measured 4e-11
    np.testing.assert_allclose((r.T @ data) / r.sum(0)[:, None], ours.means_, atol=1e-8)


def test_fit_returns_self_and_is_reproducible_with_a_seed() -> None:
    data = sample_mixture(3)
    first = GaussianMixture(5, random_state=7)
    assert first.fit(data) is first
    second = GaussianMixture(5, random_state=7).fit(data)
    assert first.means_ is not None and second.means_ is not None
    np.testing.assert_array_equal(first.means_, second.means_)


def test_regularisation_keeps_degenerate_components_positive_definite() -> None:
    data = np.repeat(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]), 50, axis=0)
    gmm = GaussianMixture(2, reg_covar=1e-4, random_state=0).fit(data)
    assert gmm.covariances_ is not None
    np.testing.assert_allclose(gmm.covariances_, np.broadcast_to(1e-4 * np.eye(3), (2, 3, 3)), atol=1e-12)


def test_kmeans_plusplus_seeds_one_centre_per_separated_cluster() -> None:
    centres = kmeans_plusplus(sample_mixture(4), 5, np.random.default_rng(0))
    assert matched_errors(centres, TRUE_MEANS).max() < 0.1


def test_responsibilities_are_normalised_in_log_space() -> None:
    gmm = GaussianMixture(5, random_state=0).fit(sample_mixture(5))
    far = np.array([[1e3, 1e3, 1e3], [0.5, -0.35, 0.05]])
    log_resp = gmm.log_responsibilities(far)
    np.testing.assert_allclose(np.exp(log_resp).sum(1), 1.0)
    assert np.isfinite(gmm.score(far))


def test_regress_is_gmr_on_the_fitted_mixture() -> None:
    gmm = GaussianMixture(5, random_state=0).fit(sample_mixture(6))
    times = np.linspace(0.0, 1.0, 11)
    assert gmm.means_ is not None and gmm.covariances_ is not None
    # the gmr library's conditional means of the fitted mixture, one time at a time
    reference = GMM(5, priors=gmm.priors_, means=gmm.means_, covariances=gmm.covariances_, random_state=0)
    expected = np.array([reference.condition([0], [t]).to_mvn().mean for t in times])
    np.testing.assert_allclose(gmm.regress(times).means, expected, atol=1e-10)
    # the regression passes through the component means at their times
    np.testing.assert_allclose(gmm.regress(TRUE_MEANS[:, 0]).means, TRUE_MEANS[:, 1:], atol=0.01)


def test_time_segment_start_is_used_when_labels_are_given() -> None:
    data = sample_mixture(7)
    labels = np.repeat(np.arange(5), len(data) // 5)
    gmm = GaussianMixture(5, max_iter=1).fit(data, init_labels=labels)
    assert gmm.means_ is not None
    np.testing.assert_allclose(gmm.means_, TRUE_MEANS, atol=0.01)


def test_bad_input_raises_the_package_error() -> None:
    with pytest.raises(LearningInputError, match="n_components"):
        GaussianMixture(0)
    with pytest.raises(LearningInputError, match="reg_covar"):
        GaussianMixture(2, reg_covar=0.0)
    with pytest.raises(LearningInputError, match="at least K"):
        GaussianMixture(5).fit(np.zeros((3, 2)))
    with pytest.raises(LearningInputError, match="finite"):
        GaussianMixture(1).fit(np.array([[0.0, np.inf], [1.0, 1.0]]))
    with pytest.raises(LearningInputError, match="shape"):
        GaussianMixture(1).fit(np.zeros(10))
    with pytest.raises(LearningInputError, match="init_labels"):
        GaussianMixture(2).fit(np.zeros((4, 2)), init_labels=np.array([0, 1, 2, 0]))
    with pytest.raises(NotFittedError, match="fit"):
        GaussianMixture(2).regress(np.zeros(3))
