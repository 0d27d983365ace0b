"""
Tests of the residual-threshold monitor (fault_monitor.monitor, docs/equations.md 2.2), no ROS.

Unit tests feed hand-made residual sequences at the 10 ms period. The plant tests run the
seed-001 double lane change with the nominal front controller only (rear angle 0) and the
other shipped fault-free scenarios with the baseline LQR, and run the seed-000 SMO + TDE
offline on the same samples to give ||g_hat||.
"""
from __future__ import annotations

from dataclasses import replace
import math
import subprocess
import sys
from typing import Optional

from fault_monitor.monitor import (
    lateral_residual, MonitorOutput, MonitorParams, NOMINAL, REAR_STEER_ACTIVE,
    residual_from_projection, residual_from_y_ref, ResidualMonitor, SOURCE_FAULT_ESTIMATE,
    SOURCE_RESIDUAL)
from ftc_common.paths import dlc_reference, make_path
import numpy as np
import pytest

DT = 0.01  # [s] control period


def feed(monitor: ResidualMonitor, residuals: list[float], t0: float = 0.0,
         g: Optional[list[Optional[float]]] = None) -> list[MonitorOutput]:
    """One sample per period from t0; g: ||g_hat|| per sample (None: not given)."""
    g = g if g is not None else [None] * len(residuals)
    return [monitor.step(t0 + k * DT, r, gk) for k, (r, gk) in enumerate(zip(residuals, g))]


# --- debounce, latch, alarm time ------------------------------------------------------------


@pytest.mark.parametrize('n', [1, 3, 5])
def test_n_minus_one_samples_over_threshold_do_not_trip_n_do(n: int) -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0, debounce_samples=n))
    outs = feed(mon, [0.0] * 5 + [0.6] * (n - 1) + [0.1])
    assert not any(o.alarm for o in outs) and outs[-1].mode == NOMINAL
    outs = feed(mon, [-0.6] * n, t0=1.0)  # either side of the path
    assert [o.alarm for o in outs] == [False] * (n - 1) + [True]
    assert outs[-1].mode == REAR_STEER_ACTIVE and outs[-1].alarm_source == SOURCE_RESIDUAL
    assert outs[-1].alarm_time == pytest.approx(1.0 + (n - 1) * DT)  # the N-th sample


def test_threshold_is_strict_and_counts_reset_below_it() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    outs = feed(mon, [0.5, 0.5, 0.5, 0.51, 0.51, 0.49, 0.51, 0.51])
    assert not outs[-1].alarm and outs[-1].residual_count == 2
    assert mon.step(1.0, 0.7).alarm


def test_alarm_is_latched_with_its_time() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    outs = feed(mon, [0.0, 0.8, 0.8, 0.8] + [0.0] * 50 + [-0.1])
    tripped = outs[3]
    assert tripped.alarm and tripped.alarm_time == pytest.approx(3 * DT)
    assert all(o.alarm and o.mode == REAR_STEER_ACTIVE for o in outs[3:])
    assert all(o.alarm_time == tripped.alarm_time for o in outs[3:])
    mon.reset()
    out = mon.step(0.0, 0.0)
    assert not out.alarm and out.alarm_time is None and out.mode == NOMINAL


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_residual_never_trips_and_holds_the_count(bad: float) -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    outs = feed(mon, [0.8, 0.8, bad, bad, bad])
    assert not any(o.alarm for o in outs)
    assert [o.accepted for o in outs] == [True, True, False, False, False]
    assert 'non-finite residual' in outs[2].problem and outs[-1].rejected_samples == 3
    assert outs[-1].residual_count == 2  # held, as if the samples had not arrived
    assert mon.problem_counts == {'non_finite_residual': 3}
    assert mon.step(1.0, 0.8).alarm  # the next valid sample completes the debounce


def test_non_finite_residual_never_clears_the_alarm() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    feed(mon, [0.8] * 3)
    out = mon.step(1.0, math.nan)
    assert out.alarm and not out.accepted and out.alarm_time == pytest.approx(2 * DT)


def test_stale_samples_are_rejected() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    feed(mon, [0.8, 0.8])               # t = 0.00, 0.01
    for t in (0.01, 0.005):             # duplicate and older stamps
        out = mon.step(t, 0.8)
        assert not out.accepted and not out.alarm and 'not newer' in out.problem
    # more than 3 periods behind the caller's clock
    out = mon.step(0.02, 0.8, now=0.02 + 3 * DT + 1e-3)
    assert not out.accepted and not out.alarm and 'behind the clock' in out.problem
    assert out.residual_count == 2 and mon.problem_counts == {'stale': 3}
    out = mon.step(0.02, 0.8, now=0.02 + 3 * DT)  # exactly 3 periods: still fresh
    assert out.accepted and out.alarm and out.alarm_time == pytest.approx(0.02)


def test_stale_or_bad_stamp_never_clears_the_alarm_nor_resets_the_count() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    feed(mon, [0.8, 0.8])
    assert not mon.step(0.005, 0.0).accepted         # stale low sample: count kept
    assert not mon.step(math.nan, 0.0).accepted      # non-finite stamp
    assert mon.step(0.02, 0.8).alarm
    assert mon.step(0.015, 0.0).alarm                # stale, after the trip
    assert mon.problem_counts == {'stale': 2, 'non_finite_stamp': 1}


# --- second residual on ||g_hat|| --------------------------------------------------------------


def test_fault_estimate_residual_is_off_by_default() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0))
    outs = feed(mon, [0.0] * 10, g=[100.0] * 10)
    assert not outs[-1].alarm and outs[-1].accepted
    assert outs[-1].fault_estimate_residual == 0.0 and outs[-1].fault_estimate_threshold == 0.0


def test_fault_estimate_residual_trips_before_the_car_drifts() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0, fault_estimate_threshold=3.0, fault_estimate_debounce=2))
    outs = feed(mon, [0.01] * 6, g=[0.5, 3.5, 0.5, 3.5, 3.5, 0.0])
    assert [o.alarm for o in outs] == [False] * 4 + [True, True]
    assert outs[4].alarm_time == pytest.approx(4 * DT)
    assert outs[4].alarm_source == SOURCE_FAULT_ESTIMATE
    assert outs[4].fault_estimate_residual == 3.5 and outs[4].fault_estimate_threshold == 3.0
    assert outs[4].fault_estimate_count == 2 and outs[4].residual_count == 0
    # a later lateral trip does not overwrite the first alarm's time or source
    outs = feed(mon, [0.9] * 3, t0=1.0, g=[0.0] * 3)
    assert outs[-1].alarm_time == pytest.approx(4 * DT)
    assert outs[-1].alarm_source == SOURCE_FAULT_ESTIMATE


@pytest.mark.parametrize('bad', [None, math.nan, math.inf, -1.0])
def test_invalid_fault_estimate_is_skipped_in_its_channel_only(bad: Optional[float]) -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0, fault_estimate_threshold=3.0))
    outs = feed(mon, [0.8, 0.8, 0.8], g=[5.0, 5.0, bad])
    assert outs[2].alarm and outs[2].alarm_source == SOURCE_RESIDUAL
    assert not outs[2].accepted and 'fault estimate' in outs[2].problem
    assert outs[2].fault_estimate_count == 2 and outs[2].fault_estimate_residual == 0.0
    assert mon.problem_counts == {'invalid_fault_estimate': 1}


def test_either_channel_tripping_alone() -> None:
    mon = ResidualMonitor(MonitorParams(arm_s=0.0, fault_estimate_threshold=3.0))
    outs = feed(mon, [math.nan] * 3, g=[4.0] * 3)  # lateral channel broken, estimate valid
    assert outs[-1].alarm and outs[-1].alarm_source == SOURCE_FAULT_ESTIMATE


# --- residual sign and forms, road exit --------------------------------------------------------


def test_residual_sign_and_forms_on_a_straight_path() -> None:
    path = make_path('straight')
    def flat(x):
        return 0.0
    # car 0.3 m RIGHT of the path: the reference is to its left, r = +0.3 in both forms
    assert residual_from_projection(path.project(10.0, -0.3)) == pytest.approx(0.3)
    assert residual_from_y_ref(10.0, -0.3, flat) == pytest.approx(0.3)
    assert lateral_residual('lateral_offset', projection=path.project(10.0, 0.4)) \
        == pytest.approx(-0.4)
    assert lateral_residual('y_ref', x=10.0, y=0.4, y_ref=flat) == pytest.approx(-0.4)
    with pytest.raises(ValueError):
        lateral_residual('y_ref', x=1.0, y=0.0)
    with pytest.raises(ValueError):
        lateral_residual('lateral_offset')
    with pytest.raises(ValueError):
        lateral_residual('offset', projection=path.project(0.0, 0.0))


def test_y_ref_and_lateral_offset_forms_on_the_double_lane_change() -> None:
    path = make_path('smooth_double_lane_change')
    for x in (20.0, 40.0, 61.0, 80.0):
        y_ref, slope, _ = dlc_reference(x)
        for dy in (-0.4, 0.3):  # car shifted in Y from the path point at X = x
            r_y = residual_from_y_ref(x, y_ref + dy, dlc_reference)  # tuple -> Y_ref
            r_e = residual_from_projection(path.project(x, y_ref + dy))
            assert r_y == pytest.approx(-dy, abs=1e-12)
            assert np.sign(r_e) == np.sign(r_y)
            # perpendicular vs vertical distance: r_e = r_Y*cos(path angle) to first order
            assert r_e == pytest.approx(r_y * math.cos(math.atan(float(slope))), abs=5e-3)


def test_road_exit_margin_is_reported() -> None:
    p = MonitorParams()
    assert p.road_exit_margin == pytest.approx(0.9)
    mon = ResidualMonitor(replace(p, threshold_m=2.0))
    outs = feed(mon, [0.5, 0.95, 0.2, -1.0])
    assert [o.road_exit for o in outs] == [False, True, False, True]
    assert outs[-1].road_exit_time == pytest.approx(DT) and not outs[-1].alarm


def test_params_validation() -> None:
    for bad in ({'threshold_m': 0.0}, {'debounce_samples': 0}, {'debounce_samples': 2.5},
                {'residual': 'y'}, {'fault_estimate_threshold': -1.0},
                {'fault_estimate_debounce': True}, {'vehicle_width_m': 4.0},
                {'period': math.nan}):
        with pytest.raises(ValueError):
            MonitorParams(**bad)


def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, fault_monitor.monitor; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)


# --- on the plant ------------------------------------------------------------------------------

G_THRESHOLD = 3.0  # ||g_hat|| threshold measured below (fault-free max 2.65)


def plant_residuals(scenario: str) -> tuple[float, Optional[float], np.ndarray, np.ndarray,
                                             np.ndarray]:
    """(dt, fault onset, t, r, ||g_hat||): DLC with the front nominal law, others baseline."""
    pytest.importorskip('vehicle_sim')
    from ftc_common.design_model import DesignParams
    from ftc_controller.baseline import BaselineController, BaselineParams
    from ftc_controller.front_nominal import FrontNominalController, FrontNominalParams
    from ftc_observer.fault_estimator import TimeDelayEstimator
    from ftc_observer.smo import SlidingModeObserver
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sc = load_scenario(scenario)
    sim = Simulation(sc)
    veh, period = sim.vehicle, sim.period
    front = None
    if scenario.startswith('haddad2014'):
        front = FrontNominalController(FrontNominalParams.from_vehicle(veh), veh.wheelbase,
                                       period)
    base = BaselineController(BaselineParams.from_vehicle(veh))
    design = DesignParams.from_vehicle(veh)
    obs = SlidingModeObserver(design, period=period)
    tde = TimeDelayEstimator(design, period=period)
    n = sim.n_steps
    t, r, g = np.zeros(n), np.zeros(n), np.zeros(n)
    u_prev = np.zeros(2)
    for k in range(n):
        o = sim.outputs()
        m, sensed = o.measurement, o.sensed
        b = base.step(sensed.lateral_offset, sensed.heading_error, sensed.curvature, m.speed,
                      m.yaw_rate, o.reference_speed)
        steer = b.front_steer if front is None else front.step(
            m.x, m.y, m.heading, o.truth.vx, o.truth.vy, m.yaw_rate, dlc_reference).front_steer
        x = obs.step([m.yaw_rate, sensed.heading_error, sensed.lateral_offset], m.speed,
                     sensed.curvature, u_prev)
        g_hat = tde.step(x.x_hat, m.speed, sensed.curvature, u_prev, x.injection)
        t[k], r[k], g[k] = o.t, lateral_residual('lateral_offset', projection=sensed), \
            float(np.linalg.norm(g_hat))
        u_prev = np.array([steer, 0.0])  # [delta_f command, DeltaMz]: no yaw moment
        sim.step(PlantInputs(front_steer=steer, wheel_torque=b.wheel_torque))
    onset = min((f.onset_s for f in sc.faults), default=None)
    return period, onset, t, r, g


def run_monitor(params: MonitorParams, t: np.ndarray, r: np.ndarray,
                g: np.ndarray) -> MonitorOutput:
    mon = ResidualMonitor(params)
    out = None
    for tk, rk, gk in zip(t, r, g):
        out = mon.step(tk, rk, gk, now=tk)
    assert out is not None and out.rejected_samples == 0
    return out


@pytest.fixture(scope='module')
def faulty_dlc() -> tuple[float, Optional[float], np.ndarray, np.ndarray, np.ndarray]:
    return plant_residuals('haddad2014_double_lane_change')


@pytest.mark.parametrize('scenario', ['haddad2014_double_lane_change_nofault',
                                      'chen2019_case1_lane_change_nofault',
                                      'chen2019_case2_circle_nofault', 'steady_state_circle'])
def test_plant_no_false_alarm_on_fault_free_scenarios(scenario: str) -> None:
    _, _, t, r, g = plant_residuals(scenario)
    assert not run_monitor(MonitorParams(), t, r, g).alarm
    assert not run_monitor(MonitorParams(fault_estimate_threshold=G_THRESHOLD), t, r, g).alarm
    assert np.max(np.abs(r)) < 0.25 and np.max(g) < G_THRESHOLD


def test_plant_lateral_residual_alone_misses_the_compensated_fault(faulty_dlc) -> None:
    # The nominal front law compensates the efficiency drop (max |r| 0.33 m < r_th = 0.5 m):
    # no alarm from the lateral residual, at r_th = 0.5 m or any threshold free of false
    # alarms (>= 0.22 m trips only ~1 s after the onset).
    _, onset, t, r, g = faulty_dlc
    assert not run_monitor(MonitorParams(), t, r, g).alarm
    late = run_monitor(MonitorParams(threshold_m=0.22), t, r, g)
    assert late.alarm and late.alarm_time - onset > 0.9


def test_plant_fault_estimate_residual_detects_within_0_3_s(faulty_dlc) -> None:
    _, onset, t, r, g = faulty_dlc
    out = run_monitor(MonitorParams(fault_estimate_threshold=G_THRESHOLD), t, r, g)
    assert out.alarm and out.alarm_source == SOURCE_FAULT_ESTIMATE
    assert 0.0 < out.alarm_time - onset <= 0.3  # measured 0.23 s (paper: 0.56 s)


def test_nothing_is_judged_before_the_arming_time() -> None:
    """Issue 14 item 5: as the campaigns score it, no sample before arm_s (default 1 s: the
    observer and the estimator converging) counts toward the alarm, however large."""
    mon = ResidualMonitor(MonitorParams(fault_estimate_threshold=3.0))
    assert mon.params.arm_s == 1.0
    outs = feed(mon, [5.0] * 110, g=[10.0] * 110)       # 0 .. 1.09 s, both residuals over
    first = next(k for k, o in enumerate(outs) if o.alarm)
    # counting starts at t = 1.00 s: the third armed sample (1.02 s) trips (debounce 3)
    assert outs[first].alarm_time == pytest.approx(1.02) and first == 102
    assert all(o.residual_count == 0 for o in outs[:100])
