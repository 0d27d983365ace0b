"""
Per-frame detection features from a run's control-rate series (EQUATIONS.md 3.3 [proposed]),
pure numpy.

Seed 002 (Bose et al.) classifies 20 Hz frames of a motorway dataset; EQUATIONS.md 3.3
replaces its image features by residual features of our closed loop, one frame = one 20 Hz
sample (every ``round(0.05 / period)``-th control period), label = fault active:

==============================  =================================================  =======
name                            value at the frame                                 unit
==============================  =================================================  =======
abs_lateral_residual            |r| = |e| of the sensed path projection (2.2)      m
abs_heading_error               |psi| of the sensed path projection                rad
g_hat_norm                      ||g_hat||, the time-delay fault estimate (1.6)     x_dot
g_hat_norm_mean                 ||g_hat|| averaged over the last 0.5 s (causal)    x_dot
abs_g_hat_sideslip              |g_hat[0]| (beta_dot channel)                      rad/s
abs_g_hat_yaw                   |g_hat[1]| (gamma_dot channel)                     rad/s^2
abs_yaw_rate_error              |gamma - vx*rho|: IMU yaw rate vs the path's       rad/s
abs_reference_lateral_accel     vx^2 |rho|: how hard the path turns                m/s^2
output_error_norm               ||y - C x_hat||, the SMO's output error (1.5)      mixed
displacement_divergence         D_F(p, q) of eq 13 [fix] with F = ||.||^2:         m^2
                                ||p - q||^2, p, q consecutive GNSS positions
==============================  =================================================  =======

The design model's mismatch grows with the lateral acceleration (tyres leave their linear
range), so ||g_hat|| alone cannot tell a small fault in a gentle turn from a healthy car in
a hard one: the reference lateral acceleration lets the tree set a threshold per regime, and
the 0.5 s mean smooths the sensor noise that the TDE differentiates.
The displacement divergence is eq 13 as reconstructed; on a car at constant speed it is
nearly (v * 0.05 s)^2 whatever the fault, kept because seed 002's tree uses it (the tree's
feature importances show how little it carries here).
"""
from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fault_monitor.detection import FRAME_PERIOD_S

FEATURES: Final[tuple[str, ...]] = (
    'abs_lateral_residual', 'abs_heading_error', 'g_hat_norm', 'g_hat_norm_mean',
    'abs_g_hat_sideslip', 'abs_g_hat_yaw', 'abs_yaw_rate_error', 'abs_reference_lateral_accel',
    'output_error_norm', 'displacement_divergence')
#: [s] window of g_hat_norm_mean
MEAN_WINDOW_S: Final[float] = 0.5


def frame_stride(period: float, frame_period: float = FRAME_PERIOD_S) -> int:
    """Control periods per frame (frame_period must be a multiple of the control period)."""
    stride = int(round(frame_period / period))
    if stride < 1 or abs(stride * period - frame_period) > 1e-9:
        raise ValueError(f'frame period {frame_period} s is not a multiple of the control '
                         f'period {period} s')
    return stride


def causal_mean(values: ArrayLike, window: int) -> NDArray[np.float64]:
    """Mean of the last ``window`` samples at each sample (fewer at the start)."""
    v = np.asarray(values, dtype=float)
    c = np.concatenate(([0.0], np.cumsum(v)))
    k = np.arange(1, v.size + 1)
    lo = np.maximum(k - window, 0)
    return (c[k] - c[lo]) / (k - lo)


def frame_features(lateral_offset: ArrayLike, heading_error: ArrayLike, g_hat: ArrayLike,
                   yaw_rate: ArrayLike, speed: ArrayLike, curvature: ArrayLike,
                   output_error: ArrayLike, position: ArrayLike, period: float,
                   stride: int) -> NDArray[np.float64]:
    """
    Feature matrix (frames, len(FEATURES)) from control-rate series of one run.

    Every argument is one value per control period of ``period`` s (``g_hat``: (n, 4),
    ``output_error``: (n, 3), ``position``: (n, 2) x, y); frames are the samples 0, stride,
    2*stride, ... The first frame's displacement divergence is that of the second (no frame
    before it).
    """
    cols = [np.asarray(a, dtype=float) for a in (lateral_offset, heading_error, yaw_rate,
                                                 speed, curvature)]
    g = np.asarray(g_hat, dtype=float)
    oe = np.asarray(output_error, dtype=float)
    p = np.asarray(position, dtype=float)
    n = cols[0].size
    if any(c.shape != (n,) for c in cols) or g.shape != (n, 4) or oe.shape != (n, 3) \
            or p.shape != (n, 2):
        raise ValueError('frame_features: every series needs one value per control period '
                         f'({n}; g_hat ({n}, 4), output_error ({n}, 3), position ({n}, 2)); got '
                         f'{[c.shape for c in cols]}, {g.shape}, {oe.shape}, {p.shape}')
    g_norm = np.linalg.norm(g, axis=1)
    g_mean = causal_mean(g_norm, max(1, int(round(MEAN_WINDOW_S / period))))
    e, psi, gamma, vx, rho = (c[::stride] for c in cols)
    q = p[::stride]
    d = np.sum(np.diff(q, axis=0) ** 2, axis=1)
    divergence = np.concatenate((d[:1], d)) if d.size else np.zeros(q.shape[0])
    gs = g[::stride]
    return np.column_stack((
        np.abs(e), np.abs(psi), g_norm[::stride], g_mean[::stride], np.abs(gs[:, 0]),
        np.abs(gs[:, 1]), np.abs(gamma - vx * rho), vx ** 2 * np.abs(rho),
        np.linalg.norm(oe[::stride], axis=1), divergence))


def frame_labels(frame_times: ArrayLike, onset_s: float | None) -> NDArray[np.bool_]:
    """Label of each frame: the fault is active (t >= onset; faults last to the end)."""
    t = np.asarray(frame_times, dtype=float)
    return np.zeros(t.shape, dtype=bool) if onset_s is None else t >= onset_s


__all__ = ['FEATURES', 'MEAN_WINDOW_S', 'causal_mean', 'frame_features', 'frame_labels', 'frame_stride']
