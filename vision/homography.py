"""Plane homographies: the normalised DLT, geometric least squares, and applying one.

A homography H (3, 3) maps a point p to p' with z (p', 1) = H (p, 1) for some
non-zero z (paper 1 eq. 1). It is defined up to scale; :func:`normalized`
picks the representative with unit Frobenius norm and H[2, 2] >= 0 so two
estimates can be compared entry by entry.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from tableclean.errors import DegenerateMarkersError

FloatArray = NDArray[np.float64]

#: Smallest ratio sigma_8 / sigma_1 of the normalised DLT matrix for a well-posed
#: fit: below it the points leave a two-dimensional family of homographies
#: (three of four collinear, duplicates), and the solution is arbitrary.
DEGENERACY_RATIO = 1e-6


class HomographyFit(NamedTuple):
    """A fitted homography and its transfer errors.

    Attributes:
        H: (3, 3) homography, :func:`normalized`.
        residuals: (N,) distance |H(src) - dst| for every point pair [dst units].
        conditioning: sigma_8 / sigma_1 of the normalised DLT matrix; near 0 means
            the points barely fix H.
    """

    H: FloatArray
    residuals: FloatArray
    conditioning: float


def normalized(H: ArrayLike) -> FloatArray:
    """The representative of a homography with unit Frobenius norm and H[2, 2] >= 0.

    Args:
        H: (3, 3) homography, any non-zero scale.

    Returns:
        (3, 3) H / (sign(H[2, 2]) |H|_F).
    """
    arr = np.asarray(H, dtype=float)
    scale = np.linalg.norm(arr)
    sign = -1.0 if arr[2, 2] < 0 else 1.0
    return np.asarray(arr / (sign * scale))


def apply_homography(H: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map points through a homography.

    Args:
        H: (3, 3) homography.
        points: (..., 2) points.

    Returns:
        (..., 2) mapped points; points sent to infinity come back as inf or nan.
    """
    pts = np.asarray(points, dtype=float)
    M = np.asarray(H, dtype=float)
    mapped = pts @ M[:, :2].T + M[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(mapped[..., :2] / mapped[..., 2:3])


def _similarity_normalizer(points: FloatArray) -> FloatArray:
    """Hartley's normalisation: the (3, 3) similarity that moves the centroid to 0
    and the mean distance from it to sqrt(2)."""
    centroid = points.mean(axis=0)
    spread = float(np.mean(np.linalg.norm(points - centroid, axis=1)))
    s = np.sqrt(2.0) / spread if spread > 0 else 1.0
    return np.array([[s, 0.0, -s * centroid[0]], [0.0, s, -s * centroid[1]], [0.0, 0.0, 1.0]])


def dlt_homography(src: ArrayLike, dst: ArrayLike) -> HomographyFit:
    """The normalised direct linear transform (Hartley and Zisserman, alg. 4.2).

    With 4 point pairs in general position it is the exact homography; with more
    it minimises the algebraic error in normalised coordinates.

    Args:
        src: (N, 2) points, N >= 4.
        dst: (N, 2) their images.

    Returns:
        The fit; ``conditioning`` tells how well the points fix H.

    Raises:
        DegenerateMarkersError: fewer than 4 pairs, or a configuration that does not
            fix H (duplicates, three of four collinear, all on one line).
    """
    a, b = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape != b.shape:
        raise DegenerateMarkersError(f"src and dst must both have shape (N, 2); got {a.shape} and {b.shape}")
    if a.shape[0] < 4:
        raise DegenerateMarkersError(f"a homography needs at least 4 point pairs; got {a.shape[0]}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise DegenerateMarkersError("homography points must be finite")
    Ta, Tb = _similarity_normalizer(a), _similarity_normalizer(b)
    an = a @ Ta[:2, :2].T + Ta[:2, 2]
    bn = b @ Tb[:2, :2].T + Tb[:2, 2]
    n = a.shape[0]
    A = np.zeros((2 * n, 9))
    x, y, u, v = an[:, 0], an[:, 1], bn[:, 0], bn[:, 1]
    A[0::2, 0:3] = np.stack([-x, -y, -np.ones(n)], axis=1)
    A[0::2, 6:9] = np.stack([u * x, u * y, u], axis=1)
    A[1::2, 3:6] = np.stack([-x, -y, -np.ones(n)], axis=1)
    A[1::2, 6:9] = np.stack([v * x, v * y, v], axis=1)
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    conditioning = float(s[7] / s[0])
    if conditioning < DEGENERACY_RATIO:
        raise DegenerateMarkersError(
            f"the {n} point pairs do not fix a homography (sigma_8 / sigma_1 = {conditioning:.1e}): "
            "points are duplicated or collinear. Use at least 4 points, no 3 of them on one line."
        )
    Hn = Vt[-1].reshape(3, 3)
    H = normalized(np.linalg.inv(Tb) @ Hn @ Ta)
    residuals = np.linalg.norm(apply_homography(H, a) - b, axis=1)
    return HomographyFit(H, residuals, conditioning)


def fit_homography(src: ArrayLike, dst: ArrayLike) -> HomographyFit:
    """Least-squares homography: the DLT, refined to minimise the transfer error.

    Minimises sum_i |H(src_i) - dst_i|^2 in the units of ``dst`` (pixels of the
    virtual image for G) with scipy's trust-region least squares, starting from
    :func:`dlt_homography`. With exactly 4 pairs the DLT is already exact.

    Args:
        src: (N, 2) points, N >= 4.
        dst: (N, 2) their images.

    Returns:
        The refined fit.
    """
    a, b = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    fit = dlt_homography(a, b)
    if a.shape[0] == 4:
        return fit
    # Refine in the DLT's normalised coordinates, so the 8 free entries are of one scale.
    Ta, Tb = _similarity_normalizer(a), _similarity_normalizer(b)
    an = a @ Ta[:2, :2].T + Ta[:2, 2]
    bn = b @ Tb[:2, :2].T + Tb[:2, 2]
    Hn0 = Tb @ fit.H @ np.linalg.inv(Ta)
    Hn0 = Hn0 / Hn0[2, 2]

    def residual(h: FloatArray) -> FloatArray:
        Hn = np.append(h, 1.0).reshape(3, 3)
        return np.asarray((apply_homography(Hn, an) - bn).ravel())

    solution = least_squares(residual, Hn0.ravel()[:8], method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    Hn = np.append(solution.x, 1.0).reshape(3, 3)
    H = normalized(np.linalg.inv(Tb) @ Hn @ Ta)
    residuals = np.linalg.norm(apply_homography(H, a) - b, axis=1)
    if float(np.sum(residuals**2)) > float(np.sum(fit.residuals**2)):
        return fit
    return HomographyFit(H, residuals, fit.conditioning)
