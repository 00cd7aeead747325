"""Confidence intervals of the experiment's tables: the t interval and the percentile bootstrap.

The error means (non-negative) get percentile-bootstrap intervals, which stay within the range of
the per-run values and so never go negative; paired differences (which may be negative) keep the
t interval.  Resampling is seeded, so the same rows always give the same interval.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _values_and_mean(values: Sequence[float] | FloatArray) -> tuple[FloatArray, float]:
    """The values as a float array and their mean (NaN for none)."""
    x = np.asarray(values, dtype=float)
    return x, float(x.mean()) if x.size else math.nan


def t_ci95(values: Sequence[float] | FloatArray) -> tuple[float, float, float]:
    """Mean and 95 % t-interval of ``values`` (independent per-run numbers).

    Returns:
        ``(mean, low, high)``; the bounds are NaN for fewer than two values.
    """
    from scipy import stats

    x, m = _values_and_mean(values)
    if x.size < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return m, m - half, m + half


#: Resamples of :func:`bootstrap_ci95`.
BOOTSTRAP_RESAMPLES = 2000


#: Seed of the Generator of :func:`bootstrap_ci95` (fixed: the interval is a function of the data).
BOOTSTRAP_SEED = 20140601


def bootstrap_ci95(values: Sequence[float] | FloatArray, *, resamples: int = BOOTSTRAP_RESAMPLES,
                   seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """Mean and 95 % percentile bootstrap interval of the mean of ``values`` (per-run numbers).

    The runs are resampled with replacement ``resamples`` times by a
    ``numpy.random.default_rng(seed)`` Generator; the bounds are the 2.5 and 97.5 percentiles
    of the resampled means.  Every resampled mean lies within ``[min(values), max(values)]``,
    so the interval of a non-negative error never goes below 0, and the result is
    deterministic.

    Args:
        values: Independent per-run numbers.
        resamples: Number of bootstrap resamples.
        seed: Seed of the resampling Generator.

    Returns:
        ``(mean, low, high)``; the bounds are NaN for fewer than two values.
    """
    x, m = _values_and_mean(values)
    if x.size < 2:
        return m, math.nan, math.nan
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(resamples, x.size))
    means = x[idx].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return m, float(lo), float(hi)


def bootstrap_band95(samples: FloatArray, *, resamples: int = BOOTSTRAP_RESAMPLES,
                     seed: int = BOOTSTRAP_SEED) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per column, the mean over rows and its 95 % percentile bootstrap band (batched).

    The same resamples of the rows (runs) serve every column (frame): resample counts ``W``
    (resamples, runs) from a ``numpy.random.default_rng(seed)`` Generator, resampled means
    ``W @ x / W @ finite`` (non-finite entries left out), then the 2.5 and 97.5 percentiles.

    Args:
        samples: Shape (runs, frames), e.g. each run's error at each frame.
        resamples: Number of bootstrap resamples.
        seed: Seed of the resampling Generator.

    Returns:
        ``(mean, low, high)``, each shape (frames,); the band is NaN with fewer than two runs.
    """
    x = np.asarray(samples, dtype=float)
    ok = np.isfinite(x)
    xz = np.where(ok, x, 0.0)
    n_ok = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = xz.sum(axis=0) / n_ok
        nan = np.full(x.shape[1], math.nan)
        if x.shape[0] < 2:
            return mean, nan, nan.copy()
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, x.shape[0], size=(resamples, x.shape[0]))
        w = np.zeros((resamples, x.shape[0]))
        np.add.at(w, (np.arange(resamples)[:, None], idx), 1.0)
        means = (w @ xz) / (w @ ok.astype(float))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # frames no run has: NaN
            lo, hi = np.nanpercentile(means, [2.5, 97.5], axis=0)
    return mean, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
