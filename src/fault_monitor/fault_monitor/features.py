"""
Per-frame detection features from a run's control-rate series (docs/equations.md 3.3 [proposed]),
pure numpy.

Seed 002 (Bose et al.) classifies 20 Hz frames of a motorway dataset; docs/equations.md 3.3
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
steer_residual                  |delta_f measured - servo model of the command|    rad
torque_residual                 max over wheels |T applied - motor model of T cmd| N m
displacement_divergence         D_F(p, q) of eq 13 [fix] with F = ||.||^2:         m^2
                                ||p - q||^2, p, q consecutive GNSS positions
==============================  =================================================  =======

The two actuator residuals [proposed, beyond the papers] compare what an actuator reports
(ActuatorState: the front road-wheel angle sensor, each in-wheel motor's torque estimate)
with a first-order model of it driven by the command it was given (the vehicle's
``front_steer_tau`` with its ``front_steer_rate_max``, and ``motor_tau``;
:func:`first_order_response`): the classic
actuator-level residual of fault diagnosis. Servo rate limits and the unmodelled inner loop
leave a few mrad during fast steering, which the tree learns to tolerate.

The design model's mismatch grows with the lateral acceleration (tyres leave their linear
range), so ||g_hat|| alone cannot tell a small fault in a gentle turn from a healthy car in
a hard one: the reference lateral acceleration lets the tree set a threshold per regime, and
the 0.5 s mean smooths the sensor noise that the TDE differentiates.
The displacement divergence is eq 13 as reconstructed; on a car at constant speed it is
nearly (v * 0.05 s)^2 whatever the fault, kept because seed 002's tree uses it (the tree's
feature importances show how little it carries here).
"""
from __future__ import annotations

import math
from typing import Final, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fault_monitor.detection import FRAME_PERIOD_S
from ftc_common.filters import lag_gain

FEATURES: Final[tuple[str, ...]] = (
    'abs_lateral_residual', 'abs_heading_error', 'g_hat_norm', 'g_hat_norm_mean',
    'abs_g_hat_sideslip', 'abs_g_hat_yaw', 'abs_yaw_rate_error', 'abs_reference_lateral_accel',
    'output_error_norm', 'steer_residual', 'torque_residual', 'displacement_divergence')
#: The control-rate series :func:`frame_features` needs (name -> shape per sample).
SERIES: Final[dict[str, tuple[int, ...]]] = {
    'lateral_offset': (), 'heading_error': (), 'g_hat': (4,), 'yaw_rate': (), 'speed': (),
    'curvature': (), 'output_error': (3,), 'position': (2,), 'front_steer_measured': (),
    'front_steer_command': (), 'wheel_torque_applied': (4,), 'wheel_torque_command': (4,)}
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


def first_order_response(command: ArrayLike, period: float, tau: float,
                         rate_max: float = math.inf) -> NDArray[np.float64]:
    """
    Output of a first-order lag tau fed with ``command`` held over each period (ZOH): the
    response at sample k to the commands of samples < k, starting at command[0], its change
    per period limited to ``rate_max * period`` (a servo's rate limit). Shape as ``command``
    (per-sample rows for several channels).
    """
    u = np.asarray(command, dtype=float)
    gain = lag_gain(period, tau)      # ftc_common.filters: the stages' lag, plus a rate limit
    step_max = rate_max * period
    y = np.empty_like(u)
    if u.shape[0] == 0:
        return y
    y[0] = u[0]
    for k in range(1, u.shape[0]):
        y[k] = y[k - 1] + np.clip(gain * (u[k - 1] - y[k - 1]), -step_max, step_max)
    return y


class OnlineFeatures:
    """
    The frame features of one run computed sample by sample, as the online detector
    (:mod:`fault_monitor.learned_monitor`) sees its inputs: :meth:`update` takes sample k's
    values (the commands computed at sample k included) and returns the feature row (a tuple
    in :data:`FEATURES` order) when k is a frame sample (k = 0, stride, 2*stride, ...), else
    None. :func:`frame_features` is this class run over a whole series, so the campaigns that
    train the tree and the node that runs it compute the same numbers.

    The lag models start on the first command (y_0 = u_0) and then follow
    :func:`first_order_response`; the g_hat_norm_mean is :func:`causal_mean`'s difference of
    running sums; the first frame's displacement divergence is 0 (no frame before it).
    """

    def __init__(self, period: float, stride: int, steer_tau: float, motor_tau: float,
                 steer_rate_max: float = math.inf) -> None:
        if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
            raise ValueError(f'stride must be an integer >= 1, got {stride!r}')
        self.stride = stride
        self._steer_gain = lag_gain(period, steer_tau)
        self._motor_gain = lag_gain(period, motor_tau)
        self._steer_step = steer_rate_max * period
        self._window = max(1, int(round(MEAN_WINDOW_S / period)))
        self.reset()

    def reset(self) -> None:
        """Forget the run (the next update is sample 0)."""
        self.k = 0
        # running sum of ||g_hat|| after each sample (sums[0] = 0: none yet), the last window+1
        self._sums = [0.0]
        self._steer_model = 0.0
        self._steer_cmd = 0.0
        self._torque_model = [0.0, 0.0, 0.0, 0.0]
        self._torque_cmd = [0.0, 0.0, 0.0, 0.0]
        self._position: tuple[float, float] | None = None

    def update(self, lateral_offset: float, heading_error: float, g_hat: Sequence[float],
               yaw_rate: float, speed: float, curvature: float, output_error: Sequence[float],
               position: Sequence[float], front_steer_measured: float,
               front_steer_command: float, wheel_torque_applied: Sequence[float],
               wheel_torque_command: Sequence[float]) -> tuple[float, ...] | None:
        """Sample k's values (:data:`SERIES` for the meaning of each) -> the frame's feature
        row, or None between frames."""
        k = self.k
        g0, g1, g2, g3 = g_hat
        g_norm = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2 + g3 * g3)
        sums = self._sums
        sums.append(sums[-1] + g_norm)
        if len(sums) > self._window + 1:
            del sums[0]
        # the first-order response at k to the commands of samples < k (y_0 = u_0)
        if k == 0:
            steer = float(front_steer_command)
            torque = [float(u) for u in wheel_torque_command]
        else:
            steer = self._steer_model
            d = self._steer_gain * (self._steer_cmd - steer)
            step = self._steer_step
            steer = steer + (step if d > step else -step if d < -step else d)
            a = self._motor_gain
            torque = [y + a * (u - y) for y, u in zip(self._torque_model, self._torque_cmd)]
        self._steer_model, self._steer_cmd = steer, float(front_steer_command)
        self._torque_model = torque
        self._torque_cmd = [float(u) for u in wheel_torque_command]
        self.k = k + 1
        if k % self.stride:
            return None
        x, y = float(position[0]), float(position[1])
        if self._position is None:
            divergence = 0.0
        else:
            dx, dy = x - self._position[0], y - self._position[1]
            divergence = dx * dx + dy * dy
        self._position = (x, y)
        e0, e1, e2 = output_error
        torque_res = max(abs(float(m) - y) for m, y in zip(wheel_torque_applied, torque))
        return (abs(lateral_offset), abs(heading_error), g_norm,
                (sums[-1] - sums[0]) / (len(sums) - 1), abs(g0), abs(g1),
                abs(yaw_rate - speed * curvature), speed * speed * abs(curvature),
                math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), abs(front_steer_measured - steer),
                torque_res, divergence)


def frame_features(series: Mapping[str, ArrayLike], period: float, stride: int,
                   steer_tau: float, motor_tau: float,
                   steer_rate_max: float = math.inf) -> NDArray[np.float64]:
    """
    Feature matrix (frames, len(FEATURES)) from control-rate series of one run.

    ``series`` holds every key of :data:`SERIES`, one value (row) per control period of
    ``period`` s: the sensed path projection (lateral_offset, heading_error, speed,
    curvature), the IMU yaw_rate, GNSS position, the estimator's g_hat and output_error,
    the actuator-state front_steer_measured and wheel_torque_applied, and the commands
    computed at the same samples (front_steer_command, wheel_torque_command; each acts
    over the following period). Frames are the samples 0, stride, 2*stride, ...: the rows
    :class:`OnlineFeatures` gives, run over the series.
    """
    missing = [k for k in SERIES if k not in series]
    if missing:
        raise ValueError(f'frame_features: missing series {", ".join(missing)}')
    a = {k: np.asarray(series[k], dtype=float) for k in SERIES}
    n = a['lateral_offset'].shape[0]
    bad = [f'{k} {a[k].shape}' for k, shape in SERIES.items() if a[k].shape != (n, *shape)]
    if bad:
        raise ValueError('frame_features: every series needs one value per control period '
                         f'({n}); got {", ".join(bad)}')
    online = OnlineFeatures(period, stride, steer_tau, motor_tau, steer_rate_max)
    update = online.update
    rows = []
    for values in zip(*(a[key].tolist() for key in SERIES)):
        row = update(*values)
        if row is not None:
            rows.append(row)
    return np.array(rows, dtype=float).reshape(len(rows), len(FEATURES))


def frame_labels(frame_times: ArrayLike, onset_s: float | None) -> NDArray[np.bool_]:
    """Label of each frame: the fault is active (t >= onset; faults last to the end)."""
    t = np.asarray(frame_times, dtype=float)
    return np.zeros(t.shape, dtype=bool) if onset_s is None else t >= onset_s


__all__ = ['FEATURES', 'MEAN_WINDOW_S', 'OnlineFeatures', 'SERIES', 'causal_mean', 'first_order_response', 'frame_features', 'frame_labels', 'frame_stride']
