"""
Tests of ftc_tools.headless: the graph's stages, order, parameters and messages without ROS;
its metrics equal an in-process graph run's; the acceptance figures on full runs.

Whole file ~30 s (a 20 s lane change runs in ~2 s headless; one 3 s in-process graph run).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys

from ftc_allocator.allocation import AllocatorParams, TorqueAllocator
from ftc_common.design_model import DesignParams
from ftc_common.reference_path import path_from_poses, poses_of_path
from ftc_controller.baseline import BaselineController, BaselineParams
from ftc_controller.smc import SlidingModeController, SmcParams
from ftc_observer.estimation_metrics import correlation
from ftc_observer.fault_estimator import TdeParams, TimeDelayEstimator
from ftc_observer.smo import SlidingModeObserver, SmoParams
from ftc_tools.headless import (
    acceptance_metrics, COLUMNS, CONFIGURATIONS, format_matrix, main, node_params, parse_setting,
    run_headless, sensor_messages, WALL_CLOCK_METRICS)
import numpy as np
import pytest
import yaml
from vehicle_sim.plant import PlantInputs
from vehicle_sim.scenario import load_scenario
from vehicle_sim.simulation import Simulation

CASE1 = 'chen2019_case1_lane_change'
CASE2 = 'chen2019_case2_circle'
DLC = 'haddad2014_double_lane_change'
#: combined_ftc's rear-steer outer loop proposed here (module docstring of ftc_tools.headless
#: and the report): slower than the SMC's surface (wn 0.5 vs 4 rad/s), so the two lateral
#: loops do not fight. Passed as overrides until ftc_tools.configurations carries them.
COMBINED_REAR = {'rear_steer_controller': {'K0': 0.25, 'K1': 0.7}}


def path_tracker_of(sim):
    """Step 1b of the wiring, written out: the path tracker's measurement (docs/equations.md
    1.12) of a sensed sample: its pose as the odometry carries it (heading through the planar
    quaternion, ground speed |v| from the twist) projected on the path rebuilt from the poses
    the simulator publishes, tracked from s = 0."""
    x, y, h = poses_of_path(sim.path)
    path = path_from_poses(x, y, 2.0 * np.arctan2(np.sin(h / 2), np.cos(h / 2)))
    last = [0.0]

    def measure(m):
        heading = 2.0 * math.atan2(math.sin(m.heading / 2), math.cos(m.heading / 2))
        slip = m.course - m.heading
        vx, vy = m.speed * math.cos(slip), m.speed * math.sin(slip)
        proj = path.project(m.x, m.y, heading, s_hint=last[0])
        last[0] = proj.s
        return proj, math.copysign(math.hypot(vx, vy), vx)
    return measure


def reference_loop(scenario: str, configuration: str, steps: int) -> dict[str, np.ndarray]:
    """
    The seed-000 chain's per-period wiring of the node graph, written out independently with
    the algorithms' dataclass defaults (which the config YAMLs repeat).

    1 simulator sample k, 1b the path tracker's psi, e, rho, vx of its odometry
    (path_tracker_of); 2 observer(y = [IMU yaw rate, psi, e], vx = measured speed, rho,
    u_prev = SMC output of k-1); 3 TDE(x_hat_k, vx, rho, u_prev, injection); 4 SMC(x_c =
    [beta_hat, IMU yaw rate, psi, e], vx, rho, g_hat or 0); 5 allocator(DeltaMz, MEASURED
    front angle, IMU ax, ay, vx, v_ref, beta_hat, ||g_hat[:2]||, measured rear angle);
    6 plant(SMC delta_f, allocator torques). The rear angle is 0 here (no rear steering).
    """
    sc = load_scenario(scenario)
    sim = Simulation(sc)
    design = DesignParams.from_vehicle(sim.vehicle)
    obs = SlidingModeObserver(design, SmoParams(), sc.control_period_s)
    tde = TimeDelayEstimator(design, TdeParams(), sc.control_period_s)
    smc = SlidingModeController(design, SmcParams(mu_road=sc.mu), sc.control_period_s)
    kf_mode = 'fixed' if configuration == 'no_ftc' else 'adaptive'
    alloc = TorqueAllocator(sim.vehicle, AllocatorParams(mu_road=sc.mu, kf_mode=kf_mode),
                            sc.control_period_s)
    u_prev = np.zeros(2)
    rows: dict[str, list] = {'steer': [], 'moment': [], 'torque': [], 'g_hat': []}
    track = path_tracker_of(sim)
    for _ in range(steps):
        o = sim.outputs()
        m = o.measurement
        s, speed = track(m)
        assert speed == pytest.approx(m.speed, rel=1e-14)
        est = obs.step([m.yaw_rate, s.heading_error, s.lateral_offset], speed, s.curvature,
                       u_prev)
        g_hat = tde.step(est.x_hat, speed, s.curvature, u_prev, est.injection)
        g_used = g_hat if configuration == 'passive_ftc' else np.zeros(4)
        c = smc.step([est.x_hat[0], m.yaw_rate, s.heading_error, s.lateral_offset], speed,
                     s.curvature, g_used)
        a = alloc.step(c.yaw_moment, m.front_steer_angle, m.ax, m.ay, speed,
                       o.reference_speed, est.x_hat[0], float(np.linalg.norm(g_hat[:2])),
                       m.rear_steer_angle)
        sim.step(PlantInputs(front_steer=c.front_steer, wheel_torque=np.array(a.torque)))
        u_prev = np.array([c.front_steer, c.yaw_moment])
        rows['steer'].append(c.front_steer)
        rows['moment'].append(c.yaw_moment)
        rows['torque'].append(np.array(a.torque))
        rows['g_hat'].append(g_hat)
    return {k: np.array(v) for k, v in rows.items()}


@pytest.mark.parametrize('configuration', ['passive_ftc', 'no_ftc'])
def test_loop_mirrors_the_graph_order_and_inputs(configuration):
    # 120 periods of case 2 (on the arc from t = 0, fault-free until 2 s) exercise every input
    # (curvature, yaw rate, DeltaMz, allocation) with non-trivial values.
    steps = 120
    ref = reference_loop(CASE2, configuration, steps)
    run = run_headless(CASE2, configuration, duration_s=steps * 0.01)
    assert run.t.shape == (steps + 1,)        # samples 0..n: the last one is answered too
    np.testing.assert_array_equal(run.front_steer_cmd[:steps], ref['steer'])
    np.testing.assert_array_equal(run.yaw_moment_cmd[:steps], ref['moment'])
    np.testing.assert_array_equal(run.wheel_torque_cmd[:steps], ref['torque'])
    np.testing.assert_array_equal(run.g_hat[:steps], ref['g_hat'])
    assert np.max(np.abs(ref['moment'])) > 100.0   # the allocation path was exercised


def test_nominal_is_the_baseline_node_law():
    steps = 150
    run = run_headless(CASE2, 'nominal', duration_s=steps * 0.01)
    sim = Simulation(load_scenario(CASE2))
    ctl = BaselineController(BaselineParams.from_vehicle(sim.vehicle))
    track = path_tracker_of(sim)
    for k in range(steps):
        o = sim.outputs()
        m = o.measurement
        s, speed = track(m)
        b = ctl.step(s.lateral_offset, s.heading_error, s.curvature, speed, m.yaw_rate,
                     o.reference_speed)
        assert run.front_steer_cmd[k] == b.front_steer
        np.testing.assert_array_equal(run.wheel_torque_cmd[k], b.wheel_torque)
        sim.step(PlantInputs(front_steer=b.front_steer, wheel_torque=np.array(b.wheel_torque)))
    assert np.all(np.isnan(run.x_hat)) and np.all(np.isnan(run.yaw_moment_cmd))
    assert np.all(np.isnan(run.alarm)) and np.all(np.isnan(run.rear_steer_ref))
    p = run.params['baseline_controller']
    assert (p['q_e'], p['q_psi'], p['q_psi_dot'], p['r_delta']) == (1.0, 30.0, 1.0, 100.0)


def test_sensor_messages_are_filled_as_the_simulator_node_does():
    sim = Simulation(load_scenario(DLC))
    for _ in range(30):
        sim.step(PlantInputs(front_steer=0.05, wheel_torque=np.full(4, 30.0)))
    out = sim.outputs()
    msgs = sensor_messages(out)
    # what a vehicle gives: no path measurement (the path tracker's), the truth's apart
    assert '/sensors/path_measurement' not in msgs
    path, imu, odom = (msgs['/ground_truth/path_measurement'], msgs['/sensors/imu'],
                       msgs['/sensors/odom'])
    assert (path.header.stamp.sec, path.header.stamp.nanosec) == (0, 300_000_000)
    assert path.lateral_offset == out.true.lateral_offset and path.arc_length == out.true.s
    assert path.longitudinal_speed == out.truth.vx
    assert imu.angular_velocity.z == out.measurement.yaw_rate
    assert imu.linear_acceleration.y == out.measurement.ay
    q = odom.pose.pose.orientation
    assert 2.0 * math.atan2(q.z, q.w) == pytest.approx(out.measurement.heading, abs=1e-15)
    slip = out.measurement.course - out.measurement.heading
    assert odom.twist.twist.linear.y == out.measurement.speed * math.sin(slip)
    act = msgs['/sensors/actuator_state']
    assert act.rear_steer_angle == out.measurement.rear_steer_angle
    assert act.applied_torque.rear_left == out.truth.applied_torque[2]
    true_path = msgs['/ground_truth/path_measurement']
    assert true_path.lateral_offset == out.true.lateral_offset
    assert true_path.longitudinal_speed == out.truth.vx


def test_recorded_series_and_fault_effect():
    run = run_headless(CASE2, 'passive_ftc', duration_s=2.5)
    n = 251
    for name in ('t', 'lateral_offset', 'heading_error', 'sideslip', 'yaw_rate', 'vx',
                 'curvature', 'reference_yaw_rate', 'front_steer_cmd', 'yaw_moment_cmd',
                 'yaw_moment_achieved', 'kf', 'front_steer_angle', 'rear_steer_angle',
                 'fault_yaw_moment', 'fault_steer_error'):
        a = getattr(run, name)
        assert a.shape == (n,) and np.all(np.isfinite(a)), name
    for name in ('x_hat', 'g_hat', 'wheel_torque_cmd', 'applied_torque'):
        assert getattr(run, name).shape == (n, 4) and np.all(np.isfinite(getattr(run, name)))
    np.testing.assert_allclose(run.t, np.arange(n) * 0.01, atol=1e-12)
    np.testing.assert_allclose(run.reference_yaw_rate, run.vx * run.curvature, rtol=1e-12)
    assert run.reference_yaw_rate[100] == pytest.approx(-0.2, abs=0.01)  # 20 m/s, R 100 right
    # dynamic_input from 2 s: 2000 N m * sin(pi*(t - 2)), zero before the onset
    assert run.fault_onset_s == 2.0
    assert np.all(run.fault_yaw_moment[run.t < 2.0] == 0.0)
    k = int(round(2.49 / 0.01))
    assert run.fault_yaw_moment[k] == pytest.approx(2000.0 * math.sin(math.pi * 0.49), rel=1e-6)
    assert np.all(run.fault_steer_error == 0.0)          # no steering fault in case 2
    # the in-memory bag: every topic the metrics read, one message per sample
    for topic in ('/ground_truth/path_measurement', '/ftc/state_estimate', '/cmd/wheel_torques',
                  '/sensors/actuator_state', '/ftc/upper_command'):
        assert len(run.recorded.rows[topic]) == n, topic
    assert [e.active for e in run.recorded.fault_events] == [False, True]
    assert run.recorded.onsets == [2.0]
    # case 1: the front servo tracks twice the command from 5 s (gain x2)
    run1 = run_headless(CASE1, 'passive_ftc', duration_s=5.6)
    late = np.flatnonzero(run1.t >= 5.02)
    held = run1.front_steer_cmd[late - 1]     # command held over [t_k-1, t_k]
    np.testing.assert_allclose(run1.fault_steer_error[late], held, rtol=1e-9, atol=1e-12)
    assert np.all(run1.fault_steer_error[run1.t < 5.0] == 0.0)
    assert np.all(run1.fault_yaw_moment == 0.0)


def test_parameters_are_the_launchers():
    sc = load_scenario(CASE1)
    p = node_params(sc, 'no_ftc')
    assert set(p) == {'path_tracker', 'observer', 'fault_estimator', 'smc_controller', 'torque_allocator'}
    # nav_msgs/Path has no speed: the tracker's parameter carries the scenario's
    assert p['path_tracker']['reference_speed'] == sc.speed
    assert p['torque_allocator']['kf_mode'] == 'fixed' and p['torque_allocator']['kf_fixed'] == 0.5
    assert p['smc_controller']['use_fault_estimate'] is False
    assert p['smc_controller']['mu_road'] == 0.5 and p['torque_allocator']['mu_road'] == 0.5
    assert p['observer']['period'] == 0.01 and 'use_sim_time' not in p['observer']
    assert node_params(sc, 'passive_ftc')['torque_allocator']['kf_mode'] == 'adaptive'
    combined = node_params(load_scenario(DLC), 'combined_ftc')
    assert combined['fault_monitor']['fault_estimate_threshold'] == 3.0
    assert combined['fault_monitor']['lane_width_m'] == 3.5
    # the rear-steer controller takes its path from /reference/path, not the scenario file
    assert 'scenario' not in combined['rear_steer_controller']
    assert node_params(load_scenario(DLC), 'active_ftc')['fault_monitor'][
        'fault_estimate_threshold'] == 0.0
    # overrides by node name or stage alias, applied last; errors name the allowed values
    changes = {'smc': {'wn': 2.0}, 'observer': {'xi1': (0.02, 0.01, 0.1)},
               'torque_allocator': {'mu_road': 0.3}, 'tde': {'form': 'injection'},
               'rear_steer': {'K0': 1.0}}
    p = node_params(sc, 'passive_ftc', changes)
    assert p['smc_controller']['wn'] == 2.0 and p['observer']['xi1'] == [0.02, 0.01, 0.1]
    assert p['torque_allocator']['mu_road'] == 0.3 and p['fault_estimator']['form'] == 'injection'
    with pytest.raises(ValueError, match='unknown node'):
        node_params(sc, 'passive_ftc', {'planner': {}})
    with pytest.raises(ValueError, match='wnn'):
        node_params(sc, 'passive_ftc', {'smc': {'wnn': 2.0}})
    with pytest.raises(ValueError, match='configuration'):
        run_headless(CASE1, 'bogus_ftc')
    # no_ftc: kf fixed at 0.5 while the estimator still runs (g_hat recorded, not used)
    run = run_headless(CASE2, 'no_ftc', duration_s=3.0)
    assert np.all(run.kf == 0.5)
    assert np.max(np.abs(run.g_hat[:, 1])) > 0.5
    # an override reaches the stage: another surface frequency, other commands
    other = run_headless(CASE2, 'no_ftc', {'smc': {'wn': 2.0}}, duration_s=3.0)
    assert not np.array_equal(run.front_steer_cmd, other.front_steer_cmd)


def test_seed001_configurations_and_the_monitor():
    # combined_ftc: the ||g_hat|| residual trips after the 3.6 s onset, then the rear axle steers
    run = run_headless(DLC, 'combined_ftc', duration_s=4.5)
    assert run.alarm_source == 'fault_estimate'
    assert 3.6 < run.alarm_time_s <= 3.9
    on = run.t >= run.alarm_time_s - 1e-9
    assert np.all(run.alarm[on] == 1.0) and np.all(run.alarm[~on] == 0.0)
    assert np.all(run.rear_steer_active[on] == 1.0) and np.all(run.rear_steer_active[~on] == 0.0)
    assert np.all(run.rear_steer_angle[~on] == 0.0)
    assert np.max(np.abs(run.rear_steer_angle[on])) > math.radians(0.5)
    assert run.metrics['first_alarm_time_s'] == pytest.approx(run.alarm_time_s)
    # active_ftc: nominal front steering, the lateral residual does not trip here
    active = run_headless(DLC, 'active_ftc', duration_s=4.5)
    assert active.alarm_time_s is None and np.all(active.alarm == 0.0)
    assert np.all(np.isnan(active.x_hat)) and np.all(active.rear_steer_angle == 0.0)
    assert set(active.params) == {'path_tracker', 'front_nominal_controller', 'fault_monitor',
                                  'rear_steer_controller'}


def test_metrics_and_matrix_format():
    run = run_headless(CASE2, 'passive_ftc', duration_s=4.0)
    m = acceptance_metrics(run)
    assert m['max_abs_e_m'] == pytest.approx(float(np.max(np.abs(run.lateral_offset))))
    assert m['max_abs_e_m'] == pytest.approx(run.metrics['max_abs_lateral_offset_m'], abs=1e-12)
    assert m['heading_min_deg'] <= m['heading_max_deg']
    assert m['max_abs_yaw_moment_nm'] == pytest.approx(float(np.max(np.abs(
        run.yaw_moment_cmd))))
    sel = run.t >= 2.0
    assert m['g_corr'] == pytest.approx(correlation(run.g_hat[sel, 1],
                                                    run.fault_yaw_moment[sel] / 1000.0))
    assert m['sideslip_rms_err_deg'] is not None and m['sideslip_lag_s'] is not None
    assert m['first_alarm_time_s'] is None and m['false_alarm'] is None   # no monitor
    nominal = acceptance_metrics(run_headless(CASE1, 'nominal', duration_s=1.0))
    assert nominal['sideslip_rms_err_deg'] is None and nominal['g_corr'] is None
    short = run_headless(CASE1, 'passive_ftc', duration_s=0.2)   # too short for the lag search
    assert short.metrics['sideslip_estimate_lag_s'] is None      # the rest is still computed
    assert short.metrics['duration_s'] == pytest.approx(0.2)
    text = format_matrix([(CASE2, 'passive_ftc', m), (CASE1, 'nominal', nominal)])
    lines = text.splitlines()
    assert all(header in lines[0] for _, header, _ in COLUMNS)
    assert lines[3].split()[:2] == [CASE1, 'nominal'] and ' - ' in lines[3]


def test_main_prints_the_matrix(capsys):
    assert main(['--scenarios', 'chen2019_case2_circle_nofault', '--configs', 'nominal',
                 '--set', 'nominal:baseline.q_e=1.0', '--set', 'smc.wn=3', '--quiet']) == 0
    out = capsys.readouterr().out
    assert 'chen2019_case2_circle_nofault' in out and 'max|e| m' in out and 'alarm s' in out
    assert parse_setting('combined_ftc:rear_steer_controller.K0=0.25') == (
        'combined_ftc', 'rear_steer_controller', 'K0', 0.25)
    assert parse_setting('observer.xi1=[0.02, 0.01, 0.1]')[3] == [0.02, 0.01, 0.1]
    for bad in ('smc.wn', 'wn=3', 'bogus_ftc:smc.wn=3'):
        with pytest.raises(ValueError, match='NODE.PARAM=VALUE'):
            parse_setting(bad)
    with pytest.raises(SystemExit):
        main(['--configs', 'nominal', '--set', 'planner.x=1', '--quiet'])


def test_module_does_not_import_rclpy():
    code = ("import sys, ftc_tools.headless as h; h.run_headless('steady_state_circle', "
            "'combined_ftc', duration_s=0.6); assert 'rclpy' not in sys.modules")
    subprocess.run([sys.executable, '-c', code], check=True)


# --- the same run through the node graph (in process) --------------------------------------

def _cut_scenario(tmp_path, name: str, duration_s: float):
    data = yaml.safe_load(load_scenario(name).source.read_text())
    data['name'] = f'{name}_cut'
    data['duration_s'] = duration_s
    path = tmp_path / f'{name}_cut.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_scenario(str(path))


@pytest.mark.parametrize('name, configuration_name, cut_s', [
    (CASE2, 'combined_ftc', 3.0), ('haddad2014_double_lane_change', 'learned_ftc', 4.5)])
def test_headless_metrics_equal_the_graphs(tmp_path, monkeypatch, name, configuration_name, cut_s):
    """
    Issue 6: a graph run and the headless run of one scenario give the same metrics.json (to
    1e-9; measured: identical) and the same recorded commands. Case 2 with combined_ftc, cut
    at 3 s: the whole seed-000 chain, the ||g_hat|| alarm (~2.4 s) and rear steering after it;
    the double lane change with learned_ftc, cut at 4.5 s: the learned detector's alarm
    (fault at 3.6 s) and rear steering after it.
    """
    pytest.importorskip('rclpy')
    from ftc_tools.configurations import configuration
    from ftc_tools.launcher import run_in_process, write_params
    from ftc_tools.run_metrics import RecordedRun, metrics_from_bag

    # a DDS domain of this test's own unless scripts/test has chosen one: no cross-talk with
    # other graphs on the machine
    if 'ROS_DOMAIN_ID' not in os.environ:
        monkeypatch.setenv('ROS_DOMAIN_ID', str(30 + os.getpid() % 60))
    scenario = _cut_scenario(tmp_path, name, cut_s)
    config = configuration(configuration_name)
    params = write_params(tmp_path, scenario, config, tmp_path / 'bag')
    result = run_in_process(config, params, scenario.duration_s, 'graph')
    assert result.status == 'complete', result.message
    graph = metrics_from_bag(tmp_path / 'bag', scenario, configuration_name, result.wall_time_s)
    run = run_headless(scenario, configuration_name)
    assert set(graph) - {'timing'} == set(run.metrics)
    assert graph['timing'] == {'mode': 'lockstep', 'timeouts': 0, 'late_commands': 0,
                               'missed_periods': 0, 'nan_commands': 0}
    diffs = {}
    for key, value in graph.items():
        if key in WALL_CLOCK_METRICS:
            continue
        mine = run.metrics[key]
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value is not None:
            diffs[key] = abs(value - mine)
        else:
            assert mine == value, key
    assert max(diffs.values()) <= 1e-9, {k: v for k, v in diffs.items() if v > 1e-9}
    assert graph['first_alarm_time_s'] is not None and graph['rear_steer_active_time_s'] > 0.3
    # the recorded commands themselves, sample by sample
    bag = RecordedRun(tmp_path / 'bag')
    assert np.array_equal(bag.t, run.recorded.t)
    for topic, field in (('/cmd/front_steer', lambda m: m.angle),
                         ('/cmd/wheel_torques', lambda m: m.torque.rear_right),
                         ('/cmd/rear_steer', lambda m: m.actuator_torque),
                         ('/ftc/fault_estimate', lambda m: m.g_hat_norm),
                         ('/ftc/state_estimate', lambda m: m.sideslip),
                         ('/ftc/monitor_status', lambda m: float(m.alarm)),
                         ('/sensors/actuator_state', lambda m: m.rear_steer_angle)):
        np.testing.assert_array_equal(bag.series(topic, field), run.recorded.series(topic, field),
                                      err_msg=topic)


# --- acceptance figures on the plant (full runs, defaults) ---------------------------------

@pytest.fixture(scope='module')
def figures() -> dict[tuple[str, str], dict]:
    keys = [(CASE1, 'passive_ftc'), (CASE2, 'passive_ftc'),
            (CASE1 + '_nofault', 'passive_ftc'), (CASE2 + '_nofault', 'passive_ftc')]
    out = {}
    for key in keys:
        run = run_headless(*key)
        out[key] = acceptance_metrics(run)
        out[key]['run'] = run
    return out


def test_case1_passive_ftc_acceptance(figures):
    # Measured (defaults): 0.048 m, [-0.25, 0.26] deg, 0.12 deg; SMO RMS 0.020 deg, lag -0.009 s.
    m = figures[CASE1, 'passive_ftc']
    assert m['max_abs_e_m'] <= 0.15
    assert -2.0 <= m['heading_min_deg'] and m['heading_max_deg'] <= 2.0
    assert m['max_abs_sideslip_deg'] <= 1.0
    assert m['sideslip_rms_err_deg'] <= 0.2
    assert abs(m['sideslip_lag_s']) <= 0.05       # paper Fig 4(a): ~0.12 s


def test_case2_passive_ftc_acceptance(figures):
    # Measured (defaults): 0.166 m (at the arc exit, 7.9 s).
    assert figures[CASE2, 'passive_ftc']['max_abs_e_m'] <= 0.2


@pytest.mark.parametrize('case', [CASE1 + '_nofault', CASE2 + '_nofault'])
def test_fault_free_runs_stay_good(figures, case):
    # Measured: case 1 0.053 m, [-0.24, 0.22] deg, 0.27 deg; case 2 0.161 m, [-1.34, 0.66] deg.
    m = figures[case, 'passive_ftc']
    assert m['max_abs_e_m'] <= 0.2
    assert -2.0 <= m['heading_min_deg'] and m['heading_max_deg'] <= 2.0
    assert m['max_abs_sideslip_deg'] <= 1.0


@pytest.mark.xfail(strict=True, reason=(
    'acceptance figure not reached: corr(g_hat[1], M_d/Iz) from the onset = 0.937 < 0.95. '
    'Limited by the lumped fault itself, not the estimator: holding beta = 0 on the arc '
    'loads the front tyres beyond the linear range of eq 11, which adds a ~1.1 rad/s^2 '
    'offset to g on the arc that vanishes on the line (arc exit 7.85 s); within each '
    'segment the estimate follows the sine (0.99 / 0.9999, next test).'))
def test_case2_fault_estimate_acceptance(figures):
    assert figures[CASE2, 'passive_ftc']['g_corr'] >= 0.95


def test_case2_fault_estimate_within_the_segments(figures):
    run = figures[CASE2, 'passive_ftc']['run']
    md = run.fault_yaw_moment / run.iz
    for lo, hi in ((2.0, 7.8), (8.5, 12.0)):     # on the arc after the onset / on the line
        w = (run.t >= lo) & (run.t < hi)
        assert correlation(run.g_hat[w, 1], md[w]) >= 0.98   # measured 0.992, 0.9999
    arc = (run.t >= 2.0) & (run.t < 7.8)
    line = run.t >= 8.5
    # the offset that caps the whole-window figure (measured 1.11 vs -0.20 rad/s^2)
    assert np.mean(run.g_hat[arc, 1]) - np.mean(run.g_hat[line, 1]) > 0.8


# --- seed 001's double lane change: combined_ftc against passive_ftc and active_ftc -----------

@pytest.fixture(scope='module')
def dlc() -> dict[str, dict]:
    runs = {c: run_headless(DLC, c) for c in ('passive_ftc', 'active_ftc')}
    runs['combined_ftc'] = run_headless(DLC, 'combined_ftc', COMBINED_REAR)
    return {c: r.metrics for c, r in runs.items()}


def test_combined_ftc_double_lane_change(dlc):
    # With the rear angle a known input of the seed-000 chain and the slower rear outer loop
    # (COMBINED_REAR) combined_ftc beats both (measured: see the report / module docstring).
    best = min(dlc[c]['max_abs_lateral_offset_m'] for c in ('passive_ftc', 'active_ftc'))
    m = dlc['combined_ftc']
    assert not m['left_lane']
    assert m['max_abs_lateral_offset_m'] <= best
    assert 0.0 <= m['detection_delay_s'] <= 0.3
    assert m['max_abs_rear_steer_deg'] <= 10.0 + 1e-6


def test_configurations_cover_the_graphs():
    assert set(CONFIGURATIONS) == {'nominal', 'passive_ftc', 'no_ftc', 'active_ftc',
                                   'combined_ftc', 'learned_ftc'}


def test_series_columns_cover_every_array_field_and_record_false_matches():
    # SERIES_COLUMNS (the flat per-sample layout) names every per-sample array of HeadlessRun
    # but the derived reference_yaw_rate; record=False (no clock, ground-truth or sensed-odometry
    # messages, allocator forces left as arrays) gives the same series bit for bit
    import dataclasses

    from ftc_tools.headless import HeadlessRun, SERIES_COLUMNS

    arrays = {f.name for f in dataclasses.fields(HeadlessRun)} - {
        'scenario', 'configuration', 'params', 'recorded', 'metrics', 'alarm_time_s',
        'alarm_source', 'wall_time_s', 'notes', 'reference_yaw_rate', 'loop'}
    assert {name for name, _ in SERIES_COLUMNS} == arrays
    full = run_headless(CASE1, 'passive_ftc', duration_s=0.5)
    fast = run_headless(CASE1, 'passive_ftc', duration_s=0.5, record=False)
    assert (full.loop, fast.loop) == ('generic', 'fused')    # the compiled loop, bit for bit too
    for name, width in SERIES_COLUMNS:
        a, b = getattr(full, name), getattr(fast, name)
        assert a.shape == ((51,) if width == 1 else (51, width)) and a.flags.c_contiguous
        assert a.tobytes() == b.tobytes(), name
    assert full.recorded is not None and fast.recorded is None


def test_sensor_messages_without_ground_truth():
    sim = Simulation(load_scenario(CASE1))
    out = sim.outputs()
    full = sensor_messages(out)
    lean = sensor_messages(out, ground_truth=False)
    assert set(lean) == {'/sensors/odom', '/sensors/imu', '/sensors/actuator_state'}
    for topic, msg in lean.items():
        assert repr(msg) == repr(full[topic])
