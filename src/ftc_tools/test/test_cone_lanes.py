"""Lane departure against cone lanes (ISO 3888-1 gates; ftc_tools.metrics, docs/equations.md 2.8).

Hand-computed series on one gate, then the real ISO track through metrics_from_run (headless).
"""
from __future__ import annotations

import dataclasses

from ftc_common.paths import Lane, make_path
from ftc_tools.metrics import RunInfo, RunSeries, compute_run_metrics, cone_lane_check
import numpy as np
import pytest

#: one gate from x = 10 to 20 m, 2.5 m wide around y = 0: a 1.7 m body centred on the CG is
#: inside while |y| <= (2.5 - 1.7)/2 = 0.4 m
GATE = Lane('gate', 10.0, 20.0, 0.0, 2.5)
#: generic rule off the gate: (3.5 - 1.7)/2 = 0.9 m (docs/equations.md 2.2)
INFO = RunInfo(scenario='gate', configuration='test', seed=0, lane_width_m=3.5,
               vehicle_width_m=1.7, cone_lanes=(GATE,))
ISO_FAULT = '/work/main/src/vehicle_sim/scenarios/iso3888_1_double_lane_change.yaml'


def series(x: list[float], y: list[float], e: list[float]) -> RunSeries:
    n = len(x)
    return RunSeries(t=np.arange(n) * 0.01, lateral_offset=np.array(e), heading_error=np.zeros(n),
                     sideslip=np.zeros(n), yaw_rate=np.zeros(n), reference_yaw_rate=np.zeros(n),
                     x=np.array(x), y=np.array(y))


def test_inside_the_cone_lane_with_a_large_offset_is_not_out() -> None:
    # |e| = 1.2 m > 0.9 m, but the body is inside the gate (|y| <= 0.4 m): the cones rule
    m = compute_run_metrics(series([11.0, 15.0, 20.0], [0.3, -0.4, 0.4], [1.2, -1.2, 1.2]), INFO)
    assert m['left_lane'] is False and m['left_lane_time_s'] is None
    # smallest clearance: the body touches the cone lines at y = -0.4 and 0.4 (boundaries in)
    assert m['cone_lane_clearance_m'] == pytest.approx(0.0, abs=1e-15)
    assert m['lane_margin_m'] == pytest.approx(0.9)  # the rule off the gates, as before


def test_outside_the_cone_lane_is_out_with_its_time() -> None:
    # |e| = 0.1 m (well inside the 0.9 m rule) but at t = 0.02 s the body sticks out of the
    # gate by 0.45 - 0.4 = 0.05 m on the left
    m = compute_run_metrics(series([11.0, 12.0, 13.0, 14.0], [0.0, 0.4, 0.45, -0.5],
                                   [0.1, 0.1, 0.1, 0.1]), INFO)
    assert m['left_lane'] is True
    assert m['left_lane_time_s'] == pytest.approx(0.02)
    assert m['cone_lane_clearance_m'] == pytest.approx(-0.1)  # y = -0.5: 0.1 m out on the right


def test_off_the_gates_the_offset_rule_holds() -> None:
    # x = 5 and 25 m: no gate covers x, |e| > 0.9 m is out there (first at t = 0.01 s)
    m = compute_run_metrics(series([5.0, 25.0, 15.0], [3.0, 0.0, 0.0], [0.5, 0.95, 0.0]), INFO)
    assert m['left_lane'] is True and m['left_lane_time_s'] == pytest.approx(0.01)
    # y = 3 m at x = 5 m is far from the gate, but no gate is there: only e counts
    m = compute_run_metrics(series([5.0, 15.0], [3.0, 0.0], [0.5, 0.0]), INFO)
    assert m['left_lane'] is False and m['cone_lane_clearance_m'] == pytest.approx(0.4)


def test_non_finite_position_falls_back_to_the_offset_rule() -> None:
    covered, clearance = cone_lane_check([15.0, np.nan, 15.0], [0.0, 0.0, np.inf], [GATE], 1.7)
    assert covered.tolist() == [True, False, False]
    assert clearance[0] == pytest.approx(0.4) and np.isnan(clearance[1:]).all()
    m = compute_run_metrics(series([np.nan, 15.0], [0.0, 0.0], [1.0, 0.0]), INFO)
    assert m['left_lane_time_s'] == pytest.approx(0.0) and m['nan_samples'] == 1


def test_adjacent_gates_take_the_best_lane() -> None:
    # two lanes meeting at x = 20 m (ISO sections 5 and 6): at the seam either may hold the car
    second = Lane('next', 20.0, 30.0, 1.0, 2.5)
    covered, clearance = cone_lane_check([20.0, 25.0], [0.9, 0.9], [GATE, second], 1.7)
    assert covered.all()
    assert clearance == pytest.approx([0.3, 0.3])   # in `next` (y 0.6..1.4); 0.5 m out of `gate`


def test_without_cone_lanes_the_metrics_are_those_of_before() -> None:
    s = series([15.0, 15.0, 15.0], [0.0, 0.0, 0.0], [0.0, 0.5, -0.95])
    plain = dataclasses.replace(INFO, cone_lanes=())
    m = compute_run_metrics(s, plain)
    assert 'cone_lane_clearance_m' not in m
    assert m['left_lane_time_s'] == pytest.approx(0.02)
    no_xy = dataclasses.replace(s, x=None, y=None)
    assert compute_run_metrics(no_xy, plain) == m
    with pytest.raises(ValueError, match='x and y'):
        compute_run_metrics(no_xy, INFO)


def test_iso_track_run_is_judged_against_its_gates() -> None:
    """The faulty ISO scenario with the nominal controller (no FTC) leaves the cone lane of
    section 3 at its entry, overshooting to the left: its |e| there is well below the 0.9 m
    road rule, so only the cones catch it. Headless run cut at 6 s (the departure is at 4.53 s)."""
    from vehicle_sim.scenario import load_scenario

    from ftc_common import topics
    from ftc_tools.headless import run_headless
    from ftc_tools.metrics import _DISPLAY

    scenario = load_scenario(ISO_FAULT)
    run = run_headless(scenario, 'nominal', duration_s=6.0)
    m = run.metrics
    assert not run.stage_exceptions
    assert set(m) <= set(_DISPLAY) | {'timing'}
    assert m['left_lane'] is True and m['cone_lane_clearance_m'] < 0.0
    t_left = m['left_lane_time_s']
    odom = run.recorded.rows[topics.GROUND_TRUTH_ODOM][t_left]
    truth = run.recorded.rows[topics.GROUND_TRUTH_PATH_MEASUREMENT][t_left]
    x, y = odom.pose.pose.position.x, odom.pose.pose.position.y
    lanes = make_path(scenario.path_type, scenario.path_params).lanes_at(x)
    assert [lane.name for lane in lanes] == ['section_3']
    lane = lanes[0]
    # the car overshoots the line (which runs 0.85 m above the right cone line) to the left
    assert y + 0.85 > lane.y_left                            # the body's left side is out
    assert abs(truth.lateral_offset) < 0.9                    # the road rule would not see it
    # the same run judged by |e| alone stays "in the lane" up to there
    e = run.lateral_offset[run.t <= t_left]
    assert np.max(np.abs(e)) < 0.9
