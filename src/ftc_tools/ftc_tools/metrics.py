"""
Path-following metrics of one run, computed from its time series (pure numpy, no ROS).

Used for each run's ``metrics.json`` and by the offline tools. The series are the ground
truth sampled at the control period (uniform sampling, so RMS is the plain sample RMS).

Definitions (docs/equations.md section 0 conventions, angles reported in degrees):

* lateral offset e [m], heading error psi [rad], sideslip beta [rad], yaw rate r [rad/s]
  (seed 000 eqs 8-11); yaw-rate error r - r_ref with r_ref = vx*rho (docs/equations.md 1.7);
* road-exit check (docs/equations.md 2.2): the car has left its lane when
  |e| > (W_lane - W_veh)/2, i.e. the CG is further off the lane centre than the clearance
  of a centred car; ``left_lane_time_s`` is the first sample time where that holds.

Non-finite samples are ignored channel by channel and counted in ``nan_samples`` (number of
time samples with at least one non-finite value). A metric with no finite sample is None.
Every returned value is a plain Python bool, int, float (finite), str or None, so the dict
goes through ``json.dumps`` as is.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Optional, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
MetricValue = Union[float, int, bool, str, None]


@dataclass(frozen=True)
class RunSeries:
    """
    Time series of one run, one sample per control period (all the same length).

    t [s]; lateral_offset [m] (true, > 0 left of the path); heading_error [rad] (vehicle -
    path tangent); sideslip [rad] (true); yaw_rate [rad/s]; reference_yaw_rate [rad/s]
    (vx*rho) or None if the run has no yaw-rate reference.
    """

    t: ArrayLike
    lateral_offset: ArrayLike
    heading_error: ArrayLike
    sideslip: ArrayLike
    yaw_rate: ArrayLike
    reference_yaw_rate: Optional[ArrayLike] = None


@dataclass(frozen=True)
class RunInfo:
    """
    What the run was: labels, the lane geometry for the road-exit check, timing.

    lane_width_m and vehicle_width_m [m] (docs/equations.md 2.2 defaults 3.5 and 1.7);
    fault_onset_s [s] (None if no fault); wall_time_s [s] wall-clock duration of the run
    (None if unknown).
    """

    scenario: str
    configuration: str
    seed: Optional[int]
    lane_width_m: float
    vehicle_width_m: float
    fault_onset_s: Optional[float] = None
    wall_time_s: Optional[float] = None


def lane_margin(lane_width_m: float, vehicle_width_m: float) -> float:
    """Allowed |e| before the car leaves the lane, (W_lane - W_veh)/2 [m] (docs/equations.md 2.2)."""
    margin = 0.5 * (float(lane_width_m) - float(vehicle_width_m))
    if not math.isfinite(margin) or margin < 0.0:
        raise ValueError(f'lane width {lane_width_m!r} m must be finite and >= the vehicle '
                         f'width {vehicle_width_m!r} m')
    return margin


def max_abs(x: ArrayLike) -> Optional[float]:
    """Largest |x| over the finite samples; None if there is none."""
    finite = _finite(x)
    return float(np.max(np.abs(finite))) if finite.size else None


def rms(x: ArrayLike) -> Optional[float]:
    """Root mean square over the finite samples, sqrt(mean(x^2)); None if there is none."""
    finite = _finite(x)
    return float(np.sqrt(np.mean(finite**2))) if finite.size else None


def first_exceedance_time(t: ArrayLike, x: ArrayLike, limit: float) -> Optional[float]:
    """First t where |x| > limit (strictly) and both t and x are finite; None if never."""
    t_arr, x_arr = _as_array(t), _as_array(x)
    hit = np.isfinite(t_arr) & np.isfinite(x_arr) & (np.abs(x_arr) > limit)
    idx = np.flatnonzero(hit)
    return float(t_arr[idx[0]]) if idx.size else None


def compute_run_metrics(series: RunSeries, info: RunInfo) -> dict[str, MetricValue]:
    """
    Metrics of one run (keys listed in the module docstring and below).

    scenario, configuration, seed, samples, nan_samples, duration_s,
    max_abs_lateral_offset_m, rms_lateral_offset_m, max_abs_heading_error_deg,
    max_abs_sideslip_deg, max_abs_yaw_rate_error_deg_s, lane_margin_m, left_lane,
    left_lane_time_s, fault_onset_s, max_abs_lateral_offset_after_fault_m,
    rms_lateral_offset_after_fault_m, wall_time_s, real_time_factor.

    Raises ValueError if the arrays differ in length or the lane is narrower than the car.
    """
    t = _as_array(series.t)
    e = _as_array(series.lateral_offset)
    psi = _as_array(series.heading_error)
    beta = _as_array(series.sideslip)
    r = _as_array(series.yaw_rate)
    channels = {'t': t, 'lateral_offset': e, 'heading_error': psi, 'sideslip': beta,
                'yaw_rate': r}
    if series.reference_yaw_rate is not None:
        channels['reference_yaw_rate'] = _as_array(series.reference_yaw_rate)
    _check_lengths(channels)
    yaw_error = (r - channels['reference_yaw_rate']
                 if 'reference_yaw_rate' in channels else None)
    margin = lane_margin(info.lane_width_m, info.vehicle_width_m)
    onset = _optional_float(info.fault_onset_s)
    wall = _optional_float(info.wall_time_s)
    duration = _duration(t)
    after = np.isfinite(t) & (t >= onset) if onset is not None else None
    left_time = first_exceedance_time(t, e, margin)
    return {
        'scenario': str(info.scenario),
        'configuration': str(info.configuration),
        'seed': _plain_seed(info.seed),
        'samples': int(t.size),
        'nan_samples': _nan_samples(channels),
        'duration_s': duration,
        'max_abs_lateral_offset_m': max_abs(e),
        'rms_lateral_offset_m': rms(e),
        'max_abs_heading_error_deg': _degrees(max_abs(psi)),
        'max_abs_sideslip_deg': _degrees(max_abs(beta)),
        'max_abs_yaw_rate_error_deg_s': (
            _degrees(max_abs(yaw_error)) if yaw_error is not None else None),
        'lane_margin_m': margin,
        'left_lane': left_time is not None,
        'left_lane_time_s': left_time,
        'fault_onset_s': onset,
        'max_abs_lateral_offset_after_fault_m': max_abs(e[after]) if after is not None else None,
        'rms_lateral_offset_after_fault_m': rms(e[after]) if after is not None else None,
        'wall_time_s': wall,
        'real_time_factor': (duration / wall if duration is not None and wall is not None
                             and wall > 0.0 else None),
    }


#: Display of the known keys: (label, unit, format). Other keys are shown as they are.
_DISPLAY: dict[str, tuple[str, str, str]] = {
    'scenario': ('scenario', '', 's'),
    'configuration': ('configuration', '', 's'),
    'seed': ('seed', '', 's'),
    'duration_s': ('duration', 's', '.2f'),
    'samples': ('samples', '', 'd'),
    'nan_samples': ('non-finite samples', '', 'd'),
    'max_abs_lateral_offset_m': ('max |lateral offset|', 'm', '.3f'),
    'rms_lateral_offset_m': ('RMS lateral offset', 'm', '.3f'),
    'max_abs_lateral_offset_after_fault_m': ('max |lateral offset| after fault', 'm', '.3f'),
    'rms_lateral_offset_after_fault_m': ('RMS lateral offset after fault', 'm', '.3f'),
    'max_abs_heading_error_deg': ('max |heading error|', 'deg', '.2f'),
    'max_abs_sideslip_deg': ('max |sideslip|', 'deg', '.2f'),
    'max_abs_yaw_rate_error_deg_s': ('max |yaw-rate error|', 'deg/s', '.2f'),
    'lane_margin_m': ('lane margin', 'm', '.3f'),
    'left_lane': ('left lane', '', 's'),
    'left_lane_time_s': ('left lane at', 's', '.2f'),
    'fault_onset_s': ('fault onset', 's', '.2f'),
    'wall_time_s': ('wall time', 's', '.1f'),
    'real_time_factor': ('real-time factor', 'x', '.2f'),
}


def format_summary(metrics: Mapping[str, object]) -> str:
    """
    One-screen summary: one aligned 'label  value unit' line per metric.

    Known keys come first in a fixed order with units; any other key follows as 'key  value'.
    None is shown as '-' ('never' for left_lane_time_s, 'none' for fault_onset_s).
    """
    rows: list[tuple[str, str]] = []
    for key, (label, unit, fmt) in _DISPLAY.items():
        if key in metrics:
            rows.append((label, _format_value(key, metrics[key], unit, fmt)))
    for key, value in metrics.items():
        if key not in _DISPLAY:
            rows.append((key, _format_value(key, value, '', '')))
    width = max((len(label) for label, _ in rows), default=0)
    return '\n'.join(f'{label:<{width}}  {text}' for label, text in rows)


# --- helpers -------------------------------------------------------------------------------

def _as_array(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=float).ravel()


def _finite(x: ArrayLike) -> FloatArray:
    arr = _as_array(x)
    return arr[np.isfinite(arr)]


def _check_lengths(channels: Mapping[str, FloatArray]) -> None:
    lengths = {name: arr.size for name, arr in channels.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f'RunSeries arrays differ in length: {lengths}')


def _nan_samples(channels: Mapping[str, FloatArray]) -> int:
    bad = np.zeros(next(iter(channels.values())).size, dtype=bool)
    for arr in channels.values():
        bad |= ~np.isfinite(arr)
    return int(np.count_nonzero(bad))


def _duration(t: FloatArray) -> Optional[float]:
    finite = t[np.isfinite(t)]
    return float(finite.max() - finite.min()) if finite.size else None


def _degrees(x: Optional[float]) -> Optional[float]:
    return math.degrees(x) if x is not None else None


def _optional_float(x: Optional[float]) -> Optional[float]:
    if x is None:
        return None
    value = float(x)
    return value if math.isfinite(value) else None


def _plain_seed(seed: object) -> Union[int, str, None]:
    if seed is None or isinstance(seed, str):
        return seed
    return int(seed)  # also numpy integers -> plain int


def _format_value(key: str, value: object, unit: str, fmt: str) -> str:
    if value is None:
        return {'left_lane_time_s': 'never', 'fault_onset_s': 'none'}.get(key, '-')
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, (int, float)) and fmt not in ('', 's'):
        text = format(value, fmt) if fmt != 'd' else str(int(value))
    else:
        text = str(value)
    return f'{text} {unit}' if unit else text


__all__ = ['RunInfo', 'RunSeries', 'compute_run_metrics', 'first_exceedance_time',
           'format_summary', 'lane_margin', 'max_abs', 'rms']
