"""
Detector evaluation over recorded series: the monitor's alarm rule in batch form, and seed
002's frame metrics (docs/equations.md 3.4), pure numpy.

:func:`first_alarm_index` is :class:`fault_monitor.monitor.ResidualMonitor`'s decision rule
(alarm on the N-th consecutive finite sample strictly above the threshold, non-finite samples
skipped without touching the count, latched) evaluated over a whole series at once, so that a
campaign can score a thousand runs and sweep thresholds in seconds. It is the same rule, not
an approximation: ``test_detection.py`` checks it sample for sample against the streaming
monitor on random series with gaps.

Seed 002 (Bose et al.) metrics, pooled over runs as docs/equations.md 3.4 [fix] reads eqs 15-17:

* (15) fault detection rate FD_rate = 100 * sum_i F_F,i / sum_i F_act,i [%]: faulty frames
  flagged over actually faulty frames;
* (16) fault detection time FD_time = sum_i t_FD,i [ms]: the detector's own computation time,
  summed over the frames it judged (:attr:`FrameCounts.compute_time_s`);
* (17) loss rate L_r = 100 * sum_i F_MO,i / sum_i F_i [%]: faulty frames missed over ALL
  frames considered (so L_r != 100 - FD_rate).

Worked example of the paper (3.4): 25 frames, 5 faulty, 4 detected -> FD_rate 80 %,
L_r = 1/25 = 4 %. A frame is one 20 Hz sample (the TME dataset's rate; 3.3 [proposed]).
Beside those, the engineering figures of a latched detector: run-level detection, false
alarm (an alarm before the onset, or on a fault-free run) and the delay alarm - onset.

Observability (docs/equations.md 3.7 [proposed]): a fault is observable from the frame on
which its actuator's true output has differed from its healthy output by more than
:data:`OBSERVABLE_SIGMAS` standard deviations of the matching sensor's noise for
:data:`OBSERVABLE_FRAMES` frames in a row (:func:`observable_since`); the detection rate over
the observable faulty runs and the delays after that time are reported beside the plain ones.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterable, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Seed 002's frame period [s]: the TME Motorway dataset is recorded at 20 Hz (docs/equations.md 3.3).
FRAME_PERIOD_S = 0.05
#: A fault is observable once its effect exceeds this many noise standard deviations ...
OBSERVABLE_SIGMAS = 3.0
#: ... on this many consecutive frames (docs/equations.md 3.7).
OBSERVABLE_FRAMES = 3


def first_alarm_index(values: ArrayLike, threshold: float, debounce: int = 1) -> Optional[int]:
    """
    Index of the sample that trips a debounced threshold alarm, or None if none does.

    The rule of :meth:`ResidualMonitor.step` for one residual channel: a finite sample with
    ``value > threshold`` adds one to a count, a finite sample at or below it resets the count
    to 0, a non-finite sample is skipped (count unchanged); the alarm trips on the sample whose
    count reaches ``debounce``. Pass |r| for the lateral residual (the monitor compares |r|).

    :param values: one residual per sample (1-D)
    :param threshold: alarm threshold (strict ``>``)
    :param debounce: consecutive finite samples over the threshold (>= 1)
    """
    if isinstance(debounce, bool) or int(debounce) != debounce or debounce < 1:
        raise ValueError(f'debounce must be an integer >= 1, got {debounce!r}')
    v = np.asarray(values, dtype=float)
    if v.ndim != 1:
        raise ValueError(f'values must be one-dimensional, got shape {v.shape}')
    finite = np.flatnonzero(np.isfinite(v))
    over = v[finite] > threshold
    n = int(debounce)
    if over.size < n:
        return None
    if n == 1:
        hits = np.flatnonzero(over)
    else:   # windows of n consecutive finite samples that are all over the threshold
        run = np.convolve(over.astype(np.int64), np.ones(n, dtype=np.int64), mode='valid')
        hits = np.flatnonzero(run == n) + (n - 1)
    return int(finite[hits[0]]) if hits.size else None


def observable_since(frame_t: ArrayLike, deviation: ArrayLike, sigma: float) -> Optional[float]:
    """
    Time [s] of the frame from which a fault is observable (None: never in the run): the
    :data:`OBSERVABLE_FRAMES`-th consecutive frame on which ``|deviation|`` (the faulty
    actuator's true output minus its healthy output, one value per frame) exceeds
    :data:`OBSERVABLE_SIGMAS` x ``sigma`` (the matching sensor's noise standard deviation;
    0 for a noiseless sensor: any deviation counts).
    """
    if not (math.isfinite(sigma) and sigma >= 0.0):
        raise ValueError(f'sigma must be a finite number >= 0, got {sigma!r}')
    t = np.asarray(frame_t, dtype=float)
    d = np.abs(np.asarray(deviation, dtype=float))
    if t.shape != d.shape:
        raise ValueError(f'one deviation per frame: {d.shape} for {t.shape} frame times')
    k = first_alarm_index(d, OBSERVABLE_SIGMAS * sigma, OBSERVABLE_FRAMES)
    return None if k is None else float(t[k])


def trip_level(values: ArrayLike, debounce: int = 1) -> float:
    """
    The largest value the rule of :func:`first_alarm_index` can be set to and still trip on
    ``values``: the maximum over windows of ``debounce`` consecutive finite samples of the
    window's minimum (-inf if there is no such window). A threshold at or above it never
    trips on this series (the comparison is strict).
    """
    if isinstance(debounce, bool) or int(debounce) != debounce or debounce < 1:
        raise ValueError(f'debounce must be an integer >= 1, got {debounce!r}')
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(debounce)
    if v.size < n:
        return float('-inf')
    if n == 1:
        return float(v.max())
    return float(np.lib.stride_tricks.sliding_window_view(v, n).min(axis=1).max())


def calibrated_threshold(healthy: Iterable[ArrayLike], debounce: int = 1, margin: float = 0.0) -> float:
    """
    Threshold calibrated on healthy series (fault-free runs, the pre-onset part of faulty
    ones): the largest :func:`trip_level` over them, times (1 + ``margin``), so that none of
    them would have raised an alarm. -inf if no series has a full debounce window.
    """
    levels = [trip_level(v, debounce) for v in healthy]
    level = max(levels, default=float('-inf'))
    return level * (1.0 + margin) if math.isfinite(level) else level


def latched_decisions(n_samples: int, alarm_index: Optional[int]) -> NDArray[np.bool_]:
    """Per-sample decision of a latched detector: False before ``alarm_index``, True from it."""
    out = np.zeros(n_samples, dtype=bool)
    if alarm_index is not None:
        out[alarm_index:] = True
    return out


def debounced_latch(flags: ArrayLike, debounce: int = 1) -> NDArray[np.bool_]:
    """Latched decisions from raw per-frame flags: True from the ``debounce``-th consecutive
    True on (the monitor's rule applied to a 0/1 series)."""
    f = np.asarray(flags, dtype=float)
    return latched_decisions(f.size, first_alarm_index(f, 0.5, debounce))


@dataclass(frozen=True)
class FrameCounts:
    """
    Frame counts of one or more runs (seed 002's symbols, docs/equations.md 3.4).

    frames F_i: frames considered; faulty F_act: frames with the fault active; detected
    F_F: faulty frames flagged; missed F_MO = F_act - F_F; false_positive: healthy frames
    flagged; compute_time_s: the detector's computation time over those frames [s].
    """

    frames: int
    faulty: int
    detected: int
    false_positive: int
    compute_time_s: float = 0.0

    @property
    def missed(self) -> int:
        return self.faulty - self.detected

    @property
    def healthy(self) -> int:
        return self.frames - self.faulty

    def __add__(self, other: 'FrameCounts') -> 'FrameCounts':
        return FrameCounts(self.frames + other.frames, self.faulty + other.faulty,
                           self.detected + other.detected,
                           self.false_positive + other.false_positive,
                           self.compute_time_s + other.compute_time_s)


def frame_counts(labels: ArrayLike, decisions: ArrayLike, compute_time_s: float = 0.0) -> FrameCounts:
    """Counts of one run from per-frame truth ``labels`` (fault active) and ``decisions``."""
    y = np.asarray(labels, dtype=bool)
    d = np.asarray(decisions, dtype=bool)
    if y.shape != d.shape or y.ndim != 1:
        raise ValueError(f'labels and decisions must be 1-D of one length, got {y.shape} and {d.shape}')
    return FrameCounts(frames=int(y.size), faulty=int(y.sum()), detected=int((y & d).sum()),
                       false_positive=int((~y & d).sum()), compute_time_s=float(compute_time_s))


def pooled(counts: Iterable[FrameCounts]) -> FrameCounts:
    """Sum of the counts of several runs (the pooled reading of eqs 15-17)."""
    total = FrameCounts(0, 0, 0, 0, 0.0)
    for c in counts:
        total = total + c
    return total


def fd_rate(counts: FrameCounts) -> float:
    """Eq 15 [fix]: 100 * F_F / F_act [%] (NaN without faulty frames)."""
    return 100.0 * counts.detected / counts.faulty if counts.faulty else float('nan')


def loss_rate(counts: FrameCounts) -> float:
    """Eq 17 [fix]: 100 * F_MO / F_i [%], normalised by ALL frames (NaN without frames)."""
    return 100.0 * counts.missed / counts.frames if counts.frames else float('nan')


def fd_time_ms(counts: FrameCounts) -> float:
    """Eq 16 [fix]: the detector's computation time summed over the frames [ms]."""
    return 1e3 * counts.compute_time_s


def false_positive_rate(counts: FrameCounts) -> float:
    """Healthy frames flagged over healthy frames [%] (NaN without healthy frames)."""
    return 100.0 * counts.false_positive / counts.healthy if counts.healthy else float('nan')


@dataclass(frozen=True)
class RunOutcome:
    """
    A latched detector on one run: ``alarm_s`` first alarm [s] (None: none), ``onset_s``
    fault onset [s] (None: fault-free run).
    """

    alarm_s: Optional[float]
    onset_s: Optional[float]

    @property
    def faulty(self) -> bool:
        return self.onset_s is not None

    @property
    def false_alarm(self) -> bool:
        """An alarm on a fault-free run, or before the onset."""
        return self.alarm_s is not None and (self.onset_s is None or self.alarm_s < self.onset_s)

    @property
    def detected(self) -> bool:
        """A faulty run alarmed at or after the onset."""
        return self.faulty and self.alarm_s is not None and not self.false_alarm

    @property
    def delay_s(self) -> Optional[float]:
        """alarm - onset [s] of a detected run (None otherwise)."""
        return self.alarm_s - self.onset_s if self.detected else None   # type: ignore[operator]


@dataclass(frozen=True)
class DetectorSummary:
    """Seed 002's pooled frame metrics and the run-level figures of one detector."""

    runs: int
    faulty_runs: int
    fd_rate_pct: float
    fd_time_ms: float
    fd_time_per_frame_us: float
    loss_rate_pct: float
    frame_false_positive_pct: float
    detection_rate_pct: float
    false_alarm_rate_pct: float
    false_alarm_runs: int
    median_delay_s: Optional[float]
    p95_delay_s: Optional[float]
    frames: int
    #: observability (:func:`observable_since`; None/NaN when not assessed): faulty runs
    #: observable, their share [%], detected observable runs over observable runs [%], and
    #: the delays alarm - observable time over those runs [s] (negative: the alarm came
    #: before the actuator's effect reached 3 sigma, e.g. through the vehicle's motion)
    observable_runs: Optional[int] = None
    observable_pct: float = float('nan')
    observable_detection_rate_pct: float = float('nan')
    observable_median_delay_s: Optional[float] = None
    observable_p95_delay_s: Optional[float] = None


def _percentiles(delays: list[float]) -> tuple[Optional[float], Optional[float]]:
    a = np.array(delays, dtype=float)
    return ((float(np.median(a)), float(np.percentile(a, 95))) if a.size else (None, None))


def summarise(counts: Sequence[FrameCounts], outcomes: Sequence[RunOutcome],
              observable_s: Optional[Sequence[Optional[float]]] = None) -> DetectorSummary:
    """
    Summary of one detector over runs (``counts[i]`` and ``outcomes[i]`` of run i).

    detection_rate: faulty runs detected (alarm at or after the onset) over faulty runs;
    false_alarm_rate: runs with a false alarm over all runs; delays over detected runs
    (median and 95th percentile, numpy's linear interpolation). ``observable_s[i]``, when
    given: the time run i's fault became observable (None: never; ignored for fault-free
    runs), for the observable figures (:class:`DetectorSummary`).
    """
    if len(counts) != len(outcomes):
        raise ValueError(f'{len(counts)} frame counts for {len(outcomes)} outcomes')
    if observable_s is not None and len(observable_s) != len(outcomes):
        raise ValueError(f'{len(observable_s)} observable times for {len(outcomes)} outcomes')
    total = pooled(counts)
    faulty = [o for o in outcomes if o.faulty]
    delays = np.array([o.delay_s for o in outcomes if o.delay_s is not None])
    false_alarms = sum(o.false_alarm for o in outcomes)
    observable: dict = {}
    if observable_s is not None:
        seen = [(o, t) for o, t in zip(outcomes, observable_s) if o.faulty and t is not None]
        after = [o.alarm_s - t for o, t in seen if o.detected]   # type: ignore[operator]
        median, p95 = _percentiles(after)
        observable = dict(
            observable_runs=len(seen),
            observable_pct=100.0 * len(seen) / len(faulty) if faulty else float('nan'),
            observable_detection_rate_pct=(100.0 * sum(o.detected for o, _ in seen) / len(seen)
                                           if seen else float('nan')),
            observable_median_delay_s=median, observable_p95_delay_s=p95)
    return DetectorSummary(
        runs=len(outcomes), faulty_runs=len(faulty), fd_rate_pct=fd_rate(total),
        fd_time_ms=fd_time_ms(total),
        fd_time_per_frame_us=1e6 * total.compute_time_s / total.frames if total.frames else float('nan'),
        loss_rate_pct=loss_rate(total), frame_false_positive_pct=false_positive_rate(total),
        detection_rate_pct=100.0 * sum(o.detected for o in faulty) / len(faulty) if faulty else float('nan'),
        false_alarm_rate_pct=100.0 * false_alarms / len(outcomes) if outcomes else float('nan'),
        false_alarm_runs=int(false_alarms),
        median_delay_s=float(np.median(delays)) if delays.size else None,
        p95_delay_s=float(np.percentile(delays, 95)) if delays.size else None,
        frames=total.frames, **observable)


__all__ = ['DetectorSummary', 'FRAME_PERIOD_S', 'FrameCounts', 'RunOutcome', 'calibrated_threshold',
           'debounced_latch', 'trip_level',
           'false_positive_rate', 'fd_rate', 'fd_time_ms', 'first_alarm_index', 'frame_counts',
           'latched_decisions', 'loss_rate', 'observable_since', 'OBSERVABLE_FRAMES',
           'OBSERVABLE_SIGMAS', 'pooled', 'summarise']
