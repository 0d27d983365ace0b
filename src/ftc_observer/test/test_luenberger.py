"""
Discrete Luenberger baseline observer (ftc_observer.luenberger, docs/equations.md 3.2), no ROS.

Checks the ZOH discretisation against scipy's independent implementation, the discrete pole
placement of both forms, the time index of the published estimate, exact convergence on the
exactly simulated linear model (eq 11 with a ZOH), and the sideslip figures on the real
plant (seed 000 case 1 closed with the baseline LQR), next to the SMO's.
"""
from __future__ import annotations

import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from ftc_common.design_model import A, B, B_rear, C, coefficients, DesignParams, E
from ftc_observer.estimation_metrics import estimate_lag_s, rms_error
from ftc_observer.luenberger import (
    discretise, LuenbergerObserver, LuenbergerParams, observer_gain, rear_input_column)
from ftc_observer.smo import SlidingModeObserver, SmoParams

P = DesignParams()
PERIOD = 0.01  # [s]
VX = 20.0      # [m/s]
POLES = (-10.0, -12.0, -14.0, -16.0)


def test_discretisation_matches_scipy_cont2discrete():
    c = coefficients(P, VX)
    ad, bd, ed = discretise(P, VX, PERIOD)
    ref = scipy.signal.cont2discrete((A(c), np.column_stack([B(c), E(c)]), C, np.zeros((3, 3))),
                                     PERIOD, method='zoh')
    np.testing.assert_allclose(ad, ref[0], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.column_stack([bd, ed]), ref[1], rtol=1e-10, atol=1e-14)
    # First-order sanity: Ad ~ I + A*dt, Bd ~ B*dt (errors O(dt^2)).
    np.testing.assert_allclose(ad, np.eye(4) + A(c) * PERIOD, atol=0.02)


@pytest.mark.parametrize('vx', [5.0, 20.0, 30.0])
def test_discrete_poles_are_exp_of_the_continuous_ones(vx):
    ad, _, _ = discretise(P, vx, PERIOD)
    z = np.sort(np.exp(np.array(POLES) * PERIOD))
    m = observer_gain(ad, PERIOD, POLES, 'current')
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(ad - m @ C @ ad).real), z, atol=1e-9)
    ld = observer_gain(ad, PERIOD, POLES, 'predictor')
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(ad - ld @ C).real), z, atol=1e-9)
    assert np.all(np.abs(z) < 1.0)  # docs/equations.md 3.2 fix: inside the unit circle


def test_gain_scheduled_per_speed_bin():
    obs = LuenbergerObserver(P)
    np.testing.assert_array_equal(obs.gain(20.1), obs.gain(19.9))
    assert not np.allclose(obs.gain(20.3), obs.gain(20.0))


def test_first_call_initialises_and_output_fields():
    y = np.array([0.05, 0.01, -0.2])
    obs = LuenbergerObserver(P)
    out = obs.step(y, VX, 0.0, np.zeros(2))
    np.testing.assert_array_equal(out.x_hat, np.r_[0.0, y])
    np.testing.assert_array_equal(out.switching_gain, np.zeros(3))
    out = obs.step(y, VX, 0.0, np.zeros(2))
    np.testing.assert_allclose(out.output_error, C @ out.x_hat - y, rtol=1e-14)
    assert out.x_hat.shape == (4,) and out.injection.shape == (4,)


@pytest.mark.parametrize('form, reacts', [('current', True), ('predictor', False)])
def test_time_index_of_the_published_estimate(form, reacts):
    # 'current' corrects with y_k (estimate at t_k has used y_k); the printed eq 5
    # ('predictor') publishes at t_k an estimate built from y_k-1.
    x0 = np.array([0.01, 0.05, 0.0, 0.1])
    y = x0[1:]
    a, b = (LuenbergerObserver(P, LuenbergerParams(form=form), PERIOD, x0) for _ in range(2))
    for obs in (a, b):
        obs.step(y, VX, 0.0, np.zeros(2))
        obs.step(y, VX, 0.0, np.zeros(2))
    out_a = a.step(y, VX, 0.0, np.zeros(2))
    out_b = b.step(y + np.array([0.0, 0.0, 0.01]), VX, 0.0, np.zeros(2))
    assert (abs(out_a.x_hat[3] - out_b.x_hat[3]) > 1e-5) == reacts


def test_non_finite_input_holds_and_validation():
    obs = LuenbergerObserver(P)
    last = obs.step(np.zeros(3), VX, 0.0, np.zeros(2))
    assert obs.step(np.zeros(3), float('nan'), 0.0, np.zeros(2)) is last
    assert obs.invalid_inputs == 1
    with pytest.raises(ValueError):
        LuenbergerParams(form='delayed')
    with pytest.raises(ValueError):
        LuenbergerParams(poles=(-1.0, -2.0, -3.0, 0.5))
    with pytest.raises(ValueError):
        obs.step(np.zeros(4), VX, 0.0, np.zeros(2))


def _exact_transition(vx: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH transition of eq 11 with [delta_f, DeltaMz, rho] held over dt (written here)."""
    c = coefficients(P, vx)
    m = np.zeros((7, 7))
    m[:4, :4], m[:4, 4:6], m[:4, 6] = A(c), B(c), E(c)
    phi = scipy.linalg.expm(m * dt)
    return phi[:4, :4], phi[:4, 4:]


@pytest.mark.parametrize('form', ['current', 'predictor'])
def test_exact_convergence_on_the_linear_model(form):
    # Plant and observer share the exact discretisation, so the error obeys
    # e_k = (Ad - M*C*Ad)*e_k-1 (or Ad - Ld*C) exactly: it decays at least like
    # |z|max^k = exp(-10*0.01)^k times the eigenvector conditioning.
    ad, bd = _exact_transition(VX, PERIOD)
    rho = 0.002
    x = np.zeros(4)
    obs = LuenbergerObserver(P, LuenbergerParams(form=form), PERIOD,
                             x0=x + np.array([math.radians(2.0), 0.0, 0.0, 0.0]))
    u = np.zeros(2)
    errors = []
    for k in range(301):
        t = k * PERIOD
        out = obs.step(x[1:], VX, rho, u)
        errors.append(out.x_hat - x)
        u = np.array([0.02 * math.sin(math.pi * t), 300.0 * math.sin(0.6 * math.pi * t)])
        x = ad @ x + bd @ np.r_[u, rho]
    errors = np.array(errors)
    # 2 deg * exp(-10 * 1 s) = 9e-5 deg, times a conditioning of O(10): < 1e-3 deg at 1 s;
    # after 2 s the bound is ~4e-8 deg; 1e-6 deg leaves rounding room (measured 7e-9 deg).
    assert abs(math.degrees(errors[100, 0])) < 1e-3
    assert np.max(np.abs(np.degrees(errors[200:, 0]))) < 1e-6
    assert np.max(np.abs(errors[200:, 1:])) < 1e-8


# --- known rear-steer input (docs/equations.md 4.3 item 1) ---------------------------------------

def test_rear_input_column_matches_scipy_cont2discrete():
    c = coefficients(P, VX)
    ref = scipy.signal.cont2discrete((A(c), B_rear(c).reshape(4, 1), C, np.zeros((3, 1))),
                                     PERIOD, method='zoh')
    np.testing.assert_allclose(rear_input_column(P, VX, PERIOD), ref[1][:, 0], rtol=1e-10,
                               atol=1e-14)


@pytest.mark.parametrize('form', ['current', 'predictor'])
def test_rear_steer_on_the_exact_linear_model(form):
    # Plant = eq 11 + B_rear*d_r, exact ZOH, with a rear angle that is constant over each
    # period but steps between them: 0 for 0.5 s, then 1 deg, then 2 deg from 1.5 s. The
    # observer holds the mean of two consecutive samples, exact while d_r is constant and
    # one period off at each step; the error dies out as in the test above. Told 0 (the
    # default), it is bit for bit the eq-11 observer.
    c = coefficients(P, VX)
    m = np.zeros((8, 8))
    m[:4, :4], m[:4, 4:6], m[:4, 6], m[:4, 7] = A(c), B(c), E(c), B_rear(c)
    phi = scipy.linalg.expm(m * PERIOD)
    ad, bd = phi[:4, :4], phi[:4, 4:]
    rho = 0.002

    def d_r(t: float) -> float:
        return math.radians(0.0 if t < 0.5 else 1.0 if t < 1.5 else 2.0)

    def run(tell: bool, rear_on: bool) -> np.ndarray:
        x = np.zeros(4)
        obs = LuenbergerObserver(P, LuenbergerParams(form=form), PERIOD, x0=x)
        u = np.zeros(2)
        errors = []
        for k in range(351):
            t = k * PERIOD
            # the plant holds d_r(t_k) over [t_k, t_k+1]; the sample at t_k is the angle of
            # the interval ending there: d_r(t_k-1)
            measured = d_r(t - PERIOD) if rear_on else 0.0
            kw = {'rear_steer': measured} if tell else {}
            out = obs.step(x[1:], VX, rho, u, **kw)
            errors.append(out.x_hat - x)
            u = np.array([0.02 * math.sin(math.pi * t), 300.0 * math.sin(0.6 * math.pi * t)])
            x = ad @ x + bd @ np.r_[u, rho, d_r(t) if rear_on else 0.0]
        return np.array(errors)

    told, blind = run(True, True), run(False, True)
    np.testing.assert_array_equal(run(True, False), run(False, False))
    # exact model, exact start: error zero to rounding while d_r is constant
    assert np.max(np.abs(told[:50])) < 1e-12
    # at a step the mean holds half of it one period early: a transient of the error
    # dynamics (measured max 0.010 deg 'current', 0.013 deg 'predictor') that dies out
    # (measured 5e-7 / 6e-8 deg just before 1.5 s), where an observer not told the angle
    # keeps a bias (measured 0.11 / 0.18 deg at 1 deg of rear steer)
    assert np.max(np.abs(np.degrees(told[:, 0]))) < 0.03
    assert np.max(np.abs(np.degrees(told[140:150, 0]))) < 1e-5     # settled before 1.5 s
    assert np.max(np.abs(np.degrees(blind[140:150, 0]))) > 0.05    # not told: biased


# --- real plant ----------------------------------------------------------------------------

def _record_case1(scenario: str) -> dict[str, np.ndarray]:
    """Case-1 run closed with the baseline LQR (observer inputs and true sideslip)."""
    from ftc_controller.baseline import BaselineController, BaselineParams
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario(scenario))
    ctl = BaselineController(BaselineParams.from_vehicle(sim.vehicle))
    rows: dict[str, list[Any]] = {k: [] for k in ('t', 'y', 'vx', 'rho', 'u_prev', 'beta')}
    u_prev = np.zeros(2)
    while not sim.finished:
        o = sim.outputs()
        m, s = o.measurement, o.sensed
        cmd = ctl.step(s.lateral_offset, s.heading_error, s.curvature, m.speed, m.yaw_rate,
                       o.reference_speed)
        for key, value in (('t', o.t), ('y', [m.yaw_rate, s.heading_error, s.lateral_offset]),
                           ('vx', m.speed), ('rho', s.curvature), ('u_prev', u_prev),
                           ('beta', o.truth.sideslip)):
            rows[key].append(value)
        sim.step(PlantInputs(front_steer=cmd.front_steer,
                             wheel_torque=np.array(cmd.wheel_torque)))
        u_prev = np.array([cmd.front_steer, 0.0])  # DeltaMz = 0: the baseline only steers
    return {key: np.array(value) for key, value in rows.items()}


def _figures(observer: Any, rec: dict[str, np.ndarray]) -> tuple[float, float]:
    est = np.array([observer.step(y, vx, rho, u).x_hat[0] for y, vx, rho, u in
                    zip(rec['y'], rec['vx'], rec['rho'], rec['u_prev'])])
    return (math.degrees(rms_error(est, rec['beta'])),
            estimate_lag_s(rec['t'], est, rec['beta'], max_lag_s=0.3))


def test_case1_plant_figures_next_to_the_smo():
    rec = _record_case1('chen2019_case1_lane_change')
    rms_l, lag_l = _figures(LuenbergerObserver(P, LuenbergerParams(), PERIOD), rec)
    rms_s, lag_s = _figures(SlidingModeObserver(P, SmoParams(), PERIOD), rec)
    print(f'\ncase 1 sideslip: Luenberger RMS {rms_l:.3f} deg lag {lag_l:+.3f} s | '
          f'SMO RMS {rms_s:.3f} deg lag {lag_s:+.3f} s')
    # The baseline has no acceptance figure of its own; it must at least be a working
    # estimator on the real plant: the SMO's RMS bound, and a timing offset within twice the
    # SMO's lag bound in either direction (measured 0.044 deg, -0.066 s: it leads, like the
    # SMO, because of the unmatched beta-channel part of the steering fault).
    assert rms_l <= 0.2
    assert abs(lag_l) <= 0.1
    # The SMO is not worse than its baseline on the acceptance case (measured 0.040 vs
    # 0.044 deg; 0.005 deg of slack covers the last digit of the comparison).
    assert rms_s <= rms_l + 0.005


def test_module_does_not_import_rclpy() -> None:
    code = "import sys, ftc_observer.luenberger; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, '-c', code], check=True)
