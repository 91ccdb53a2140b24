"""The G correction of paper 1 eq. 4: z X'_v = G H X_r.

H (eqs. 1-3) is exact only for perfect kinematics and a perfect K. The real
robot has camera-calibration errors and constant kinematic errors, so a marker
whose 3-D position X' the hand measures (forward kinematics, with its errors)
appears in the H-warped image at X_v, not at its eq. 3 position X'_v. G is the
homography that maps every X_v onto X'_v; because the errors it absorbs are
constant, it is computed once and kept for every posture q.

With exactly four markers G is the exact homography of the four pairs. With
more markers, or several views (each with its own H(q)), G is the least-squares
fit of the transfer error |G X_v - X'_v| [virtual px] over the inliers, found by
RANSAC: every 4-pair sample (all of them when there are at most
``max_samples``, otherwise a seeded random draw) gives a candidate G; the one
with the most pairs within ``inlier_threshold`` wins, and it must win at least
one pair beyond its own four; then least squares on its inliers, re-selecting
inliers until they no longer change.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import CalibrationError, DegenerateMarkersError
from tableclean.vision.homography import apply_homography, dlt_homography, fit_homography, normalized

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GCorrectionConfig:
    """Settings of :func:`fit_g_correction`.

    Attributes:
        inlier_threshold: largest transfer error of an inlier [virtual px]; 3 px
            is 12.5 mm on the table, several times the residual that constant
            errors leave, far below a misplaced or misdetected marker.
        max_samples: RANSAC samples; when there are fewer 4-subsets, all are tried.
        refits: most rounds of least squares and inlier re-selection.
        seed: seed of the random sampling.
    """

    inlier_threshold: float = 3.0
    max_samples: int = 500
    refits: int = 5
    seed: int = 0


class GCorrection(NamedTuple):
    """A fitted G and the marker errors before and after it.

    Attributes:
        G: (3, 3) the eq. 4 correction, G[2, 2] = 1.
        inliers: (M,) which observations the fit kept.
        error_before: (M,) |X_v - X'_v| per observation [virtual px].
        error_after: (M,) |G X_v - X'_v| per observation [virtual px].
    """

    G: FloatArray
    inliers: NDArray[np.bool_]
    error_before: FloatArray
    error_after: FloatArray

    @property
    def mean_before(self) -> float:
        """Mean error of the inliers before G [virtual px]."""
        return float(np.mean(self.error_before[self.inliers]))

    @property
    def mean_after(self) -> float:
        """Mean error of the inliers after G [virtual px]."""
        return float(np.mean(self.error_after[self.inliers]))


def _scaled(G: FloatArray) -> FloatArray:
    return np.asarray(G / G[2, 2]) if abs(G[2, 2]) > 1e-12 else np.asarray(normalized(G))


def fit_g_correction(
    warped: ArrayLike, target: ArrayLike, config: GCorrectionConfig | None = None
) -> GCorrection:
    """Fit G so that G X_v = X'_v (paper 1 eq. 4), robust to outliers.

    Args:
        warped: (M, 2) X_v, the H-warped marker pixels [virtual px]; M >= 4, rows
            from any number of views.
        target: (M, 2) X'_v, the eq. 3 pixels of the hand-measured marker positions.
        config: RANSAC and least-squares settings.

    Returns:
        G and the errors before and after.

    Raises:
        DegenerateMarkersError: fewer than 4 pairs, or pairs that do not fix G.
        CalibrationError: with more than 4 pairs, no 5 agree within the inlier threshold.
    """
    cfg = config or GCorrectionConfig()
    src, dst = np.asarray(warped, dtype=float), np.asarray(target, dtype=float)
    if src.ndim != 2 or src.shape[1] != 2 or src.shape != dst.shape:
        raise DegenerateMarkersError(
            f"warped and target must both be (M, 2); got {src.shape} and {dst.shape}"
        )
    m = src.shape[0]
    if m < 4:
        raise DegenerateMarkersError(f"G needs at least 4 marker observations; got {m}")
    before = np.linalg.norm(src - dst, axis=1)
    if m == 4:
        G = _scaled(dlt_homography(src, dst).H)
        after = np.linalg.norm(apply_homography(G, src) - dst, axis=1)
        return GCorrection(G, np.ones(4, dtype=bool), before, after)

    # RANSAC over minimal samples
    n_subsets = math.comb(m, 4)
    if n_subsets <= cfg.max_samples:
        samples: list[tuple[int, ...]] = list(itertools.combinations(range(m), 4))
    else:
        rng = np.random.default_rng(cfg.seed)
        samples = [tuple(int(i) for i in rng.choice(m, 4, replace=False)) for _ in range(cfg.max_samples)]
    best: tuple[int, float] = (0, math.inf)
    best_inliers: NDArray[np.bool_] | None = None
    for sample in samples:
        idx = list(sample)
        try:
            candidate = dlt_homography(src[idx], dst[idx]).H
        except DegenerateMarkersError:
            continue
        residual = np.linalg.norm(apply_homography(candidate, src) - dst, axis=1)
        inliers = residual < cfg.inlier_threshold
        score = (int(inliers.sum()), float(np.sum(residual[inliers] ** 2)))
        if score[0] > best[0] or (score[0] == best[0] and score[1] < best[1]):
            best, best_inliers = score, inliers
    if best_inliers is None:
        # every sample degenerate: let the full fit report why
        dlt_homography(src, dst)
        raise DegenerateMarkersError("no 4 of the markers are in general position; G is undetermined")
    # A sample always fits its own 4 pairs; only a fifth pair that agrees is evidence.
    if best[0] < 5:
        raise CalibrationError(
            f"no 5 marker observations agree on one G within {cfg.inlier_threshold} px "
            f"(best consensus: {best[0]} of {m}), so outliers cannot be told apart. "
            "Check the marker positions and the table height, or add markers."
        )

    inliers = best_inliers
    G = np.eye(3)
    for _ in range(max(1, cfg.refits)):
        G = _scaled(fit_homography(src[inliers], dst[inliers]).H)
        residual = np.linalg.norm(apply_homography(G, src) - dst, axis=1)
        updated = residual < cfg.inlier_threshold
        if updated.sum() < 4 or np.array_equal(updated, inliers):
            break
        inliers = updated
    after = np.linalg.norm(apply_homography(G, src) - dst, axis=1)
    return GCorrection(G, inliers.copy(), before, after)
