"""Tests of ftc_tools.metrics on tiny hand-computed series (no ROS)."""
from __future__ import annotations

import json
import math
import subprocess
import sys

from ftc_tools.metrics import (
    RunInfo, RunSeries, compute_run_metrics, first_exceedance_time, format_summary,
    lane_margin, max_abs, rms)
import numpy as np
import pytest

REQUIRED_KEYS = {
    'scenario', 'configuration', 'seed', 'duration_s', 'max_abs_lateral_offset_m',
    'rms_lateral_offset_m', 'max_abs_heading_error_deg', 'max_abs_sideslip_deg',
    'max_abs_yaw_rate_error_deg_s', 'left_lane', 'left_lane_time_s', 'fault_onset_s',
    'wall_time_s', 'real_time_factor', 'nan_samples'}

# lane 3.5 m, car 1.7 m -> margin 0.9 m (docs/equations.md 2.2)
INFO = RunInfo(scenario='lane_change', configuration='baseline', seed=7, lane_width_m=3.5,
               vehicle_width_m=1.7, fault_onset_s=None, wall_time_s=2.0)


def series(e: list[float], **overrides: object) -> RunSeries:
    n = len(e)
    values = dict(t=np.arange(n) * 0.01, lateral_offset=np.array(e),
                  heading_error=np.zeros(n), sideslip=np.zeros(n), yaw_rate=np.zeros(n),
                  reference_yaw_rate=np.zeros(n))
    values.update(overrides)
    return RunSeries(**values)


def test_rms_and_max_hand_computed() -> None:
    assert rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))   # 3.5355
    assert rms([3.0, -4.0]) == pytest.approx(3.5355, abs=1e-4)
    assert max_abs([3.0, -4.0]) == 4.0
    assert rms([]) is None and max_abs([math.nan]) is None


def test_run_metrics_hand_computed() -> None:
    """t = 0, 0.01, 0.02, 0.03 s; e = 3, -4, 0, 0 m -> RMS sqrt(25/4) = 2.5 m."""
    s = series([3.0, -4.0, 0.0, 0.0],
               heading_error=np.array([0.0, -0.1, 0.05, 0.0]),
               sideslip=np.array([0.0, 0.0, 0.02, -0.03]),
               yaw_rate=np.array([0.1, 0.2, 0.3, 0.4]),
               reference_yaw_rate=np.array([0.1, 0.1, 0.1, 0.1]))
    m = compute_run_metrics(s, INFO)
    assert REQUIRED_KEYS <= set(m)
    assert m['scenario'] == 'lane_change' and m['configuration'] == 'baseline' and m['seed'] == 7
    assert m['duration_s'] == pytest.approx(0.03)
    assert m['max_abs_lateral_offset_m'] == 4.0
    assert m['rms_lateral_offset_m'] == pytest.approx(2.5)
    assert m['max_abs_heading_error_deg'] == pytest.approx(math.degrees(0.1))
    assert m['max_abs_sideslip_deg'] == pytest.approx(math.degrees(0.03))
    assert m['max_abs_yaw_rate_error_deg_s'] == pytest.approx(math.degrees(0.3))
    assert m['real_time_factor'] == pytest.approx(0.03 / 2.0)
    assert m['wall_time_s'] == 2.0
    assert m['nan_samples'] == 0


def test_left_lane_time_is_the_first_strict_exceedance() -> None:
    """Margin (3.5 - 1.7)/2 = 0.9 m: 0.9 exactly is still in the lane, 0.91 at t = 0.03 is not."""
    s = series([0.0, 0.5, -0.9, -0.91, 0.95, 0.0])
    m = compute_run_metrics(s, INFO)
    assert m['lane_margin_m'] == pytest.approx(0.9)
    assert m['left_lane'] is True
    assert m['left_lane_time_s'] == pytest.approx(0.03)
    assert first_exceedance_time([0.0, 1.0], [0.0, 0.2], 0.5) is None


def test_stays_in_lane_and_no_fault_gives_none() -> None:
    m = compute_run_metrics(series([0.1, -0.2, 0.3]), INFO)
    assert m['left_lane'] is False
    assert m['left_lane_time_s'] is None
    assert m['fault_onset_s'] is None
    assert m['max_abs_lateral_offset_after_fault_m'] is None


def test_fault_onset_and_post_fault_offset() -> None:
    """Onset 0.02 s: post-fault samples are those with t >= 0.02 -> e = -0.5, 0.1."""
    info = RunInfo(**{**INFO.__dict__, 'fault_onset_s': 0.02})
    m = compute_run_metrics(series([0.8, 0.0, -0.5, 0.1]), info)
    assert m['fault_onset_s'] == 0.02
    assert m['max_abs_lateral_offset_after_fault_m'] == 0.5
    assert m['rms_lateral_offset_after_fault_m'] == pytest.approx(math.sqrt(0.13))


def test_nan_samples_are_ignored_and_counted() -> None:
    """Two samples carry a NaN (one of them in two channels); metrics use the finite rest."""
    s = series([3.0, math.nan, -4.0, 0.5],
               sideslip=np.array([0.0, math.nan, 0.01, math.inf]))
    m = compute_run_metrics(s, INFO)
    assert m['nan_samples'] == 2
    assert m['rms_lateral_offset_m'] == pytest.approx(math.sqrt(25.25 / 3.0))
    assert m['max_abs_sideslip_deg'] == pytest.approx(math.degrees(0.01))
    assert m['left_lane_time_s'] == pytest.approx(0.0)  # 3 m > 0.9 m at t = 0


def test_json_serialisable_and_plain_types() -> None:
    s = series([0.1, math.nan, 0.2], yaw_rate=np.array([0.0, 0.0, math.nan]))
    info = RunInfo(scenario='x', configuration='y', seed=np.int64(3), lane_width_m=3.5,
                   vehicle_width_m=1.7, fault_onset_s=np.float64(1.0), wall_time_s=None)
    m = compute_run_metrics(s, info)
    text = json.dumps(m, allow_nan=False)          # raises on NaN/inf or numpy types
    assert json.loads(text) == m
    for value in m.values():
        assert value is None or type(value) in (bool, int, float, str)
    assert m['real_time_factor'] is None and m['wall_time_s'] is None


def test_no_reference_yaw_rate_and_empty_series() -> None:
    m = compute_run_metrics(series([0.1, 0.2], reference_yaw_rate=None), INFO)
    assert m['max_abs_yaw_rate_error_deg_s'] is None
    empty = compute_run_metrics(series([]), INFO)
    assert empty['duration_s'] is None and empty['max_abs_lateral_offset_m'] is None
    assert empty['left_lane'] is False and empty['samples'] == 0
    json.dumps(empty, allow_nan=False)


def test_invalid_inputs_raise() -> None:
    with pytest.raises(ValueError, match='length'):
        compute_run_metrics(series([0.0, 0.1], yaw_rate=np.zeros(3)), INFO)
    with pytest.raises(ValueError, match='lane width'):
        lane_margin(1.5, 1.7)


def test_format_summary() -> None:
    info = RunInfo(**{**INFO.__dict__, 'fault_onset_s': 0.01})
    m = compute_run_metrics(series([0.0, 1.2345, 0.0]), info)
    m['scenario_file'] = '/tmp/lane_change.yaml'      # extra keys are shown too
    text = format_summary(m)
    lines = text.splitlines()
    assert len(lines) == len(m) and len(lines) <= 25
    column = max(len(line.split('  ')[0]) for line in lines) + 2
    for line in lines:                                # values start in one column
        assert line[column - 2:column] == '  ' and line[column] != ' ', line
    assert 'max |lateral offset|' in text and '1.234 m' in text
    assert 'left lane at' in text and '0.01 s' in text
    assert 'deg' in text and 'scenario_file' in text
    no_event = format_summary(compute_run_metrics(series([0.0]), INFO))
    assert 'never' in no_event and 'none' in no_event


def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, ftc_tools.metrics; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)
