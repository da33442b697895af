"""Statistics of docs/SPEC.md §3.6: curve AUC and final value, bootstrap confidence intervals, Welch's t-test."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats as sps

FINAL_FRACTION = 0.1


def curve_auc(values: Sequence[float]) -> float:
    """Mean evaluation value over the whole learning curve."""
    values = np.asarray(values, dtype=float)
    return float(np.nanmean(values)) if values.size else math.nan


def curve_final(values: Sequence[float]) -> float:
    """Mean of the last 10% of the evaluations (at least the last one)."""
    values = np.asarray(values, dtype=float)
    if not values.size:
        return math.nan
    k = max(1, int(math.ceil(FINAL_FRACTION * values.size)))
    return float(np.nanmean(values[-k:]))


def bootstrap_ci(values: Sequence[float], level: float = 0.95, resamples: int = 10_000,
                 seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the sample mean with a percentile bootstrap CI of the mean."""
    x = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    if x.size == 1:
        return float(x[0]), float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    alpha = (1 - level) / 2
    return float(x.mean()), float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha))


def bootstrap_curve(curves: np.ndarray, level: float = 0.95, resamples: int = 2_000, seed: int = 0):
    """Pointwise mean and bootstrap CI over seeds of curves [seeds, points]; returns (mean, low, high) arrays."""
    curves = np.asarray(curves, dtype=float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, curves.shape[0], size=(resamples, curves.shape[0]))
    means = np.nanmean(curves[idx], axis=1)  # [resamples, points]
    alpha = (1 - level) / 2
    return np.nanmean(curves, 0), np.nanquantile(means, alpha, 0), np.nanquantile(means, 1 - alpha, 0)


def welch_test(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Two-sided Welch t-test; returns (t, p). NaN when either side has fewer than two values."""
    a = np.asarray([v for v in a if not math.isnan(v)], dtype=float)
    b = np.asarray([v for v in b if not math.isnan(v)], dtype=float)
    if a.size < 2 or b.size < 2:
        return math.nan, math.nan
    if np.all(a == a[0]) and np.all(b == b[0]):
        return (0.0, 1.0) if a[0] == b[0] else (math.copysign(math.inf, a[0] - b[0]), 0.0)
    with warnings.catch_warnings():  # near-identical samples only cost precision, which p already reflects
        warnings.simplefilter("ignore", RuntimeWarning)
        t, p = sps.ttest_ind(a, b, equal_var=False)
    return float(t), float(p)
