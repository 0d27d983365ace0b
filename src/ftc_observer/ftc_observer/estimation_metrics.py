"""
Accuracy metrics of an estimated time series against its truth (pure numpy, no ROS).

Used by the observer tests and reusable by the run metrics. Both series are sampled on the
same uniform time grid (one sample per control period).

* :func:`rms_error`: sqrt(mean((estimate - truth)^2)), in the series' unit.
* :func:`correlation`: Pearson correlation coefficient in [-1, 1].
* :func:`estimate_lag_s`: the time shift tau that maximises the Pearson correlation between
  estimate(t) and truth(t - tau) over their overlap, searched for |tau| <= max_lag_s on the
  sample grid and refined to sub-sample resolution by a parabola through the peak and its
  two neighbours. tau > 0: the estimate LAGS the truth (it reproduces the truth tau seconds
  late); tau < 0: it leads. This is the "delay of about 0.12 s" of seed 000 Fig 4(a) in
  measurable form.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _pair(estimate: ArrayLike, truth: ArrayLike) -> tuple[FloatArray, FloatArray]:
    a = np.asarray(estimate, dtype=float).reshape(-1)
    b = np.asarray(truth, dtype=float).reshape(-1)
    if a.shape != b.shape:
        raise ValueError(f'estimate and truth differ in length: {a.size} vs {b.size}')
    if a.size == 0:
        raise ValueError('empty series')
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError('series must be finite')
    return a, b


def rms_error(estimate: ArrayLike, truth: ArrayLike) -> float:
    """Root-mean-square of estimate - truth (same unit as the series)."""
    a, b = _pair(estimate, truth)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def correlation(estimate: ArrayLike, truth: ArrayLike) -> float:
    """Pearson correlation coefficient; ValueError if either series is constant."""
    a, b = _pair(estimate, truth)
    a = a - a.mean()
    b = b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    if den == 0.0:
        raise ValueError('correlation of a constant series is undefined')
    return float(a @ b) / den


def lagged_correlation(estimate: ArrayLike, truth: ArrayLike, shift: int) -> float:
    """Pearson correlation of estimate[k] with truth[k - shift] over their overlap."""
    a, b = _pair(estimate, truth)
    n = a.size
    if abs(shift) >= n - 1:
        raise ValueError(f'shift {shift} leaves fewer than 2 overlapping samples of {n}')
    if shift >= 0:
        return correlation(a[shift:], b[:n - shift])
    return correlation(a[:n + shift], b[-shift:])


def estimate_lag_s(t: ArrayLike, estimate: ArrayLike, truth: ArrayLike,
                   max_lag_s: float) -> float:
    """
    Delay [s] of ``estimate`` behind ``truth``: argmax of the lagged Pearson correlation.

    :param t: sample times [s], uniform (checked to 1e-6 relative)
    :param estimate: estimated series, same length as t
    :param truth: true series, same length as t
    :param max_lag_s: search range |tau| <= max_lag_s [s]
    :return: tau [s], > 0 when the estimate is late; refined by a parabola through the
        correlation peak (a peak at the edge of the range is returned unrefined)
    """
    a, b = _pair(estimate, truth)
    times = np.asarray(t, dtype=float).reshape(-1)
    if times.shape != a.shape or times.size < 3:
        raise ValueError('t must have the same length as the series (>= 3 samples)')
    steps = np.diff(times)
    dt = float(np.mean(steps))
    if dt <= 0.0 or np.max(np.abs(steps - dt)) > 1e-6 * dt:
        raise ValueError('t must be uniformly increasing')
    k_max = int(math.floor(max_lag_s / dt + 1e-9))
    if k_max < 1 or k_max >= a.size - 2:
        raise ValueError(f'max_lag_s = {max_lag_s} s must span 1 to n - 3 samples of {dt} s')
    shifts = np.arange(-k_max, k_max + 1)
    rho = np.array([lagged_correlation(a, b, int(k)) for k in shifts])
    i = int(np.argmax(rho))
    offset = 0.0
    if 0 < i < rho.size - 1:
        left, mid, right = rho[i - 1], rho[i], rho[i + 1]
        curvature = left - 2.0 * mid + right
        if curvature < 0.0:
            offset = 0.5 * (left - right) / curvature
    return float((shifts[i] + offset) * dt)


__all__ = ['correlation', 'estimate_lag_s', 'lagged_correlation', 'rms_error']
