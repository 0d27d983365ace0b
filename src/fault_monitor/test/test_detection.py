"""
Tests of fault_monitor.detection: the monitor's alarm rule in batch form (against the
streaming ResidualMonitor), seed 002's frame metrics (docs/equations.md 3.4) against hand counts,
and the run-level outcomes.
"""
from __future__ import annotations

import math

from fault_monitor import detection
from fault_monitor.monitor import MonitorParams, ResidualMonitor
import numpy as np
import pytest

DT = 0.01


def streaming_alarm(values, threshold: float, debounce: int, channel: str):
    """Index of the sample at which ResidualMonitor trips, feeding ``values`` one per period."""
    if channel == 'residual':
        monitor = ResidualMonitor(MonitorParams(arm_s=0.0, threshold_m=threshold, debounce_samples=debounce))
    else:   # the ||g_hat|| channel; the lateral residual held far below its threshold
        monitor = ResidualMonitor(MonitorParams(arm_s=0.0, threshold_m=1e9, fault_estimate_threshold=threshold,
                                                fault_estimate_debounce=debounce))
    for k, v in enumerate(values):
        if channel == 'residual':
            out = monitor.step(k * DT, v)
        else:
            out = monitor.step(k * DT, 0.0, v)
        if out.alarm:
            return k
    return None


@pytest.mark.parametrize('channel', ['residual', 'g_hat'])
def test_batch_rule_equals_the_streaming_monitor(channel):
    # Random series around the threshold with gaps (NaN): the batch rule must name the very
    # sample the monitor trips on, or none when it does not trip (exact, no tolerance).
    rng = np.random.default_rng(4)
    tripped = 0
    for trial in range(300):
        n = int(rng.integers(1, 60))
        values = rng.uniform(0.0, 1.0, n)
        values[rng.random(n) < 0.15] = np.nan
        if channel == 'residual':
            values *= rng.choice([-1.0, 1.0], n)        # the monitor compares |r|
        debounce = int(rng.integers(1, 5))
        expected = streaming_alarm(values, 0.6, debounce, channel)
        got = detection.first_alarm_index(np.abs(values), 0.6, debounce)
        assert got == expected, (trial, values, debounce)
        tripped += expected is not None
    assert 50 < tripped < 250     # both outcomes were exercised


def test_rule_hand_cases():
    nan = math.nan
    assert detection.first_alarm_index([0, 2, 2, 0, 2, 2, 2], 1.0, 3) == 6
    assert detection.first_alarm_index([0, 2, nan, 2, 2], 1.0, 3) == 4     # gap keeps the count
    assert detection.first_alarm_index([1.0, 1.0, 1.0], 1.0, 1) is None     # strict >
    assert detection.first_alarm_index([], 1.0, 1) is None
    assert detection.first_alarm_index([5.0], 1.0, 2) is None
    with pytest.raises(ValueError, match='debounce'):
        detection.first_alarm_index([1.0], 0.5, 0)


def test_trip_level_and_calibration():
    # the largest threshold that still trips = max over windows of the window minimum
    v = [0.1, 0.9, 0.8, 0.2, 0.7, 0.75, 0.72]
    assert detection.trip_level(v, 1) == 0.9
    assert detection.trip_level(v, 2) == 0.8
    assert detection.trip_level(v, 3) == 0.7
    level = detection.trip_level(v, 3)
    assert detection.first_alarm_index(v, level - 1e-9, 3) is not None
    assert detection.first_alarm_index(v, level, 3) is None
    assert detection.calibrated_threshold([v, [0.95, 0.95]], 2, margin=0.1) == pytest.approx(1.045)
    assert detection.calibrated_threshold([[0.3]], 2) == -math.inf


def test_seed002_worked_example():
    # docs/equations.md 3.4: 25 frames (5 vehicles x 5 frames), 5 actually faulty, 4 detected:
    # FD rate 80 %; loss rate 1 missed / 25 frames = 4 % (normalised by ALL frames).
    labels = np.zeros((5, 5), bool)
    labels[:, 4] = True                         # the last frame of each vehicle is faulty
    decisions = labels.copy()
    decisions[2, 4] = False                     # one faulty frame missed
    counts = [detection.frame_counts(labels[i], decisions[i], 0.001) for i in range(5)]
    total = detection.pooled(counts)
    assert (total.frames, total.faulty, total.detected, total.missed) == (25, 5, 4, 1)
    assert detection.fd_rate(total) == pytest.approx(80.0)
    assert detection.loss_rate(total) == pytest.approx(4.0)
    assert detection.fd_time_ms(total) == pytest.approx(5.0)       # 5 x 1 ms
    # the other two methods of the example: 3 and 2 detected -> 60 % and 40 %
    for found, rate in ((3, 60.0), (2, 40.0)):
        d = labels.copy()
        d[:5 - found, 4] = False
        assert detection.fd_rate(detection.pooled(
            detection.frame_counts(labels[i], d[i]) for i in range(5))) == pytest.approx(rate)


def test_pooled_is_not_the_mean_of_ratios():
    # run A: 1 of 1 faulty frames detected, run B: 0 of 9 -> pooled 10 % (mean of ratios: 50 %)
    a = detection.frame_counts([True, False], [True, False])
    b = detection.frame_counts([True] * 9 + [False], [False] * 9 + [True])
    total = detection.pooled([a, b])
    assert detection.fd_rate(total) == pytest.approx(10.0)
    assert detection.loss_rate(total) == pytest.approx(100.0 * 9 / 12)
    assert detection.false_positive_rate(total) == pytest.approx(50.0)   # 1 of 2 healthy frames


def test_run_outcomes_and_summary():
    outcomes = [detection.RunOutcome(5.2, 5.0),     # detected, 0.2 s
                detection.RunOutcome(4.0, 5.0),     # alarm before the onset: false alarm
                detection.RunOutcome(None, 5.0),    # missed
                detection.RunOutcome(3.0, None),    # fault-free run with an alarm
                detection.RunOutcome(None, None),   # fault-free, quiet
                detection.RunOutcome(6.0, 5.0)]     # detected, 1.0 s
    assert [o.detected for o in outcomes] == [True, False, False, False, False, True]
    assert [o.false_alarm for o in outcomes] == [False, True, False, True, False, False]
    assert outcomes[0].delay_s == pytest.approx(0.2)
    counts = [detection.frame_counts([True], [True])] * len(outcomes)
    s = detection.summarise(counts, outcomes)
    assert s.faulty_runs == 4
    assert s.detection_rate_pct == pytest.approx(50.0)         # 2 of 4 faulty runs
    assert s.false_alarm_rate_pct == pytest.approx(100.0 * 2 / 6)
    assert s.median_delay_s == pytest.approx(0.6)              # median of 0.2 and 1.0
    assert s.p95_delay_s == pytest.approx(0.2 + 0.95 * 0.8)    # numpy linear interpolation


def test_latched_decisions():
    assert detection.latched_decisions(4, 2).tolist() == [False, False, True, True]
    assert detection.latched_decisions(3, None).tolist() == [False] * 3
    assert detection.debounced_latch([1, 0, 1, 1, 0], 2).tolist() == [False, False, False, True, True]


def test_observable_since_is_the_third_frame_over_three_sigma():
    from fault_monitor.detection import observable_since

    t = np.arange(10) * 0.05
    sigma = 0.01
    # over 3 sigma (0.03) on frames 2, 3 (a run of two), then 5, 6, 7: observable at frame 7
    dev = np.array([0.0, 0.02, 0.04, -0.05, 0.0, 0.031, -0.04, 0.05, 0.0, 0.1])
    assert observable_since(t, dev, sigma) == pytest.approx(t[7])
    assert observable_since(t, np.full(10, 0.03), sigma) is None     # strictly over 3 sigma
    assert observable_since(t, np.full(10, 1e-12), 0.0) == t[2]      # noiseless: any effect
    with pytest.raises(ValueError, match='sigma'):
        observable_since(t, dev, -1.0)
    with pytest.raises(ValueError, match='one deviation per frame'):
        observable_since(t, dev[:-1], sigma)
