"""Tests of ftc_tools.metrics on tiny hand-computed series (no ROS)."""
from __future__ import annotations

import json
import math
import re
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
    assert 'deg' in text and 'scenario file  ' in text and '/tmp/lane_change.yaml' in text
    no_event = format_summary(compute_run_metrics(series([0.0]), INFO))
    assert 'never' in no_event and 'none' in no_event


# --- the summary of a real run's metrics.json ---------------------------------------------

#: unit a key's name ending promises (the naming rule of metrics.json)
SUFFIX_UNITS = (('_deg_s', 'deg/s'), ('_rad_s', 'rad/s'), ('_deg', 'deg'), ('_nm', 'N m'),
                ('_m', 'm'), ('_s', 's'))
#: a decimal number in the summary's value column (a sign, digits, a point, digits)
DECIMAL = re.compile(r'(?<![\w.])-?(\d+)\.(\d+)(?![\w.])')


@pytest.fixture(scope='module')
def headless_metrics() -> dict[str, dict]:
    """metrics.json of real headless runs (the graph's own metric functions), cut at 8 s: past
    the 5 s fault onset, so every key has the value type of a full run."""
    from ftc_tools.headless import run_headless

    return {c: run_headless('chen2019_case1_lane_change', c, duration_s=8.0).metrics
            for c in ('passive_ftc', 'active_ftc')}


def _value_column(text: str) -> list[tuple[str, str]]:
    """(label, value text) of each summary line."""
    column = max(len(line.split('  ')[0]) for line in text.splitlines()) + 2
    return [(line[:column].rstrip(), line[column:]) for line in text.splitlines()]


def test_every_metrics_json_key_has_label_unit_and_format(headless_metrics) -> None:
    from ftc_tools.metrics import _DISPLAY

    for configuration, m in headless_metrics.items():
        assert m, configuration
        missing = sorted(set(m) - set(_DISPLAY))
        assert not missing, f'{configuration}: keys without a label/unit/format: {missing}'
        for key in m:
            label, unit, fmt = _DISPLAY[key]
            assert label and fmt, key
            expected = next((u for suffix, u in SUFFIX_UNITS if key.endswith(suffix)), None)
            if expected is not None:
                assert unit == expected, (key, unit)
        # and the keys the run writer adds (scripts/ftc run: Ctrl-C; future status/reason)
        for key in ('interrupted', 'status', 'reason', 'scenario_file', 'missing_samples',
                    'nan_samples', 'samples', 'lane_margin_m'):
            assert key in _DISPLAY, key


def test_summary_rounds_every_figure_of_a_real_run(headless_metrics) -> None:
    from ftc_tools.metrics import _DISPLAY

    m = headless_metrics['passive_ftc']
    text = format_summary(m)
    lines = _value_column(text)
    assert len(lines) == len(m)
    by_label = {label: key for key, (label, _, _) in _DISPLAY.items()}
    for label, value_text in lines:
        key = by_label[label]                                   # every line is a known key
        value = m[key]
        _, unit, fmt = _DISPLAY[key]
        if key == 'scenario_file':
            assert value_text == value
            continue
        for match in DECIMAL.finditer(value_text):             # at most 3 decimals, ...
            assert len(match.group(2)) <= 3, (label, value_text)
        if isinstance(value, float):                            # ... as the format says
            decimals = int(fmt[1:-1]) if fmt.endswith('f') else 0
            assert value_text == f'{value:.{decimals}f} {unit}'.strip() \
                or value_text == f'{abs(value):.{decimals}f} {unit}'.strip(), (label, value_text)
        if unit and value is not None:
            assert value_text.endswith(' ' + unit), (label, value_text)
        if isinstance(value, bool):
            assert value_text == ('yes' if value else 'no')
    assert not re.search(r'\d\.\d{5,}', text)                  # no raw 16-digit float left
    assert re.search(r'^max \|front steer command\| +\d+\.\d\d deg$', text, re.MULTILINE)
    assert re.search(r'^fault estimate correlation +0\.\d{3}$', text, re.MULTILINE)
    active = format_summary(headless_metrics['active_ftc'])
    assert re.search(r'^false alarm +no$', active, re.MULTILINE)       # booleans as yes/no
    assert re.search(r'^first alarm +never$', active, re.MULTILINE)
    assert re.search(r'^false alarm +- \(no monitor\)$', text, re.MULTILINE)


def test_summary_of_unknown_and_run_writer_keys() -> None:
    text = format_summary({
        'max_abs_front_steer_deg': 5.294428190621525, 'interrupted': True,
        'status': 'failed', 'reason': 'observer diverged', 'future_gain': 5.294428190621525,
        'future_offset_m': -0.012345678, 'future_count': 12, 'future_flag': False,
        'future_big_nm': 123456.789, 'future_list': [0.123456789, None], 'future_tiny_s': 1.23456e-7})
    rows = dict(_value_column(text))
    assert rows['max |front steer command|'] == '5.29 deg'
    assert rows['interrupted (Ctrl-C)'] == 'yes'
    assert rows['run status'] == 'failed' and rows['reason'] == 'observer diverged'
    assert rows['future_gain'] == '5.294'                     # 4 significant digits
    assert rows['future_offset_m'] == '-0.01235 m'            # unit from the name's ending
    assert rows['future_count'] == '12' and rows['future_flag'] == 'no'
    assert rows['future_big_nm'] == '123500 N m'
    assert rows['future_list'] == '[0.1235, -]'
    assert rows['future_tiny_s'] == '1.235e-07 s'
    assert list(rows)[:4] == ['run status', 'reason', 'interrupted (Ctrl-C)',
                              'max |front steer command|']   # known keys first, in order


def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, ftc_tools.metrics; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)
