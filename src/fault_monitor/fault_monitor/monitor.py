"""
Residual-threshold fault monitor of seed 001 (docs/equations.md 2.2), pure Python.

Haddad et al. (2014) monitor the lateral position: the residual r_Y = Y_ref - Y is compared
with a threshold, and when it is exceeded the rear-steer outer and inner loops (2.4, 2.6) are
switched in; before, d_r = 0 and only the nominal front controller acts (2.7).

Residual and sign (docs/equations.md section 0 conventions):

* ``residual='y_ref'``: r = Y_ref(X) - Y, with Y_ref evaluated at the vehicle's current X
  (spatial parametrisation of 2.4 [proposed]); meaningful for Y(X) paths (the double lane
  change of 2.8);
* ``residual='lateral_offset'`` (default, any path): r = -e, e = lateral offset of the CG
  from the path (> 0 left of the path, ``ftc_common.paths.Projection.lateral_offset``).

Both are the position of the reference SEEN FROM THE VEHICLE, left positive: r > 0 when the
reference lies to the vehicle's left (the car is right of / below its path), the sign of
e1 = Y_ref - Y of eq 18. On a Y(X) path they differ by the cosine of the path angle
(r_Y = -e/cos(psi_ref) at small offsets: +4.6 % at the 17 deg peak of the double lane change).

Decision logic [paper: residual vs threshold, latched; values proposed in 2.2]:

* alarm when |r| > r_th (default 0.5 m) on ``debounce_samples`` (default 3) consecutive
  accepted samples; the alarm time is the stamp of the N-th sample;
* optional second residual on the seed-000 fault estimate, ||g_hat|| (docs/equations.md 1.6,
  4.3 item 6): alarm when ||g_hat|| > ``fault_estimate_threshold`` on
  ``fault_estimate_debounce`` consecutive samples (off by default: threshold None). It reacts
  to the actuator deficiency itself, before the car has drifted;
* the alarm is LATCHED: once tripped it stays, with its time and source, until
  :meth:`ResidualMonitor.reset`; mode NOMINAL (0) before, REAR_STEER_ACTIVE (1) after
  (same values as ftc_msgs/MonitorStatus);
* security margins of Fig 3 (reporting only, they do not trip the alarm): road exit when
  |r| > (W_lane - W_veh)/2 (0.9 m for a 1.7 m car in a 3.5 m lane), the reference being the
  lane centre; the first such sample is kept as ``road_exit_time``.

Bad input never trips or clears the alarm: a sample whose stamp is not finite, not newer
than the last accepted sample, or more than ``max_age_periods`` control periods behind the
caller's clock (``now``) is rejected as a whole; a non-finite residual, or a non-finite or
negative ||g_hat||, is skipped in its own channel. A skipped sample leaves the debounce counts
as they were (as if it had not arrived). Each case is named in ``MonitorOutput.problem`` and
counted (``rejected_samples``, :attr:`ResidualMonitor.problem_counts`) for /diagnostics.

Measured on the plant (test_monitor.py; double lane change driven by the nominal front law of
ftc_controller.front_nominal alone, other fault-free scenarios by the baseline LQR): the
front feedback compensates the seed-001 efficiency drop (max |r| 0.33 m), so the lateral
residual at r_th = 0.5 m never trips; no threshold free of false alarms trips earlier than
~1 s after the onset. ||g_hat|| > 3.0 (N = 3) trips 0.23 s after the onset, with the largest
fault-free ||g_hat|| at 2.65 (thin margin, model mismatch at 0.7 g).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
from typing import Any, Final, Optional

from ftc_common.paths import Projection
from ftc_common.params import param

#: Modes (values of ftc_msgs/MonitorStatus).
NOMINAL: Final[int] = 0
REAR_STEER_ACTIVE: Final[int] = 1

RESIDUAL_FORMS: Final = ('lateral_offset', 'y_ref')
#: Values of MonitorOutput.alarm_source.
SOURCE_RESIDUAL: Final[str] = 'residual'
SOURCE_FAULT_ESTIMATE: Final[str] = 'fault_estimate'
_STAMP_TOL: Final[float] = 1e-9  # [s] float slack of the age check


def _check_positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')


@dataclass(frozen=True)
class MonitorParams:
    """
    Thresholds, debounce and lane geometry of the monitor (docs/equations.md 2.2; SI units).

    ``fault_estimate_threshold`` is in the units of ||g_hat|| (mixed, those of x_dot of
    seed 000 eq 11); None disables the second residual.
    """

    # [m] r_th (2.2 [proposed])
    threshold_m: float = param(
        0.5, "lateral residual threshold r_th [m]", 0.01, 10.0)
    # [-] consecutive samples over r_th (2.2 [proposed])
    debounce_samples: int = param(
        3, "consecutive samples over r_th to trip", 1, 1000)
    residual: str = 'lateral_offset'       # | 'y_ref' (module docstring)
    # ||g_hat|| threshold; None = off
    fault_estimate_threshold: Optional[float] = param(
        None, "||g_hat|| threshold of the second residual; 0 = off", 0.0, 1e4)
    # [-] consecutive samples over it
    fault_estimate_debounce: int = param(
        3, "consecutive samples over the ||g_hat|| threshold", 1, 1000)
    # [m] W_lane (2.2)
    lane_width_m: float = param(
        3.5, "lane width for the road-exit report [m]", 0.5, 20.0)
    vehicle_width_m: float = param(1.7, "vehicle width [m]", 0.5, 5.0)           # [m] W_veh (2.2)
    # [s] control period
    period: float = param(0.01, "control period [s]", 1e-4, 1.0)
    max_age_periods: float = 3.0           # [-] older than this behind `now`: stale
    # [s] arming (issue 14 item 5): no sample before it is judged
    arm_s: float = param(
        1.0, "[s] samples before this time are not judged (the observer and the fault "
        "estimator still converging; the campaigns' arm_s)", 0.0, 600.0)

    def __post_init__(self) -> None:
        for name in ('threshold_m', 'lane_width_m', 'vehicle_width_m', 'period',
                     'max_age_periods'):
            _check_positive(name, getattr(self, name))
        if self.fault_estimate_threshold is not None:
            _check_positive('fault_estimate_threshold', self.fault_estimate_threshold)
        if not (math.isfinite(self.arm_s) and self.arm_s >= 0.0):
            raise ValueError(f'arm_s must be >= 0, got {self.arm_s!r}')
        for name in ('debounce_samples', 'fault_estimate_debounce'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be an integer >= 1, got {value!r}')
        if self.residual not in RESIDUAL_FORMS:
            raise ValueError(f'residual {self.residual!r} is not allowed; allowed: '
                             f'{", ".join(RESIDUAL_FORMS)}')
        if self.vehicle_width_m > self.lane_width_m:
            raise ValueError(f'vehicle_width_m {self.vehicle_width_m} m exceeds lane_width_m '
                             f'{self.lane_width_m} m')

    @property
    def road_exit_margin(self) -> float:
        """Security margin (W_lane - W_veh)/2 [m] of the road-exit check (2.2, Fig 3)."""
        return 0.5 * (self.lane_width_m - self.vehicle_width_m)

    @property
    def fault_estimate_enabled(self) -> bool:
        """True when the ||g_hat|| residual is on."""
        return self.fault_estimate_threshold is not None


@dataclass(frozen=True)
class MonitorOutput:
    """
    Monitor state after one sample (fields map onto ftc_msgs/MonitorStatus).

    t: stamp of the sample [s] (as given). mode: NOMINAL or REAR_STEER_ACTIVE.
    alarm: latched alarm flag; alarm_time: stamp of the sample that tripped it [s] (None
    while none); alarm_source: 'residual', 'fault_estimate' or '' (none yet).
    residual: r of this sample as given [m] (may be non-finite when rejected);
    threshold: r_th [m]. fault_estimate_residual: ||g_hat|| of this sample when the second
    residual is on and the value is valid, else 0; fault_estimate_threshold: its threshold,
    0 when off. road_exit: |r| > road-exit margin on this (accepted) sample;
    road_exit_time: first such stamp [s] or None. accepted: every input of the sample was
    valid and used. problem: '' or why (part of) the sample was rejected.
    rejected_samples: samples with a problem since reset().
    residual_count, fault_estimate_count: current consecutive over-threshold counts.
    """

    t: float
    mode: int
    alarm: bool
    alarm_time: Optional[float]
    alarm_source: str
    residual: float
    threshold: float
    fault_estimate_residual: float
    fault_estimate_threshold: float
    road_exit: bool
    road_exit_time: Optional[float]
    accepted: bool
    problem: str
    rejected_samples: int
    residual_count: int
    fault_estimate_count: int


# --- residuals (docs/equations.md 2.2) -------------------------------------------------------------


def residual_from_projection(projection: Projection) -> float:
    """r = -e (lateral-offset form, any path): > 0 when the path is left of the vehicle [m]."""
    return -float(projection.lateral_offset)


def residual_from_y_ref(x: float, y: float, y_ref: Callable[[float], Any]) -> float:
    """
    r_Y = Y_ref(X) - Y with Y_ref at the vehicle's current X (2.2, 2.4 [proposed]) [m].

    ``y_ref(X)`` may return Y_ref or a tuple whose first entry is Y_ref (e.g.
    ``ftc_common.paths.dlc_reference``, which returns (Y, Y', Y'')).
    """
    value = y_ref(float(x))
    if isinstance(value, (tuple, list)):
        value = value[0]
    return float(value) - float(y)


def lateral_residual(form: str, *, projection: Optional[Projection] = None,
                     x: Optional[float] = None, y: Optional[float] = None,
                     y_ref: Optional[Callable[[float], Any]] = None) -> float:
    """
    Residual of ``MonitorParams.residual`` form: 'lateral_offset' needs ``projection``,
    'y_ref' needs ``x``, ``y`` and ``y_ref`` (see the two functions above).
    """
    if form == 'lateral_offset':
        if projection is None:
            raise ValueError("residual 'lateral_offset' needs the path projection")
        return residual_from_projection(projection)
    if form == 'y_ref':
        if x is None or y is None or y_ref is None:
            raise ValueError("residual 'y_ref' needs x, y and the y_ref(X) function")
        return residual_from_y_ref(x, y, y_ref)
    raise ValueError(f'residual {form!r} is not allowed; allowed: {", ".join(RESIDUAL_FORMS)}')


# --- the monitor --------------------------------------------------------------------------------


class ResidualMonitor:
    """Debounced, latched residual-threshold alarm (module docstring); one step per sample."""

    def __init__(self, params: MonitorParams = MonitorParams()) -> None:
        self._params = params
        self.reset()

    @property
    def params(self) -> MonitorParams:
        """Current parameters."""
        return self._params

    def set_params(self, params: MonitorParams) -> None:
        """Replace the parameters; the alarm, its time and the counts are kept."""
        self._params = params

    def reset(self) -> None:
        """Clear the alarm, the debounce counts, the stamp history and the problem counters."""
        self._alarm_time: Optional[float] = None
        self._alarm_source = ''
        self._road_exit_time: Optional[float] = None
        self._last_t: Optional[float] = None
        self._count_r = 0
        self._count_g = 0
        self.rejected_samples = 0
        self.problem_counts: dict[str, int] = {}

    @property
    def alarm(self) -> bool:
        """Latched alarm flag."""
        return self._alarm_time is not None

    @property
    def mode(self) -> int:
        """NOMINAL before the alarm, REAR_STEER_ACTIVE after it."""
        return REAR_STEER_ACTIVE if self.alarm else NOMINAL

    def step(self, t: float, residual: float, g_hat_norm: Optional[float] = None, *,
             now: Optional[float] = None) -> MonitorOutput:
        """
        Evaluate one sample.

        :param t: stamp of the sample [s]
        :param residual: lateral residual r of this sample [m] (:func:`lateral_residual`)
        :param g_hat_norm: ||g_hat|| of the same sample (used when the second residual is on)
        :param now: the caller's current time [s]; a sample more than max_age_periods
            periods older is stale (None: only the ordering check applies)
        :return: the monitor state after the sample
        """
        p = self._params
        t, residual = float(t), float(residual)
        problems: list[str] = []
        stamp_ok = self._stamp_problem(t, now, problems)
        use_r = stamp_ok and math.isfinite(residual)
        if stamp_ok and not use_r:
            problems.append(f'non-finite residual {residual!r}')
            self._count('non_finite_residual')
        g_value = 0.0
        use_g = False
        if p.fault_estimate_enabled and stamp_ok:
            g = math.nan if g_hat_norm is None else float(g_hat_norm)
            use_g = math.isfinite(g) and g >= 0.0
            if use_g:
                g_value = g
            else:
                problems.append('missing fault estimate' if g_hat_norm is None
                                else f'invalid fault estimate norm {g!r}')
                self._count('invalid_fault_estimate')
        road_exit = False
        armed = t >= p.arm_s - _STAMP_TOL
        if use_r:
            self._count_r = self._count_r + 1 if armed and abs(residual) > p.threshold_m else 0
            road_exit = abs(residual) > p.road_exit_margin
            if road_exit and self._road_exit_time is None:
                self._road_exit_time = t
            if self._count_r >= p.debounce_samples:
                self._trip(t, SOURCE_RESIDUAL)
        if use_g:
            assert p.fault_estimate_threshold is not None
            self._count_g = self._count_g + 1 if armed and g_value > p.fault_estimate_threshold else 0
            if self._count_g >= p.fault_estimate_debounce:
                self._trip(t, SOURCE_FAULT_ESTIMATE)
        if use_r or use_g:
            self._last_t = t
        if problems:
            self.rejected_samples += 1
        return MonitorOutput(
            t=t, mode=self.mode, alarm=self.alarm, alarm_time=self._alarm_time,
            alarm_source=self._alarm_source, residual=residual, threshold=p.threshold_m,
            fault_estimate_residual=g_value,
            fault_estimate_threshold=p.fault_estimate_threshold or 0.0,
            road_exit=road_exit, road_exit_time=self._road_exit_time,
            accepted=not problems, problem='; '.join(problems),
            rejected_samples=self.rejected_samples, residual_count=self._count_r,
            fault_estimate_count=self._count_g)

    def _stamp_problem(self, t: float, now: Optional[float], problems: list[str]) -> bool:
        """True if the stamp is usable; otherwise append the reason and count it."""
        p = self._params
        if not math.isfinite(t):
            problems.append(f'non-finite stamp {t!r}')
            self._count('non_finite_stamp')
            return False
        if self._last_t is not None and t <= self._last_t:
            problems.append(f'stale sample: stamp {t:.6f} s is not newer than the last '
                            f'accepted {self._last_t:.6f} s')
            self._count('stale')
            return False
        if now is not None and math.isfinite(now) \
                and now - t > p.max_age_periods * p.period + _STAMP_TOL:
            problems.append(f'stale sample: stamp {t:.6f} s is {now - t:.3f} s behind the '
                            f'clock (limit {p.max_age_periods:g} periods)')
            self._count('stale')
            return False
        return True

    def _trip(self, t: float, source: str) -> None:
        if self._alarm_time is None:
            self._alarm_time = t
            self._alarm_source = source

    def _count(self, kind: str) -> None:
        self.problem_counts[kind] = self.problem_counts.get(kind, 0) + 1


__all__ = ['MonitorOutput', 'MonitorParams', 'NOMINAL', 'REAR_STEER_ACTIVE', 'RESIDUAL_FORMS',
           'ResidualMonitor', 'SOURCE_FAULT_ESTIMATE', 'SOURCE_RESIDUAL', 'lateral_residual',
           'residual_from_projection', 'residual_from_y_ref']
