"""Input checks shared by the public entry points of tableclean.learning.

Every check raises :class:`~tableclean.errors.LearningInputError` (or its
subclass :class:`~tableclean.errors.CovarianceError`) with a message that
says what was expected, what was got, and what to do. Only entry points call
these; inside the package, typed values are trusted.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import CovarianceError, LearningInputError

ArrayOrTensor = NDArray[np.floating] | torch.Tensor


def _shape_text(shape: Sequence[int | str]) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def check_shape(name: str, value: ArrayOrTensor, expected: Sequence[int | str]) -> dict[str, int]:
    """Check that ``value`` has the shape ``expected``, whose strings name free sizes.

    A size named twice must agree. Returns the sizes bound to the names.
    """
    shape = tuple(value.shape)
    bound: dict[str, int] = {}
    ok = len(shape) == len(expected)
    if ok:
        for got, want in zip(shape, expected, strict=True):
            if isinstance(want, str):
                if bound.setdefault(want, got) != got:
                    ok = False
            elif got != want:
                ok = False
    if not ok:
        raise LearningInputError(
            f"{name} must have shape {_shape_text(expected)}, got {_shape_text(shape)}; "
            "reshape it before the call"
        )
    return bound


def check_finite(name: str, value: ArrayOrTensor) -> None:
    """Raise if ``value`` holds NaN or infinity."""
    finite = (
        bool(torch.isfinite(value).all())
        if isinstance(value, torch.Tensor)
        else bool(np.isfinite(value).all())
    )
    if not finite:
        raise LearningInputError(f"{name} must be finite, got NaN or infinite entries; clean the data first")


def check_floating_tensor(name: str, value: object) -> torch.Tensor:
    """Return ``value`` if it is a floating-point torch tensor; raise otherwise."""
    if not isinstance(value, torch.Tensor):
        raise LearningInputError(f"{name} must be a torch.Tensor, got {type(value).__name__}")
    if not value.is_floating_point():
        raise LearningInputError(
            f"{name} must have a floating dtype (float32 or float64), got {value.dtype}; "
            "convert it with .to(torch.float64) or .float()"
        )
    return value


def as_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Convert ``value`` to a float64 numpy array; integer, bool or object input is refused."""
    array = np.asarray(value)
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise LearningInputError(
            f"{name} must hold real numbers, got dtype {array.dtype}; pass a float array"
        )
    return array.astype(np.float64)


def check_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Like :func:`as_float_array`, and also refuse non-finite entries."""
    array = as_float_array(name, value)
    check_finite(name, array)
    return array


def check_query_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Query points must be floating-point (times are not sample indices), finite, and 1-D or 2-D."""
    array = np.asarray(value)
    if not np.issubdtype(array.dtype, np.floating):
        raise LearningInputError(
            f"{name} must have a floating dtype, got {array.dtype}; pass times as floats, e.g. "
            "np.arange(N, dtype=float)"
        )
    if array.ndim not in (1, 2):
        raise LearningInputError(f"{name} must have shape (N,) or (N, D_in), got {_shape_text(array.shape)}")
    check_finite(name, array)
    return array.astype(np.float64)


def check_positive_int(name: str, value: int, minimum: int = 1) -> int:
    """Raise unless ``value`` is an int of at least ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise LearningInputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_positive(name: str, value: float) -> float:
    """Raise unless ``value`` is a finite number > 0."""
    if not np.isfinite(value) or value <= 0.0:
        raise LearningInputError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def check_priors(priors: ArrayLike, n_components: int) -> NDArray[np.float64]:
    """Priors must be K finite positive weights; they are returned normalised to sum 1."""
    array = check_float_array("priors", priors)
    check_shape("priors", array, (n_components,))
    if np.any(array <= 0.0):
        raise LearningInputError(f"priors must all be > 0, got {array}; drop empty components")
    return (array / array.sum()).astype(np.float64)


def cholesky_of_covariances(name: str, covariances: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower Cholesky factors of covariances (..., D, D); raise unless each is symmetric positive definite."""
    scale = np.maximum(np.abs(covariances).max(axis=(-2, -1), keepdims=True), np.finfo(float).tiny)
    if not np.allclose(covariances / scale, np.swapaxes(covariances, -1, -2) / scale, rtol=0.0, atol=1e-10):
        raise CovarianceError(f"{name} must be symmetric; symmetrise it with (S + S.T) / 2")
    try:
        return np.linalg.cholesky(covariances).astype(np.float64)
    except np.linalg.LinAlgError:
        eig = np.linalg.eigvalsh(covariances).min()
        raise CovarianceError(
            f"{name} must be positive definite, got a smallest eigenvalue of {eig:.3g}; "
            "add a small multiple of the identity (covariance regularisation)"
        ) from None
