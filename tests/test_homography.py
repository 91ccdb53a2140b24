"""Homography estimation against OpenCV, degeneracy, and round trips."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import DegenerateMarkersError
from tableclean.vision import apply_homography, dlt_homography, fit_homography, normalized

H_TRUE = np.array([[1.1, 0.05, 12.0], [-0.03, 0.95, -7.0], [2e-4, -1e-4, 1.0]])


def test_four_point_dlt_is_exact_and_matches_opencv() -> None:
    src = np.array([[10.0, 20.0], [300.0, 25.0], [290.0, 220.0], [15.0, 230.0]])
    dst = apply_homography(H_TRUE, src)
    fit = dlt_homography(src, dst)
    np.testing.assert_allclose(fit.H, normalized(H_TRUE), atol=1e-9)
    ref, _ = cv2.findHomography(src, dst, 0)
    np.testing.assert_allclose(fit.H, normalized(ref), atol=1e-6)
    assert fit.residuals.max() < 1e-8


def test_least_squares_fit_matches_opencv_on_noisy_points() -> None:
    rng = np.random.default_rng(3)
    src = rng.uniform(0, 320, (30, 2))
    dst = apply_homography(H_TRUE, src) + rng.normal(0, 0.5, (30, 2))
    ours = fit_homography(src, dst)
    ref, _ = cv2.findHomography(src, dst, 0)
    ref_res = np.linalg.norm(apply_homography(ref, src) - dst, axis=1)
    # both minimise the transfer error; ours is at least as good
    assert np.sum(ours.residuals**2) <= np.sum(ref_res**2) * (1 + 1e-6)
    np.testing.assert_allclose(ours.H, normalized(ref), atol=1e-4)


@pytest.mark.parametrize(
    "src",
    [
        [[0, 0], [1, 1], [2, 2], [3, 3]],  # collinear
        [[0, 0], [1, 0], [0, 1], [0, 1]],  # duplicated
        [[0, 0], [1, 0], [2, 0], [0, 1]],  # three of four collinear
    ],
)
def test_degenerate_points_are_rejected(src: list[list[float]]) -> None:
    pts = np.array(src, dtype=float)
    with pytest.raises(DegenerateMarkersError, match="duplicated or collinear"):
        dlt_homography(pts, pts + 1.0)


def test_fewer_than_four_pairs_are_rejected() -> None:
    with pytest.raises(DegenerateMarkersError, match="at least 4"):
        dlt_homography(np.zeros((3, 2)), np.zeros((3, 2)))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=2, max_size=2), st.floats(-0.3, 0.3))
def test_homography_round_trips(shift: list[float], angle: float) -> None:
    c, s = np.cos(angle), np.sin(angle)
    H = np.array([[c, -s, shift[0]], [s, c, shift[1]], [1e-4, 2e-4, 1.0]])
    pts = np.random.default_rng(0).uniform(0, 300, (20, 2))
    back = apply_homography(np.linalg.inv(H), apply_homography(H, pts))
    np.testing.assert_allclose(back, pts, atol=1e-8)
    np.testing.assert_allclose(dlt_homography(pts, apply_homography(H, pts)).H, normalized(H), atol=1e-8)
