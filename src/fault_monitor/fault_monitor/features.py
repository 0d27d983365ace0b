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
steer_residual                  |delta_f measured - actuator model of the command| rad
torque_residual                 max over wheels |T reported - model of T cmd|      N m
displacement_divergence         D_F(p, q) of eq 13 [fix] with F = ||.||^2:         m^2
                                ||p - q||^2, p, q consecutive GNSS positions
steer_residual_mean             mean of delta_f measured - model over 0.2 s        rad
g_hat_yaw_mean                  mean of g_hat[1] over 0.2 s                        rad/s^2
torque_residual_mean_<wheel>    mean of T reported - model over 0.2 s, each wheel  N m
torque_residual_mean_max        max over wheels |torque_residual_mean_<wheel>|     N m
steer_residual_gain             sum r m / (sum m^2 + n eps^2) over 0.2 s, r the    -
                                steer residual, m the model angle, eps 5 mrad:
                                a gain error's g - 1 (> 0 gain, < 0 efficiency)
torque_residual_gain            the same for the wheel of torque_residual_mean_max -
                                (eps 30 N m): -1 a dead motor, k - 1 a loss to k
steer_residual_z                steer_residual_mean / (sigma_s / sqrt(n)): in      -
                                standard errors of the mean, sigma_s the noise of
                                the angle sensor estimated online (below)
torque_residual_z               the same for the wheel of torque_residual_mean_max -
                                (sigma_T: that wheel's torque estimate's noise)
==============================  =================================================  =======

The actuator residuals [proposed, beyond the papers] compare what an actuator reports
(ActuatorState: the front road-wheel angle sensor, each in-wheel motor's torque estimate)
with the healthy actuator model driven by the commands it was given
(:class:`ftc_common.actuator_model.ActuatorModel`, the vehicle's servo and motor parameters,
the plant's own model, stepped at ``model_dt``): the classic actuator-level residual of fault
diagnosis. Without a fault the residual is the sensor's noise alone; its 0.2 s means (signed,
so the noise averages out and the sign of the fault stays) see a fault of a few noise
standard deviations, and tell which wheel; the residual "gains" (the least-squares factor of
the model output in the residual) tell a gain from an efficiency loss and a dead motor from a
weak one (the isolation tree reads them, docs/equations.md 3.7). The z features divide the
means by their standard error from the sensor noise measured online, robustly (the median of
the residual's sample-to-sample changes over the last 0.5 s, / (0.6745 sqrt 2): the changes of
white noise have sqrt 2 sigma, a fault's slow deviation barely moves them): one threshold then
fits every noise level, where the means alone need the threshold of the noisiest sensor.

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
from ftc_common.actuator_model import ActuatorModel
from ftc_common.vehicle import VehicleParams
from ftc_common.wheels import WHEELS

FEATURES: Final[tuple[str, ...]] = (
    'abs_lateral_residual', 'abs_heading_error', 'g_hat_norm', 'g_hat_norm_mean',
    'abs_g_hat_sideslip', 'abs_g_hat_yaw', 'abs_yaw_rate_error', 'abs_reference_lateral_accel',
    'output_error_norm', 'steer_residual', 'torque_residual', 'displacement_divergence',
    'steer_residual_mean', 'g_hat_yaw_mean', *(f'torque_residual_mean_{w}' for w in WHEELS),
    'torque_residual_mean_max', 'steer_residual_gain', 'torque_residual_gain',
    'steer_residual_z', 'torque_residual_z')
#: The features the detection tree reads: all but the residual gains, which tell the kind of
#: a fault (the isolation tree reads them) and, near zero steering, carry noise a detector
#: trained to the healthy frames' limit would take for a small gain fault
DETECTION_FEATURES: Final[tuple[str, ...]] = tuple(
    f for f in FEATURES if f not in ('steer_residual_gain', 'torque_residual_gain'))
#: The control-rate series :func:`frame_features` needs (name -> shape per sample).
SERIES: Final[dict[str, tuple[int, ...]]] = {
    'lateral_offset': (), 'heading_error': (), 'g_hat': (4,), 'yaw_rate': (), 'speed': (),
    'curvature': (), 'output_error': (3,), 'position': (2,), 'front_steer_measured': (),
    'front_steer_command': (), 'wheel_torque_applied': (4,), 'wheel_torque_command': (4,)}
#: [s] window of g_hat_norm_mean
MEAN_WINDOW_S: Final[float] = 0.5
#: [s] window of the residual means (steer, g_hat yaw, each wheel's torque) and gains
RESIDUAL_WINDOW_S: Final[float] = 0.2
#: regularisation of the residual gains: [rad] steer angle, [N m] motor torque
#: (the gain of white noise r of std sigma is at most sigma / (2 eps sqrt(n)) off 0, at
#: sum m^2 = n eps^2: 0.034 for the steer angle at 3.5x the campaign noise, 0.05 for a torque)
STEER_GAIN_EPS: Final[float] = 0.005
TORQUE_GAIN_EPS: Final[float] = 30.0
#: [s] window of the online noise estimates of the z features
NOISE_WINDOW_S: Final[float] = 0.5
#: lower bounds of the noise estimates (a noiseless sensor): [rad], [N m]
STEER_NOISE_FLOOR: Final[float] = 1e-5
TORQUE_NOISE_FLOOR: Final[float] = 1e-2
#: median |change| of white noise = this x sigma (0.6745 sqrt 2, the normal's quartile)
_MEDIAN_CHANGE_PER_SIGMA: Final[float] = 0.6744897501960817 * math.sqrt(2.0)
#: [s] default integration step of the actuator model (the simulator's plant step)
MODEL_DT_S: Final[float] = 1e-3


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


class OnlineFeatures:
    """
    The frame features of one run computed sample by sample, as the online detector
    (:mod:`fault_monitor.learned_monitor`) sees its inputs: :meth:`update` takes sample k's
    values (the commands computed at sample k included) and returns the feature row (a tuple
    in :data:`FEATURES` order) when k is a frame sample (k = 0, stride, 2*stride, ...), else
    None. :func:`frame_features` is this class run over a whole series, so the campaigns that
    train the trees and the node that runs them compute the same numbers.

    The actuator model is at sample k the response to the commands of samples < k (from the
    initial state, as the vehicle starts); the means are over the last
    :data:`MEAN_WINDOW_S` / :data:`RESIDUAL_WINDOW_S` (fewer samples at the start); the first
    frame's displacement divergence is 0 (no frame before it).
    """

    def __init__(self, period: float, stride: int, vehicle: VehicleParams,
                 model_dt: float = MODEL_DT_S) -> None:
        if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
            raise ValueError(f'stride must be an integer >= 1, got {stride!r}')
        substeps = int(round(period / model_dt))
        if substeps < 1 or abs(substeps * model_dt - period) > 1e-9:
            raise ValueError(f'the control period {period} s is not a multiple of the actuator '
                             f'model step {model_dt} s')
        self.stride = stride
        self.model = ActuatorModel(vehicle, model_dt, substeps)
        self._window = max(1, int(round(MEAN_WINDOW_S / period)))
        self._res_window = max(1, int(round(RESIDUAL_WINDOW_S / period)))
        self._noise_window = max(2, int(round(NOISE_WINDOW_S / period)))
        self.reset()

    def reset(self) -> None:
        """Forget the run (the next update is sample 0)."""
        self.k = 0
        # running sum of ||g_hat|| after each sample (sums[0] = 0: none yet), the last window+1
        self._sums = [0.0]
        # the last residual-window samples of the summed terms (update) and their sums
        self._recent: list[tuple[float, ...]] = []
        self._window_sums = [0.0] * 16
        # |change| of each residual (steer, 4 torques) from sample to sample, the last
        # noise window's, and the last residuals
        self._changes: list[tuple[float, ...]] = []
        self._last_residuals: tuple[float, ...] | None = None
        self.model.reset()
        self._position: tuple[float, float] | None = None

    def warm(self) -> None:
        self.model.warm()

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
        model = self.model
        steer_res = float(front_steer_measured) - model.front_angle
        t0, t1, t2, t3 = model.torques.tolist()
        m0, m1, m2, m3 = wheel_torque_applied
        a = model.front_angle
        r0, r1, r2, r3 = float(m0) - t0, float(m1) - t1, float(m2) - t2, float(m3) - t3
        # running sums over the residual window of: the residuals (steer, g_hat yaw, four
        # torques), then residual x model and model^2 (steer, then each wheel) for the gains
        row = (steer_res, float(g1), r0, r1, r2, r3, steer_res * a, a * a, r0 * t0, t0 * t0,
               r1 * t1, t1 * t1, r2 * t2, t2 * t2, r3 * t3, t3 * t3)
        recent = self._recent
        recent.append(row)
        window = self._window_sums
        if len(recent) > self._res_window:
            old = recent.pop(0)
            self._window_sums = [w + v - o for w, v, o in zip(window, row, old)]
        else:
            self._window_sums = [w + v for w, v in zip(window, row)]
        last = self._last_residuals
        if last is not None:
            changes = self._changes
            changes.append((abs(steer_res - last[0]), abs(r0 - last[1]), abs(r1 - last[2]),
                            abs(r2 - last[3]), abs(r3 - last[4])))
            if len(changes) > self._noise_window - 1:
                del changes[0]
        self._last_residuals = (steer_res, r0, r1, r2, r3)
        model.step(front_steer_command, wheel_torque_command)   # acts over the coming period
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
        n = len(recent)
        w = self._window_sums
        means = [v / n for v in w[:6]]
        torque_means = means[2:]
        worst = max(range(4), key=lambda i: abs(torque_means[i]))
        steer_gain = w[6] / (w[7] + n * STEER_GAIN_EPS * STEER_GAIN_EPS)
        torque_gain = w[8 + 2 * worst] / (w[9 + 2 * worst] + n * TORQUE_GAIN_EPS * TORQUE_GAIN_EPS)
        changes = self._changes
        if changes:
            steer_noise = max(_median([c[0] for c in changes]) / _MEDIAN_CHANGE_PER_SIGMA,
                              STEER_NOISE_FLOOR)
            torque_noise = max(_median([c[1 + worst] for c in changes])
                               / _MEDIAN_CHANGE_PER_SIGMA, TORQUE_NOISE_FLOOR)
        else:
            steer_noise, torque_noise = STEER_NOISE_FLOOR, TORQUE_NOISE_FLOOR
        root_n = math.sqrt(n)
        return (abs(lateral_offset), abs(heading_error), g_norm,
                (sums[-1] - sums[0]) / (len(sums) - 1), abs(g0), abs(g1),
                abs(yaw_rate - speed * curvature), speed * speed * abs(curvature),
                math.sqrt(e0 * e0 + e1 * e1 + e2 * e2), abs(steer_res),
                max(abs(r0), abs(r1), abs(r2), abs(r3)), divergence,
                means[0], means[1], *torque_means, abs(torque_means[worst]), steer_gain,
                torque_gain, means[0] * root_n / steer_noise,
                torque_means[worst] * root_n / torque_noise)


def _median(values: list[float]) -> float:
    v = sorted(values)
    m = len(v) // 2
    return v[m] if len(v) % 2 else 0.5 * (v[m - 1] + v[m])


def frame_features(series: Mapping[str, ArrayLike], period: float, stride: int,
                   vehicle: VehicleParams, model_dt: float = MODEL_DT_S) -> NDArray[np.float64]:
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
    online = OnlineFeatures(period, stride, vehicle, model_dt)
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


__all__ = ['DETECTION_FEATURES', 'FEATURES', 'MEAN_WINDOW_S', 'MODEL_DT_S', 'NOISE_WINDOW_S', 'RESIDUAL_WINDOW_S', 'OnlineFeatures', 'SERIES', 'causal_mean', 'frame_features', 'frame_labels', 'frame_stride']
