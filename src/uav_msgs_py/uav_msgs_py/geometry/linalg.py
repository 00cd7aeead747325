"""numpy.linalg's Cholesky factor, inverse and solve of small stacked float64 matrices, without its per-call checks.

The per-frame paths factor and invert a few 2x2 to 4x4 matrices at a time, where
``np.linalg``'s wrappers (array conversion, type dispatch, the result's cast) cost several times
the LAPACK call itself.  These call the same LAPACK gufuncs ``np.linalg`` calls, under the same
floating-point error state, so their results are ``np.linalg``'s to the bit and a failure raises
the same :class:`numpy.linalg.LinAlgError`; they take float64 arrays of shape (..., k, k) only.
"""

from __future__ import annotations

from typing import Any, NoReturn

import numpy as np
from numpy.linalg import LinAlgError
from numpy.typing import NDArray

_gufuncs: Any
try:  # the gufuncs behind np.linalg (private, present in numpy 1.x and 2.x)
    from numpy.linalg import _umath_linalg as _gufuncs
except ImportError:  # pragma: no cover - another numpy: its public functions, same numbers
    _gufuncs = None
if _gufuncs is not None and not all(hasattr(_gufuncs, f) for f in ("cholesky_lo", "inv", "solve")):
    _gufuncs = None  # pragma: no cover - a numpy whose gufuncs are named otherwise

FloatArray = NDArray[np.float64]


def _not_positive_definite(*_: Any) -> NoReturn:
    raise LinAlgError("Matrix is not positive definite")


def _singular(*_: Any) -> NoReturn:
    raise LinAlgError("Singular matrix")


def cholesky(a: FloatArray) -> FloatArray:
    """``np.linalg.cholesky(a)`` (the lower factor) of float64 matrices (..., k, k).

    Args:
        a: symmetric positive definite float64 matrices (..., k, k).

    Returns:
        Their lower Cholesky factors (..., k, k).

    Raises:
        numpy.linalg.LinAlgError: when a matrix is not positive definite.
    """
    if _gufuncs is None:  # pragma: no cover
        return np.asarray(np.linalg.cholesky(a), dtype=np.float64)
    with np.errstate(call=_not_positive_definite, invalid="call", over="ignore", divide="ignore", under="ignore"):
        out: FloatArray = _gufuncs.cholesky_lo(a, signature="d->d")
    return out


def inv(a: FloatArray) -> FloatArray:
    """``np.linalg.inv(a)`` of float64 matrices (..., k, k).

    Args:
        a: float64 matrices (..., k, k).

    Returns:
        Their inverses (..., k, k).

    Raises:
        numpy.linalg.LinAlgError: when a matrix is singular.
    """
    if _gufuncs is None:  # pragma: no cover
        return np.asarray(np.linalg.inv(a), dtype=np.float64)
    with np.errstate(call=_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        out: FloatArray = _gufuncs.inv(a, signature="d->d")
    return out


def solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """``np.linalg.solve(a, b)`` of float64 matrices (..., k, k) and right-hand sides (..., k, m).

    Args:
        a: float64 matrices (..., k, k).
        b: float64 right-hand sides (..., k, m).

    Returns:
        ``x`` with ``a x = b`` (..., k, m).

    Raises:
        numpy.linalg.LinAlgError: when a matrix is singular.
    """
    if _gufuncs is None:  # pragma: no cover
        return np.asarray(np.linalg.solve(a, b), dtype=np.float64)
    with np.errstate(call=_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        out: FloatArray = _gufuncs.solve(a, b, signature="dd->d")
    return out
