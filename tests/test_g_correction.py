"""The eq. 4 correction G: exact with four markers, least squares with outlier rejection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tableclean.errors import CalibrationError, DegenerateMarkersError
from tableclean.vision import GCorrectionConfig, apply_homography, fit_g_correction

G_TRUE = np.array([[1.02, 0.01, -3.0], [-0.015, 0.98, 5.0], [1e-5, -2e-5, 1.0]])


def markers(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform([100, 130], [170, 190], (n, 2))


def test_four_markers_give_the_exact_g() -> None:
    src = markers(4)
    fit = fit_g_correction(src, apply_homography(G_TRUE, src))
    np.testing.assert_allclose(fit.G, G_TRUE, atol=1e-8)
    assert fit.inliers.all() and fit.error_after.max() < 1e-8
    assert fit.mean_before > 1.0


def test_least_squares_g_from_many_noisy_markers() -> None:
    rng = np.random.default_rng(1)
    src = markers(24, seed=1)
    dst = apply_homography(G_TRUE, src) + rng.normal(0, 0.2, src.shape)
    fit = fit_g_correction(src, dst)
    assert fit.inliers.all()
    grid = markers(50, seed=9)
    assert np.abs(apply_homography(fit.G, grid) - apply_homography(G_TRUE, grid)).max() < 0.5
    assert fit.mean_after < 0.35


def test_the_g_of_noisy_markers_with_outliers_is_opencvs_least_squares_on_the_inliers() -> None:
    rng = np.random.default_rng(1)
    src = rng.uniform([40, 80], [280, 200], (12, 2))
    dst = apply_homography(G_TRUE, src) + rng.normal(0, 0.3, src.shape)
    dst[2] += 20.0
    dst[7] -= 15.0
    fit = fit_g_correction(src, dst)
    assert fit.inliers.tolist() == [i not in (2, 7) for i in range(12)]
    reference, _ = cv2.findHomography(src[fit.inliers], dst[fit.inliers], 0)  # least squares, then LM
    np.testing.assert_allclose(fit.G, reference / reference[2, 2], atol=1e-4)
    ours = np.sum((apply_homography(fit.G, src[fit.inliers]) - dst[fit.inliers]) ** 2)
    theirs = np.sum((apply_homography(reference, src[fit.inliers]) - dst[fit.inliers]) ** 2)
    assert ours <= theirs * (1 + 1e-6)


def test_a_misplaced_marker_is_rejected_as_an_outlier() -> None:
    src = markers(8, seed=2)
    dst = apply_homography(G_TRUE, src)
    dst[5] += [9.0, -6.0]  # measured 4.5 cm off
    fit = fit_g_correction(src, dst)
    assert fit.inliers.tolist() == [True] * 5 + [False] + [True] * 2
    np.testing.assert_allclose(fit.G, G_TRUE, atol=1e-6)
    assert fit.error_after[5] > 5.0


def test_random_sampling_is_seeded_and_finds_the_consensus() -> None:
    src = markers(30, seed=4)
    dst = apply_homography(G_TRUE, src)
    dst[[3, 17]] += 20.0
    config = GCorrectionConfig(max_samples=50, seed=5)
    a, b = fit_g_correction(src, dst, config), fit_g_correction(src, dst, config)
    np.testing.assert_array_equal(a.G, b.G)
    assert (~a.inliers).sum() == 2 and not a.inliers[3] and not a.inliers[17]


def test_no_consensus_is_a_clear_error() -> None:
    src = markers(6, seed=6)
    dst = np.random.default_rng(7).uniform(0, 320, (6, 2))
    with pytest.raises(CalibrationError, match="no 5 marker observations agree"):
        fit_g_correction(src, dst, GCorrectionConfig(inlier_threshold=0.01))


def test_too_few_or_degenerate_markers_are_rejected() -> None:
    with pytest.raises(DegenerateMarkersError, match="at least 4"):
        fit_g_correction(markers(3), markers(3))
    line = np.column_stack([np.linspace(100, 160, 5), np.linspace(120, 180, 5)])
    with pytest.raises(DegenerateMarkersError):
        fit_g_correction(line, line + 1.0)
