"""
Time-delay fault estimator (ftc_observer.fault_estimator, seed 000 eq 16), no ROS.

Hand-computed reference values, the low pass, a matched yaw-channel sine fault on the exactly
simulated linear model (eq 11, ZOH) observed by the SMO, and seed 000 case 2 on the real
plant (sine yaw-moment disturbance 2000 N m at 0.5 Hz from 2 s, closed with the baseline
LQR): correlation of g_hat[1] with the injected 2000/Iz*sin(...) [rad/s^2].

Measured figures: ``python src/ftc_observer/test/test_fault_estimator.py`` (or pytest -s).
"""
from __future__ import annotations

import math
import subprocess
import sys
from typing import Any, Optional

import numpy as np
import pytest
import scipy.linalg

from ftc_common.design_model import A, B, B_rear, coefficients, DesignParams, E
from ftc_observer.estimation_metrics import (
    correlation, estimate_lag_s, lagged_correlation)
from ftc_observer.fault_estimator import TdeParams, TimeDelayEstimator
from ftc_observer.luenberger import LuenbergerObserver, LuenbergerParams
from ftc_observer.smo import SlidingModeObserver, SmoParams

P = DesignParams()
PERIOD = 0.01  # [s]
VX = 20.0      # [m/s]
RAW = TdeParams(lowpass_tau=0.0)


# --- reference values ------------------------------------------------------------------------

def test_paper_form_reference_value():
    # eq 16 at sample k: (x_k-1 - x_k-2)/dt - f(x_k-1; vx_k-1, rho_k-1) - B*u_k-1, by hand:
    # x_k-2 = 0, x_k-1 = [0.001, 0.01, 0, 0], vx = 20, rho = 0, u_k-1 = [0.01 rad, 100 N m]:
    # (x_k-1 - x_k-2)/dt = [0.1, 1, 0, 0]
    # f(x_k-1) = [-6.25e-3 - 1.0271875e-2, -8.7e-3 - 3.797325e-2, 0.01, 20*0.001]
    # B*u = [0.0375, 0.477 + 0.1, 0, 0]
    tde = TimeDelayEstimator(P, RAW, PERIOD)
    u = np.array([0.01, 100.0])
    np.testing.assert_array_equal(tde.step(np.zeros(4), VX, 0.0, u), np.zeros(4))
    np.testing.assert_array_equal(tde.step([0.001, 0.01, 0.0, 0.0], VX, 0.0, u), np.zeros(4))
    assert not tde.ready  # zeros until two x_hat samples are behind the current one
    g = tde.step([5.0, 5.0, 5.0, 5.0], 30.0, 0.5, u)  # x_k, vx_k, rho_k not used yet
    np.testing.assert_allclose(g, [0.079021875, 0.46967325, -0.01, -0.02], rtol=1e-12)
    assert tde.ready


def test_paper_form_uses_the_previous_samples_speed_and_curvature():
    tde = TimeDelayEstimator(P, RAW, PERIOD)
    x1 = np.array([0.001, 0.01, 0.002, 0.1])
    tde.step(np.zeros(4), 10.0, 0.0, np.zeros(2))
    tde.step(x1, 10.0, 0.004, np.zeros(2))
    g = tde.step(np.zeros(4), 20.0, 0.0, np.zeros(2))
    c = coefficients(P, 10.0)  # vx_k-1 = 10 m/s; rho_k-1 = 0.004
    f1 = np.array([c.a1 * x1[0] + c.a2 * x1[1], c.a3 * x1[0] + c.a4 * x1[1],
                   x1[1] - 10.0 * 0.004, 10.0 * (x1[2] + x1[0])])
    np.testing.assert_allclose(g, x1 / PERIOD - f1, rtol=1e-12)


def test_injection_form_and_low_pass():
    inj = np.array([0.1, 2.0, -0.05, 0.3])
    tde = TimeDelayEstimator(P, TdeParams(form='injection', lowpass_tau=0.0), PERIOD)
    np.testing.assert_array_equal(tde.step(np.zeros(4), VX, 0.0, np.zeros(2), inj), inj)
    with pytest.raises(ValueError, match='injection'):
        tde.step(np.zeros(4), VX, 0.0, np.zeros(2))
    # Low pass (tau_g = 0.02 s) discretised exactly: g += (1 - exp(-dt/tau))*(raw - g),
    # started at the first raw value; here a unit step after one zero sample.
    tde = TimeDelayEstimator(P, TdeParams(form='injection', lowpass_tau=0.02), PERIOD)
    tde.step(np.zeros(4), VX, 0.0, np.zeros(2), np.zeros(4))
    alpha = 1.0 - math.exp(-0.5)
    for n in range(1, 6):
        g = tde.step(np.zeros(4), VX, 0.0, np.zeros(2), np.ones(4))
        np.testing.assert_allclose(g, 1.0 - (1.0 - alpha) ** n, rtol=1e-12)


def test_non_finite_input_is_skipped_and_reset():
    tde = TimeDelayEstimator(P, RAW, PERIOD)
    for x in (np.zeros(4), np.full(4, 0.01), np.full(4, 0.02)):
        g = tde.step(x, VX, 0.0, np.zeros(2))
    np.testing.assert_array_equal(tde.step(np.full(4, np.nan), VX, 0.0, np.zeros(2)), g)
    assert tde.invalid_inputs == 1
    tde.reset()
    assert not tde.ready and tde.invalid_inputs == 0
    np.testing.assert_array_equal(tde.step(np.zeros(4), VX, 0.0, np.zeros(2)), np.zeros(4))
    with pytest.raises(ValueError):
        TdeParams(form='delayed')
    with pytest.raises(ValueError):
        TdeParams(lowpass_tau=-0.01)


def test_paper_form_subtracts_the_known_rear_input():
    # As test_paper_form_reference_value, with rear angles d_r = 0.01, 0.03, 0.5 rad at
    # k-2, k-1, k: the effect B_rear(vx_k-1)*(d_r_k-2 + d_r_k-1)/2 over [t_k-2, t_k-1] is
    # removed, B_rear = [2.5, -39, 0, 0] at 20 m/s, mean 0.02 rad: [0.05, -0.78, 0, 0];
    # d_r_k (0.5) only enters at the next sample.
    tde = TimeDelayEstimator(P, RAW, PERIOD)
    u = np.array([0.01, 100.0])
    tde.step(np.zeros(4), VX, 0.0, u, rear_steer=0.01)
    tde.step([0.001, 0.01, 0.0, 0.0], VX, 0.0, u, rear_steer=0.03)
    g = tde.step([5.0, 5.0, 5.0, 5.0], 30.0, 0.5, u, rear_steer=0.5)
    np.testing.assert_allclose(g, [0.029021875, 1.24967325, -0.01, -0.02], rtol=1e-12)
    # non-finite rear angle: skipped like any other input
    assert np.array_equal(tde.step(np.zeros(4), VX, 0.0, u, rear_steer=math.inf), g)
    assert tde.invalid_inputs == 1
    # the injection form needs no model: the observer's injection already excludes d_r
    inj = np.array([0.1, 2.0, -0.05, 0.3])
    tde = TimeDelayEstimator(P, TdeParams(form='injection', lowpass_tau=0.0), PERIOD)
    np.testing.assert_array_equal(tde.step(np.zeros(4), VX, 0.0, u, inj, rear_steer=0.2), inj)


# --- exact linear model with a matched sine fault -------------------------------------------

def _simulate(observer: Any, params: TdeParams, t_end: float = 8.0) -> dict[str, np.ndarray]:
    """
    Eq 11 simulated exactly (ZOH at PERIOD) with g = [0, 2*sin(pi*(t - 1)), 0, 0] for t >= 1 s.

    Inputs as in test_smo: delta_f = 0.02*sin(pi*t), DeltaMz = 300*sin(0.6*pi*t), rho = 0.002.
    """
    c = coefficients(P, VX)
    m = np.zeros((8, 8))
    m[:4, :4], m[:4, 4:6], m[:4, 6] = A(c), B(c), E(c)
    m[1, 7] = 1.0
    phi = scipy.linalg.expm(m * PERIOD)
    ad, bd = phi[:4, :4], phi[:4, 4:]
    rho = 0.002
    tde = TimeDelayEstimator(P, params, PERIOD)
    x, u = np.zeros(4), np.zeros(2)
    observer.reset(x)
    rows: dict[str, list[Any]] = {'t': [], 'g': [], 'g_hat': []}
    for k in range(int(round(t_end / PERIOD)) + 1):
        t = k * PERIOD
        out = observer.step(x[1:], VX, rho, u)
        rows['g_hat'].append(tde.step(out.x_hat, VX, rho, u, out.injection))
        g = 2.0 * math.sin(math.pi * (t - 1.0)) if t >= 1.0 else 0.0
        rows['t'].append(t)
        rows['g'].append(g)
        u = np.array([0.02 * math.sin(math.pi * t), 300.0 * math.sin(0.6 * math.pi * t)])
        x = ad @ x + bd @ np.array([u[0], u[1], rho, g])
    return {key: np.array(value) for key, value in rows.items()}


#: Gamma = C' (Issue A): the injection map matched to a yaw-channel fault g = [0, g, 0, 0]'.
OUTPUT_MAP = SmoParams(injection_map='output')


@pytest.mark.parametrize('form', ['paper', 'injection'])
def test_tracks_a_matched_sine_fault_on_the_linear_model(form):
    run = _simulate(SlidingModeObserver(P, OUTPUT_MAP, PERIOD), TdeParams(form=form))
    w = run['t'] >= 2.0
    t, g, gh = run['t'][w], run['g'][w], run['g_hat'][w]
    lag = estimate_lag_s(t, gh[:, 1], g, max_lag_s=0.2)
    # Expected delay: eq 16 estimates g over [t_k-2, t_k-1] (paper form; ~1.5 dt) or
    # [t_k-1, t_k] (injection; ~0.5 dt) plus the low pass (~tau_g = 0.02 s at 0.5 Hz):
    # 0.035 s and 0.025 s (measured 0.033, 0.028). Bounds: +-1.5 periods around them.
    expected = {'paper': 0.035, 'injection': 0.025}[form]
    assert abs(lag - expected) <= 0.015
    # Apart from that delay the shape is exact: lagged correlation >= 0.999 (measured
    # 0.99996), and the zero-shift correlation is what a pure 33 ms delay of a 0.5 Hz sine
    # gives, cos(2*pi*0.5*0.033) = 0.9946 (measured 0.9948 / 0.9960); 0.99 is the floor.
    best = max(lagged_correlation(gh[:, 1], g, k) for k in range(8))
    assert best >= 0.999
    assert correlation(gh[:, 1], g) >= 0.99
    # Nothing leaks into the other channels: < 2.5 % of the 2 rad/s^2 amplitude (measured
    # max 0.031, in the lateral-offset channel [m/s]).
    assert np.max(np.abs(gh[:, [0, 2, 3]])) < 0.05


@pytest.mark.parametrize('form', ['paper', 'injection'])
def test_default_steering_matched_map_on_a_yaw_channel_fault(form):
    # The default map (SmoParams: 'steering_matched') is matched to front-axle faults; on this
    # pure yaw-channel fault it still estimates g[1] (measured lag 0.042 / 0.037 s, lagged
    # correlation 0.99998, zero-shift 0.991 / 0.993), but it also injects (b1/b2)*lambda_gamma
    # on beta, so the beta channel shows ~(b1/b2)*g_hat[1] (measured deviation 0.049) and the
    # resulting beta error the lateral-offset channel (measured 0.39 m/s).
    run = _simulate(SlidingModeObserver(P, SmoParams(), PERIOD), TdeParams(form=form))
    w = run['t'] >= 2.0
    t, g, gh = run['t'][w], run['g'][w], run['g_hat'][w]
    expected = {'paper': 0.035, 'injection': 0.025}[form]
    assert 0.0 <= estimate_lag_s(t, gh[:, 1], g, max_lag_s=0.2) - expected <= 0.02
    assert max(lagged_correlation(gh[:, 1], g, k) for k in range(8)) >= 0.999
    assert correlation(gh[:, 1], g) >= 0.99
    np.testing.assert_allclose(gh[:, 0], 3.75 / 47.7 * gh[:, 1], atol=0.06)
    assert np.max(np.abs(gh[:, 2])) < 0.05


def test_luenberger_based_tde_lags_more_than_the_smo_based_one():
    # Without switching the Luenberger estimate absorbs the fault slowly (poles -10..-16):
    # the TDE on it is late and beta is biased (measured lag 0.088 vs 0.033 s).
    lags = []
    for observer in (SlidingModeObserver(P, SmoParams(), PERIOD),
                     LuenbergerObserver(P, LuenbergerParams(), PERIOD)):
        run = _simulate(observer, TdeParams())
        w = run['t'] >= 2.0
        lags.append(estimate_lag_s(run['t'][w], run['g_hat'][w, 1], run['g'][w], 0.2))
    assert lags[0] + 0.03 < lags[1]


# --- known rear-steer input on the exact linear model (docs/equations.md 4.3 item 1) ---------------

def _simulate_rear(observer: Any, params: TdeParams, rear: Optional[float], d_r: float = 0.0,
                   t_end: float = 4.0) -> dict[str, np.ndarray]:
    """
    Eq 11 + B_rear*d_r simulated exactly (ZOH at PERIOD), no fault; inputs as in _simulate.

    ``rear`` is what the observer and the estimator are told (None: nothing passed).
    """
    c = coefficients(P, VX)
    m = np.zeros((8, 8))
    m[:4, :4], m[:4, 4:6], m[:4, 6], m[:4, 7] = A(c), B(c), E(c), B_rear(c)
    phi = scipy.linalg.expm(m * PERIOD)
    ad, bd = phi[:4, :4], phi[:4, 4:]
    rho = 0.002
    tde = TimeDelayEstimator(P, params, PERIOD)
    x, u = np.zeros(4), np.zeros(2)
    observer.reset(x)
    kw = {} if rear is None else {'rear_steer': rear}
    rows: dict[str, list[Any]] = {'t': [], 'g_hat': []}
    for k in range(int(round(t_end / PERIOD)) + 1):
        t = k * PERIOD
        out = observer.step(x[1:], VX, rho, u, **kw)
        rows['g_hat'].append(tde.step(out.x_hat, VX, rho, u, out.injection, **kw))
        rows['t'].append(t)
        u = np.array([0.02 * math.sin(math.pi * t), 300.0 * math.sin(0.6 * math.pi * t)])
        x = ad @ x + bd @ np.array([u[0], u[1], rho, d_r])
    return {key: np.array(value) for key, value in rows.items()}


@pytest.mark.parametrize('form', ['paper', 'injection'])
def test_rear_steer_zero_is_eq16(form):
    for observer in (SlidingModeObserver(P, SmoParams(), PERIOD),
                     LuenbergerObserver(P, LuenbergerParams(), PERIOD)):
        before = _simulate_rear(observer, TdeParams(form=form), None)
        zero = _simulate_rear(observer, TdeParams(form=form), 0.0)
        np.testing.assert_array_equal(before['g_hat'], zero['g_hat'])


@pytest.mark.parametrize('observer, form', [
    (SlidingModeObserver(P, SmoParams(), PERIOD), 'paper'),
    (SlidingModeObserver(P, SmoParams(), PERIOD), 'injection'),
    (LuenbergerObserver(P, LuenbergerParams(), PERIOD), 'paper'),
    (LuenbergerObserver(P, LuenbergerParams(), PERIOD), 'injection')],
    ids=['smo-paper', 'smo-injection', 'luenberger-paper', 'luenberger-injection'])
def test_a_known_constant_rear_angle_is_no_fault(observer, form):
    # 1 deg of rear steer: b5*d_r = -0.68 rad/s^2 in the yaw channel. Told the angle, g1_hat
    # (the channels eqs 21 and 32' use) is the one of the same run without rear steer (which
    # holds the inputs' own TDE errors, e.g. the paper form's B*(u_k-1 - u_k-2)): measured
    # max difference after 0.5 s SMO 2e-3 / 3e-4, Luenberger 2e-3 / 2e-14 rad/s^2 (paper /
    # injection form; the paper form's is eq 16's O(dt) term ~A*(x_k-1 - x_k-2)/2 of the
    # rear-induced motion). (The open-loop turn the rear angle causes also gives the paper
    # form's lateral-offset channel eq 16's O(dt) term e_ddot*dt/2 = vx*gamma*dt/2, 0.03 m/s
    # here, as any yaw would; not a rear-steer effect.) Not told, the rear axle is
    # reported as a fault of about b5*d_r (measured mean g_hat[1] -0.77 (SMO), -0.52
    # (Luenberger)).
    d_r = math.radians(1.0)
    yaw_effect = abs(B_rear(coefficients(P, VX))[1] * d_r)
    reference = _simulate_rear(observer, TdeParams(form=form), None, 0.0)
    told = _simulate_rear(observer, TdeParams(form=form), d_r, d_r)
    blind = _simulate_rear(observer, TdeParams(form=form), None, d_r)
    late = told['t'] >= 0.5
    g1_diff = told['g_hat'][late, :2] - reference['g_hat'][late, :2]
    assert np.max(np.abs(g1_diff)) < 0.01 * yaw_effect
    assert abs(np.mean(blind['g_hat'][late, 1] - reference['g_hat'][late, 1])) > 0.5 * yaw_effect


# --- real plant: seed 000 case 2 with the baseline LQR ----------------------------------------

def record_case2() -> dict[str, np.ndarray]:
    """
    Case 2 closed with the baseline LQR: observer inputs, true state, injected disturbance.

    x_true = [sideslip, yaw rate, true heading error, true lateral offset] (the eq 11 state
    of the plant), g_true = yaw_moment_disturbance/Iz [rad/s^2] (the injected g[1]).
    """
    from ftc_controller.baseline import BaselineController, BaselineParams
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario('chen2019_case2_circle'))
    ctl = BaselineController(BaselineParams.from_vehicle(sim.vehicle))
    rows: dict[str, list[Any]] = {k: [] for k in ('t', 'y', 'vx', 'rho', 'u_prev', 'x_true',
                                                  'g_true')}
    u_prev = np.zeros(2)
    while not sim.finished:
        o = sim.outputs()
        m, s, tr = o.measurement, o.sensed, o.truth
        cmd = ctl.step(s.lateral_offset, s.heading_error, s.curvature, m.speed, m.yaw_rate,
                       o.reference_speed)
        for key, value in (('t', o.t), ('y', [m.yaw_rate, s.heading_error, s.lateral_offset]),
                           ('vx', m.speed), ('rho', s.curvature), ('u_prev', u_prev),
                           ('x_true', [tr.sideslip, tr.yaw_rate, o.true.heading_error,
                                       o.true.lateral_offset]),
                           ('g_true', tr.yaw_moment_disturbance / sim.vehicle.Iz)):
            rows[key].append(value)
        sim.step(PlantInputs(front_steer=cmd.front_steer,
                             wheel_torque=np.array(cmd.wheel_torque)))
        u_prev = np.array([cmd.front_steer, 0.0])  # DeltaMz = 0: the baseline only steers
    return {key: np.array(value) for key, value in rows.items()}


def estimate_case2(rec: dict[str, np.ndarray], observer: Any = None,
                   params: TdeParams | None = None) -> np.ndarray:
    """g_hat (n, 4) on the recorded run; observer None = the TRUE state fed to the TDE."""
    tde = TimeDelayEstimator(P, params or TdeParams(), PERIOD)
    out = []
    for y, vx, rho, u, x in zip(rec['y'], rec['vx'], rec['rho'], rec['u_prev'], rec['x_true']):
        if observer is None:
            out.append(tde.step(x, vx, rho, u))
        else:
            o = observer.step(y, vx, rho, u)
            out.append(tde.step(o.x_hat, vx, rho, u, o.injection))
    return np.array(out)


def tde_figures(g_hat: np.ndarray, rec: dict[str, np.ndarray]) -> dict[str, float]:
    """Correlation of g_hat[1] with the injected g from the fault onset (2 s), lag [s]."""
    t, g = rec['t'], rec['g_true']
    w = t >= 2.0
    line = t >= 8.3  # on the straight line after the arc (ends at 7.85 s)
    return {'corr': correlation(g_hat[w, 1], g[w]),
            'corr_line': correlation(g_hat[line, 1], g[line]),
            'lag_s': estimate_lag_s(t[w], g_hat[w, 1], g[w], max_lag_s=0.3)}


@pytest.fixture(scope='module')
def case2() -> dict[str, np.ndarray]:
    return record_case2()


@pytest.mark.xfail(strict=True, reason=(
    'acceptance figure not reached: corr(g_hat[1], injected) = 0.936 (default, low pass '
    '0.02 s; 0.943 without it; 0.942 with the output injection map) < 0.95. Limited by the '
    'closed loop, not the estimator: the '
    'baseline LQR lets the car reach 8 deg sideslip at 0.69 g on the arc, where the linear '
    'tyres of eq 11 are far off, so the lumped g itself is not the injected sine; eq 16 fed '
    'with the TRUE state reaches only 0.950 (0.953 without the low pass; next test).'))
def test_case2_tde_correlation_acceptance(case2):
    # Project acceptance figure: correlation of g_hat[1] with the injected disturbance
    # >= 0.95 over the fault (t >= 2 s). Not relaxed; marked xfail while it is not reached.
    fig = tde_figures(estimate_case2(case2, SlidingModeObserver(P, SmoParams(), PERIOD)), case2)
    assert fig['corr'] >= 0.95


def test_case2_estimator_is_close_to_the_ideal_tde(case2):
    # The case-2 fault is a yaw moment: Gamma = C' is its matched injection map.
    ours = tde_figures(estimate_case2(case2, SlidingModeObserver(P, OUTPUT_MAP, PERIOD)),
                       case2)
    default = tde_figures(estimate_case2(case2, SlidingModeObserver(P, SmoParams(), PERIOD)),
                          case2)
    ideal = tde_figures(estimate_case2(case2, None), case2)
    print(f"\ncase 2 TDE g_hat[1]: SMO-based corr {ours['corr']:.4f} "
          f"(line {ours['corr_line']:.4f}, lag {ours['lag_s']:+.3f} s); "
          f"true-state eq 16 corr {ideal['corr']:.4f} (line {ideal['corr_line']:.4f})")
    # The SMO costs at most 0.01 of correlation against eq 16 on perfect state knowledge
    # (measured 0.942 vs 0.950): the observer is not what limits the acceptance figure.
    assert ours['corr'] >= ideal['corr'] - 0.01
    # The default steering-matched map puts part of this yaw-moment fault on beta and costs
    # a little more (measured 0.936): at most 0.02.
    assert default['corr'] >= ideal['corr'] - 0.02
    # Once the car is back in the tyres' linear range (straight line after the arc) the
    # estimate follows the injected sine closely (measured 0.992).
    assert ours['corr_line'] >= 0.98
    assert default['corr_line'] >= 0.98  # measured 0.991
    # Delay: ~1.5 periods of eq 16 + the 0.02 s low pass (measured 0.05 s, the plant adds
    # its own phase); 0.1 s is the paper's "real time" order (Fig 4(b)).
    assert 0.0 <= ours['lag_s'] <= 0.1


def test_module_does_not_import_rclpy() -> None:
    code = "import sys, ftc_observer.fault_estimator; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, '-c', code], check=True)


def print_figures() -> None:
    """Case-2 TDE figures: SMO / Luenberger / true state, both forms, with and without LP."""
    rec = record_case2()
    observers = {'SMO': lambda: SlidingModeObserver(P, SmoParams(), PERIOD),
                 'SMO output': lambda: SlidingModeObserver(P, OUTPUT_MAP, PERIOD),
                 'Luenberger': lambda: LuenbergerObserver(P, LuenbergerParams(), PERIOD),
                 'true state': lambda: None}
    print('chen2019_case2_circle: g_hat[1] vs injected 2000/Iz*sin(pi*(t - 2)), t >= 2 s')
    print(f"  {'state source':12s} {'form':10s} {'tau_g':>6s} {'corr':>7s} {'line':>7s} "
          f"{'lag s':>7s}")
    for name, make in observers.items():
        for form in ('paper', 'injection'):
            if name == 'true state' and form == 'injection':
                continue
            for tau in (0.02, 0.0):
                fig = tde_figures(estimate_case2(rec, make(), TdeParams(form=form,
                                                                        lowpass_tau=tau)), rec)
                print(f"  {name:12s} {form:10s} {tau:6.2f} {fig['corr']:7.4f} "
                      f"{fig['corr_line']:7.4f} {fig['lag_s']:+7.3f}")


if __name__ == '__main__':
    print_figures()


def test_fault_estimate_fields_norms_equal_numpy():
    from ftc_observer.stages import fault_estimate_fields

    rng = np.random.default_rng(2)
    for _ in range(200):
        g = rng.normal(size=4) * 10.0 ** rng.uniform(-6, 3)
        f = fault_estimate_fields(g)
        assert f['g_hat'] == [float(v) for v in g]
        assert f['g_hat_norm'] == float(np.linalg.norm(g))
        assert f['g1_hat_norm'] == float(np.linalg.norm(g[:2]))
        assert type(f['g_hat_norm']) is float
