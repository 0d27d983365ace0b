"""
Sliding-mode observer (ftc_observer.smo, seed 000 eqs 12-15), no ROS.

Three kinds of checks:
* numeric reference values: H of docs/equations.md 1.5, one hand-computed observer substep with
  each option;
* the exact linear model (eq 11 discretised with a zero-order hold, i.e. simulated exactly
  for inputs held over the 10 ms period): convergence from a wrong initial sideslip, and the
  switching term dominating a matched fault;
* the real plant (vehicle_sim, case 1 of seed 000 closed with the baseline LQR): sideslip RMS
  error and lag against the project's acceptance figures.

Measured figures: ``python src/ftc_observer/test/test_smo.py`` (or pytest -s).
"""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
import scipy.linalg

from ftc_common.design_model import A, B, B_rear, C, coefficients, DesignParams, E
from ftc_observer.estimation_metrics import estimate_lag_s, rms_error
from ftc_observer.smo_reference import MatrixFormObserver
from ftc_observer.smo import (
    injection_map, ObserverOutput, output_injection_gain, SlidingModeObserver, SmoParams)

P = DesignParams()
PERIOD = 0.01  # [s] lockstep control period
VX = 20.0      # [m/s]

#: H printed in docs/equations.md 1.5 (place_poles YT at vx = 20 m/s, poles -10..-16), 4 decimals.
H_REF = np.array([[-1.7059, -0.0083, 1.5329],
                  [10.5178, 0.8964, -2.3651],
                  [1.8838, 12.7322, 0.3836],
                  [-2.4066, 20.3547, 18.7027]])


# --- numeric reference values ----------------------------------------------------------------

def test_output_injection_gain_matches_the_reference():
    c = coefficients(P, VX)
    h = output_injection_gain(c, SmoParams().poles)
    np.testing.assert_allclose(h, H_REF, atol=5e-5)  # printed to 4 decimals
    for vx in (5.0, 12.5, 20.0, 31.0):
        c = coefficients(P, vx)
        eig = np.sort(np.linalg.eigvals(A(c) - output_injection_gain(c, SmoParams().poles) @ C))
        np.testing.assert_allclose(eig.real, [-16, -14, -12, -10], atol=1e-8)
        np.testing.assert_allclose(eig.imag, 0.0, atol=1e-8)


def test_gain_is_scheduled_per_speed_bin():
    obs = SlidingModeObserver(P)
    np.testing.assert_array_equal(obs.gain(20.1), obs.gain(19.9))  # bin centre 20 m/s
    np.testing.assert_allclose(obs.gain(20.0), H_REF, atol=5e-5)
    assert not np.allclose(obs.gain(20.3), obs.gain(20.0))          # next bin (20.5 m/s)
    assert np.all(np.isfinite(obs.gain(0.0)))                       # designed at v_min


def test_substeps_and_clamps_follow_the_period():
    obs = SlidingModeObserver(P, SmoParams(), PERIOD)
    assert obs.substeps == 10 and obs.dt_sub == pytest.approx(1e-3)
    np.testing.assert_allclose(obs.mu_max, [10.0, 5.0, 50.0])  # xi1/dt_sub (docs/equations.md 1.11)
    obs = SlidingModeObserver(P, SmoParams(), 0.025)
    assert obs.substeps == 25
    obs = SlidingModeObserver(P, SmoParams(switching='vector_norm'), PERIOD)
    np.testing.assert_allclose(obs.mu_max, [50.0, 50.0, 50.0])  # xi1_norm/dt_sub


# One substep by hand (period = max_substep = 1 ms, so n = 1): state x0, the same measurement
# on both calls (the FOH line is then constant), output error e_y = C*x0 - y chosen so that
# the yaw channel is inside xi0 (mu shrinks), the heading channel between xi0 and xi1 (mu
# grows, lambda unsaturated) and the offset channel outside xi1 (lambda saturated).
X0 = np.array([0.01, 0.05, 0.002, 0.1])
E_Y = np.array([0.002, 0.004, 0.2])
Y = X0[1:] - E_Y
U = np.array([0.01, 200.0])
RHO = 0.001


def _one_substep(params: SmoParams) -> ObserverOutput:
    obs = SlidingModeObserver(P, params, period=1e-3, x0=X0)
    first = obs.step(Y, VX, RHO, U)
    np.testing.assert_array_equal(first.x_hat, X0)  # the first call only initialises
    return obs.step(Y, VX, RHO, U)


def _hand_step(lam: np.ndarray, gamma_beta: float = 0.0) -> np.ndarray:
    a1, a2, a3, a4 = -6.25, -1.0271875, -8.7, -3.797325
    beta, gam, psi, _ = X0
    f = np.array([a1 * beta + a2 * gam, a3 * beta + a4 * gam, gam - VX * RHO, VX * (psi + beta)])
    bu = np.array([3.75 * U[0], 47.7 * U[0] + 1e-3 * U[1], 0.0, 0.0])
    lam4 = np.array([gamma_beta * lam[0], *lam])
    return X0 + 1e-3 * (f + bu + H_REF @ (-E_Y) + lam4)


def test_one_substep_output_map_reference():
    # Issue A fix Gamma = C' (docs/equations.md's default; SmoParams defaults to 'steering_matched',
    # next-but-one test): the switching term acts on the measured channels only.
    out = _one_substep(SmoParams(injection_map='output'))
    # eq 13 componentwise: lambda_i = -mu0_i*sat(e_i/xi1_i), mu0 = [1, 0.05, 0.2],
    # e/xi1 = [0.2, 0.8, 4 -> 1].
    lam = np.array([-0.2, -0.04, -0.2])
    # H_REF is rounded to 4 decimals: its error (<= 5e-5 * 0.2 * 1 ms) is below 1e-8.
    np.testing.assert_allclose(out.x_hat, _hand_step(lam), atol=1e-8)
    # eq 15': mu + K*|e|*sgn(|e| - xi0), K = k_bar*dt_sub = [0.2, 0.005, 0.02].
    np.testing.assert_allclose(out.switching_gain, [1.0 - 0.2 * 0.002, 0.05 + 0.005 * 0.004,
                                                    0.2 + 0.02 * 0.2], rtol=1e-12)
    np.testing.assert_allclose(out.output_error, out.x_hat[1:] - Y, rtol=1e-12)
    # The published injection is H*(y - y_hat) + Gamma*lambda_y of that substep (H_REF
    # rounding: 5e-5 * 0.2 = 1e-5).
    np.testing.assert_allclose(out.injection, H_REF @ (-E_Y) + np.r_[0.0, lam], atol=2e-5)


def test_one_substep_vector_norm_option():
    out = _one_substep(SmoParams(switching='vector_norm', injection_map='output'))
    # eq 13 as printed: lambda = -mu .* e_y/||e_y|| outside the (scalar) layer xi1_norm.
    lam = -np.array([1.0, 0.05, 0.2]) * E_Y / np.linalg.norm(E_Y)
    np.testing.assert_allclose(out.x_hat, _hand_step(lam), atol=1e-8)


def test_one_substep_steering_matched_default():
    assert SmoParams().injection_map == 'steering_matched'
    out = _one_substep(SmoParams())
    # Issue A option (the default): beta also receives (b1/b2)*lambda_gamma = (3.75/47.7)*(-0.2).
    lam = np.array([-0.2, -0.04, -0.2])
    np.testing.assert_allclose(out.x_hat, _hand_step(lam, gamma_beta=3.75 / 47.7), atol=1e-8)
    # eq 15' does not depend on the map: the same gains as with Gamma = C'.
    np.testing.assert_allclose(out.switching_gain, [1.0 - 0.2 * 0.002, 0.05 + 0.005 * 0.004,
                                                    0.2 + 0.02 * 0.2], rtol=1e-12)
    np.testing.assert_allclose(out.injection,
                               H_REF @ (-E_Y) + np.r_[3.75 / 47.7 * lam[0], lam], atol=2e-5)
    np.testing.assert_allclose(injection_map(coefficients(P, VX), 'steering_matched')[0],
                               [3.75 / 47.7, 0.0, 0.0])


def test_one_substep_product_crossing_option():
    # eq 15 literal: sgn((|e_k| - xi0)*(|e_k-1| - xi0)). The previous error is the one of the
    # initialising call (the same e_y), so the product is > 0 in every channel and every mu
    # GROWS, also the yaw one that is inside xi0 (the behaviour 1.5 criticises).
    out = _one_substep(SmoParams(mu_law='product_crossing'))
    np.testing.assert_allclose(out.switching_gain, [1.0 + 0.2 * 0.002, 0.05 + 0.005 * 0.004,
                                                    0.2 + 0.02 * 0.2], rtol=1e-12)


def test_first_call_without_x0_starts_from_the_measurement():
    out = SlidingModeObserver(P).step(Y, VX, RHO, U)
    np.testing.assert_array_equal(out.x_hat, np.r_[0.0, Y])
    np.testing.assert_array_equal(out.output_error, np.zeros(3))
    np.testing.assert_array_equal(out.injection, np.zeros(4))
    np.testing.assert_allclose(out.switching_gain, SmoParams().mu0)


@pytest.mark.parametrize('hold', ['foh', 'zoh'])
@pytest.mark.parametrize('period', [0.01, 1e-3])
def test_estimate_at_t_k_uses_y_k(hold, period):
    # Two observers with the same history; only y_k differs. The estimate published for t_k
    # must react to y_k (it is not one period behind the measurement), also with 1 substep.
    params = SmoParams(measurement_hold=hold)
    a, b = (SlidingModeObserver(P, params, period, x0=X0) for _ in range(2))
    for obs in (a, b):
        obs.step(Y, VX, RHO, U)
        obs.step(Y, VX, RHO, U)
    out_a = a.step(Y, VX, RHO, U)
    out_b = b.step(Y + np.array([0.0, 0.0, 0.01]), VX, RHO, U)
    # Through H[3, 2] = 18.7 1/s alone the 1 cm change moves e_hat by ~9e-4 m (10 ms) or
    # ~9e-5 m (1 ms); 1e-5 m tells "reacts" from "ignores y_k" in both cases.
    assert abs(out_a.x_hat[3] - out_b.x_hat[3]) > 1e-5


def test_non_finite_input_holds_the_last_output():
    obs = SlidingModeObserver(P, x0=X0)
    obs.step(Y, VX, RHO, U)
    last = obs.step(Y, VX, RHO, U)
    held = obs.step(np.array([np.nan, 0.0, 0.0]), VX, RHO, U)
    assert held is last and obs.invalid_inputs == 1
    assert obs.step(Y, float('inf'), RHO, U) is last and obs.invalid_inputs == 2
    with pytest.raises(ValueError):
        obs.step(np.zeros(2), VX, RHO, U)


def test_reset_restarts_from_x0():
    obs = SlidingModeObserver(P, x0=X0)
    for _ in range(5):
        obs.step(Y, VX, RHO, U)
    obs.reset(np.zeros(4))
    np.testing.assert_array_equal(obs.step(Y, VX, RHO, U).x_hat, np.zeros(4))
    assert obs.step(Y, VX, RHO, U).x_hat[0] != 0.0  # estimating again


@pytest.mark.parametrize('change', [
    dict(poles=(-1.0, -1.0, -2.0, -3.0)), dict(poles=(1.0, -2.0, -3.0, -4.0)),
    dict(xi0=(0.02, 0.0025, 0.025)), dict(mu_max_scale=2.0), dict(switching='norm'),
    dict(injection_map='full'), dict(mu_law='sign'), dict(measurement_hold='linear'),
    dict(k_bar=(200.0, 5.0)), dict(mu_min=(0.0, 0.005, 0.02)), dict(max_substep=0.0)])
def test_parameter_validation(change):
    with pytest.raises(ValueError):
        dataclasses.replace(SmoParams(), **change)


def test_mu_min_above_mu_max_is_refused():
    # mu_max = xi1/dt_sub; a 10 ms substep makes it [1, 0.5, 5] < mu_min = 2.
    with pytest.raises(ValueError, match='mu_min'):
        SlidingModeObserver(P, SmoParams(mu_min=(2.0, 0.005, 0.02), mu0=(2.0, 0.05, 0.2),
                                         max_substep=0.01), PERIOD)


# --- exact linear model ----------------------------------------------------------------------

def _exact_step(vx: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH transition of eq 11 with inputs [delta_f, DeltaMz, rho, g_gamma] held over dt."""
    c = coefficients(P, vx)
    m = np.zeros((8, 8))
    m[:4, :4] = A(c)
    m[:4, 4:6] = B(c)
    m[:4, 6] = E(c)
    m[1, 7] = 1.0  # additive fault in the yaw-rate channel, g = [0, g_gamma, 0, 0]
    phi = scipy.linalg.expm(m * dt)
    return phi[:4, :4], phi[:4, 4:]


def simulate_linear(observer: Any, t_end: float = 5.0, beta_error: float = 0.0,
                    fault: Any = None, rho: float = 0.002) -> dict[str, np.ndarray]:
    """
    Eq 11 simulated exactly at PERIOD (ZOH inputs), observed from x0 = x + [beta_error, 0...].

    Inputs: delta_f = 0.02*sin(pi*t) rad, DeltaMz = 300*sin(0.6*pi*t) N m, constant rho;
    ``fault(t)`` = g_gamma [rad/s^2] held over each period (None: no fault).
    """
    ad, bd = _exact_step(VX, PERIOD)
    x = np.zeros(4)
    observer.reset(x + np.array([beta_error, 0.0, 0.0, 0.0]))
    u = np.zeros(2)
    rows: dict[str, list[Any]] = {'t': [], 'x': [], 'x_hat': [], 'g': [], 'mu': [], 'e_y': [],
                                  'out': []}
    for k in range(int(round(t_end / PERIOD)) + 1):
        t = k * PERIOD
        out = observer.step(x[1:], VX, rho, u)
        g = 0.0 if fault is None else fault(t)
        for key, value in (('t', t), ('x', x.copy()), ('x_hat', out.x_hat), ('g', g),
                           ('mu', out.switching_gain), ('e_y', out.output_error),
                           ('out', out)):
            rows[key].append(value)
        u = np.array([0.02 * math.sin(math.pi * t), 300.0 * math.sin(0.6 * math.pi * t)])
        x = ad @ x + bd @ np.array([u[0], u[1], rho, g])
    return {key: (np.array(value) if key != 'out' else value) for key, value in rows.items()}


@pytest.mark.parametrize('params', [SmoParams(), SmoParams(switching='vector_norm'),
                                    SmoParams(mu_law='product_crossing'),
                                    SmoParams(injection_map='output')],
                         ids=['default', 'vector_norm', 'product_crossing', 'output_map'])
def test_converges_from_a_wrong_initial_sideslip(params):
    run = simulate_linear(SlidingModeObserver(P, params, PERIOD), beta_error=math.radians(2.0))
    err = np.degrees(run['x_hat'][:, 0] - run['x'][:, 0])
    t = run['t']
    assert err[0] == pytest.approx(2.0)
    # The slowest error pole is -10 rad/s: 2 deg * exp(-5) = 0.013 deg at 0.5 s; the limit
    # 0.05 deg leaves room for the switching term's transient (measured ~0.03 deg).
    assert abs(err[t == 0.5][0]) < 0.05
    # Afterwards only the forward-Euler substeps (1 ms) differ from the exact plant: measured
    # max 0.002 deg for a 2.4 deg sideslip signal; 0.01 deg is 5x that.
    assert np.max(np.abs(err[t >= 2.0])) < 0.01


def test_zoh_measurement_hold_is_less_accurate_than_foh():
    # Why 'foh' is the default: holding y_k over [t_k-1, t_k] feeds the observer a sample
    # that is half a period early on average (measured 0.029 vs 0.002 deg on this run).
    errs = []
    for hold in ('foh', 'zoh'):
        run = simulate_linear(SlidingModeObserver(P, SmoParams(measurement_hold=hold), PERIOD))
        errs.append(np.max(np.abs(np.degrees(run['x_hat'][:, 0] - run['x'][:, 0]))))
    assert errs[0] < 0.01 < errs[1]


def test_switching_dominates_a_matched_fault_and_mu_stays_clamped():
    # A constant yaw-channel fault of 5 rad/s^2 from t = 1 s is below mu_max = 10 rad/s^2:
    # mu adapts (eq 15') until the yaw-rate output error is inside the boundary layer xi1.
    obs = SlidingModeObserver(P, SmoParams(), PERIOD)
    run = simulate_linear(obs, fault=lambda t: 5.0 if t >= 1.0 else 0.0)
    late = run['t'] >= 3.0
    assert np.max(np.abs(run['e_y'][late, 0])) <= SmoParams().xi1[0]
    assert np.all(run['mu'] >= np.array(SmoParams().mu_min) - 1e-15)
    assert np.all(run['mu'] <= obs.mu_max + 1e-12)
    assert np.max(run['mu'][:, 0]) > 5.0  # it did have to grow past the fault size
    # A fault far above mu_max saturates the yaw gain at exactly xi1/dt_sub, never above.
    obs = SlidingModeObserver(P, SmoParams(), PERIOD)
    run = simulate_linear(obs, t_end=3.0, fault=lambda t: 50.0 if t >= 1.0 else 0.0)
    assert np.max(run['mu'][:, 0]) == pytest.approx(obs.mu_max[0], rel=1e-12)


@pytest.mark.parametrize('switching, injection, mu_law, hold', [
    ('componentwise', 'steering_matched', 'plestan', 'foh'),
    ('componentwise', 'output', 'product_crossing', 'zoh'),
    ('vector_norm', 'steering_matched', 'product_crossing', 'foh'),
    ('vector_norm', 'output', 'plestan', 'zoh')])
@pytest.mark.parametrize('rear', [False, True])
def test_step_is_the_matrix_form_of_eqs_12_to_15(switching, injection, mu_law, hold, rear):
    params = SmoParams(switching=switching, injection_map=injection, mu_law=mu_law,
                       measurement_hold=hold)
    obs = SlidingModeObserver(P, params, PERIOD)
    ref = MatrixFormObserver(obs)
    rng = np.random.default_rng(7)
    for k in range(300):
        t = k * PERIOD
        y = np.array([0.2 * math.sin(t), 0.05 * math.cos(2 * t), 0.5 * math.sin(0.7 * t)]) \
            + rng.normal(size=3) * 1e-3
        vx, rho = 15.0 + 5.0 * math.sin(0.1 * t), 0.01 * math.sin(0.3 * t)
        u = np.array([0.03 * math.sin(t), 500.0 * math.cos(t)])
        d_r = 0.01 * math.sin(t) if rear else 0.0
        out = obs.step(y, vx, rho, u, rear_steer=d_r)
        x, mu, inj = ref.step(y, vx, rho, u, d_r)
        # the same operations; only the summation order (BLAS) of H*e_y and B*u may differ
        np.testing.assert_allclose(out.x_hat, x, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.switching_gain, mu, rtol=1e-12)
        np.testing.assert_allclose(out.injection, inj, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(out.output_error, x[1:] - y, rtol=1e-10, atol=1e-15)


# --- known rear-steer input (docs/equations.md 4.3 item 1) ------------------------------------------

def test_rear_steer_zero_is_the_eq11_observer():
    # rear_steer = 0 (the default) leaves every output bit for bit as before, on the hand-made
    # substep and on a whole linear run.
    for params in (SmoParams(max_substep=PERIOD * 0.1), SmoParams(measurement_hold='zoh')):
        a, b = (SlidingModeObserver(P, params, PERIOD, x0=X0) for _ in range(2))
        for k in range(5):
            y = Y + 0.001 * k
            out_a = a.step(y, VX, RHO, U)
            out_b = b.step(y, VX, RHO, U, rear_steer=0.0)
            for name in ('x_hat', 'output_error', 'switching_gain', 'injection'):
                np.testing.assert_array_equal(getattr(out_a, name), getattr(out_b, name))
    run = simulate_linear(SlidingModeObserver(P, SmoParams(), PERIOD))
    zero = simulate_linear(_TellRear(SlidingModeObserver(P, SmoParams(), PERIOD), 0.0))
    np.testing.assert_array_equal(run['x_hat'], zero['x_hat'])


@pytest.mark.parametrize('hold, weight', [('foh', 0.5), ('zoh', 1.0)])
def test_rear_steer_enters_as_b_rear_times_the_held_angle(hold, weight):
    # One 1 ms substep (period = max_substep): two observers with the same state and
    # measurements, one told d_r = 0.02 then 0.04 rad, the other 0. The estimates differ by
    # exactly dt*B_rear*d_r_held: 'foh' holds the interval mean 0.03, 'zoh' the new 0.04.
    params = SmoParams(measurement_hold=hold)
    a, b = (SlidingModeObserver(P, params, 1e-3, x0=X0) for _ in range(2))
    a.step(Y, VX, RHO, U, rear_steer=0.02)
    b.step(Y, VX, RHO, U)
    out_a = a.step(Y, VX, RHO, U, rear_steer=0.04)
    out_b = b.step(Y, VX, RHO, U)
    held = 0.02 + weight * 0.02
    np.testing.assert_allclose(out_a.x_hat - out_b.x_hat,
                               1e-3 * B_rear(coefficients(P, VX)) * held, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(out_a.injection, out_b.injection)  # known, not injected
    held_out = a.step(Y, VX, RHO, U, rear_steer=math.nan)
    assert held_out is out_a and a.invalid_inputs == 1


class _TellRear:
    """Observer wrapper passing a fixed rear angle (``None``: not at all) to each step()."""

    def __init__(self, observer: Any, rear: Any) -> None:
        self.observer, self.rear = observer, rear

    def reset(self, x0: Any = None) -> None:
        self.observer.reset(x0)

    def step(self, y: Any, vx: float, rho: float, u: Any) -> ObserverOutput:
        if self.rear is None:
            return self.observer.step(y, vx, rho, u)
        return self.observer.step(y, vx, rho, u, rear_steer=self.rear)


def simulate_linear_rear(observer: Any, rear: float, t_end: float = 5.0) -> dict[str, np.ndarray]:
    """
    Like :func:`simulate_linear` (no fault) with a constant rear road-wheel angle ``rear``
    [rad] acting on the exact model through B_rear (4.3 item 1), observed from the exact x0.
    """
    c = coefficients(P, VX)
    m = np.zeros((8, 8))
    m[:4, :4], m[:4, 4:6], m[:4, 6], m[:4, 7] = A(c), B(c), E(c), B_rear(c)
    phi = scipy.linalg.expm(m * PERIOD)
    ad, bd = phi[:4, :4], phi[:4, 4:]
    rho = 0.002
    x, u = np.zeros(4), np.zeros(2)
    observer.reset(x)
    rows: dict[str, list[Any]] = {'t': [], 'x': [], 'x_hat': [], 'inj': []}
    for k in range(int(round(t_end / PERIOD)) + 1):
        t = k * PERIOD
        out = observer.step(x[1:], VX, rho, u)
        for key, value in (('t', t), ('x', x.copy()), ('x_hat', out.x_hat),
                           ('inj', out.injection)):
            rows[key].append(value)
        u = np.array([0.02 * math.sin(math.pi * t), 300.0 * math.sin(0.6 * math.pi * t)])
        x = ad @ x + bd @ np.array([u[0], u[1], rho, rear])
    return {key: np.array(value) for key, value in rows.items()}


def test_a_known_constant_rear_angle_is_no_fault_for_the_observer():
    # 1 deg of rear steer on the exact model: b5*d_r = -39*0.0175 = -0.68 rad/s^2 of yaw
    # acceleration (the linear model then reaches 4.5 deg of sideslip). Told the angle, the
    # observer tracks the state as well as with no rear steer (forward-Euler substeps only:
    # measured 0.004 deg; < 0.01 deg as in test_converges_from_a_wrong_initial_sideslip) and
    # its injection, the equivalent fault of docs/equations.md 1.6, stays at the discretisation
    # level (measured 0.0013 rad/s^2 in the yaw channel); not told, it injects the rear axle's
    # effect as a fault (measured mean -0.77 rad/s^2) and misses the sideslip by 0.7 deg.
    rear = math.radians(1.0)
    told = simulate_linear_rear(_TellRear(SlidingModeObserver(P, SmoParams(), PERIOD), rear),
                                rear)
    blind = simulate_linear_rear(_TellRear(SlidingModeObserver(P, SmoParams(), PERIOD), None),
                                 rear)
    assert np.max(np.abs(told['x'][:, 0])) > math.radians(1.0)  # the rear angle does act
    assert np.max(np.abs(np.degrees(told['x_hat'][:, 0] - told['x'][:, 0]))) < 0.01
    assert np.max(np.abs(np.degrees(blind['x_hat'][:, 0] - blind['x'][:, 0]))) > 0.3
    yaw_effect = abs(B_rear(coefficients(P, VX))[1] * rear)
    late = told['t'] >= 0.5
    assert np.max(np.abs(told['inj'][late, 1])) < 0.01 * yaw_effect
    assert np.mean(np.abs(blind['inj'][late, 1])) > 0.5 * yaw_effect


# --- real plant: seed 000 case 1 with the baseline LQR -----------------------------------------

def record_closed_loop(scenario: str) -> dict[str, np.ndarray]:
    """
    Run ``scenario`` closed with the baseline LQR; return the observer inputs and the truth.

    Keys: t [s]; y = [yaw rate, heading error, lateral offset] measured; vx, rho; u_prev =
    [delta_f commanded at t_k-1, DeltaMz = 0] (the baseline only steers); beta, gamma_dot
    source data (truth); yaw_moment_disturbance [N m]. The observers do not feed the loop
    (the baseline uses measurements only), so one run serves every observer.
    """
    from ftc_controller.baseline import BaselineController, BaselineParams
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario(scenario))
    ctl = BaselineController(BaselineParams.from_vehicle(sim.vehicle))
    rows: dict[str, list[Any]] = {k: [] for k in ('t', 'y', 'vx', 'rho', 'u_prev', 'beta',
                                                  'yaw_rate', 'yaw_moment_disturbance')}
    u_prev = np.zeros(2)
    while not sim.finished:
        o = sim.outputs()
        m, s = o.measurement, o.sensed
        cmd = ctl.step(s.lateral_offset, s.heading_error, s.curvature, m.speed, m.yaw_rate,
                       o.reference_speed)
        for key, value in (('t', o.t), ('y', [m.yaw_rate, s.heading_error, s.lateral_offset]),
                           ('vx', m.speed), ('rho', s.curvature), ('u_prev', u_prev),
                           ('beta', o.truth.sideslip), ('yaw_rate', o.truth.yaw_rate),
                           ('yaw_moment_disturbance', o.truth.yaw_moment_disturbance)):
            rows[key].append(value)
        sim.step(PlantInputs(front_steer=cmd.front_steer,
                             wheel_torque=np.array(cmd.wheel_torque)))
        u_prev = np.array([cmd.front_steer, 0.0])
    return {key: np.array(value) for key, value in rows.items()}


def run_observer(observer: Any, rec: dict[str, np.ndarray]) -> np.ndarray:
    """x_hat (n, 4) of ``observer`` on a recorded run (one step per sample)."""
    return np.array([observer.step(y, vx, rho, u).x_hat for y, vx, rho, u in
                     zip(rec['y'], rec['vx'], rec['rho'], rec['u_prev'])])


def sideslip_figures(x_hat: np.ndarray, rec: dict[str, np.ndarray]) -> dict[str, float]:
    """Sideslip RMS error [deg] over the run and over 4.5-10 s (manoeuvre), lag [s]."""
    t, beta = rec['t'], rec['beta']
    window = (t >= 4.5) & (t <= 10.0)
    return {'rms_deg': math.degrees(rms_error(x_hat[:, 0], beta)),
            'rms_window_deg': math.degrees(rms_error(x_hat[window, 0], beta[window])),
            'max_deg': math.degrees(float(np.max(np.abs(x_hat[:, 0] - beta)))),
            'lag_s': estimate_lag_s(t, x_hat[:, 0], beta, max_lag_s=0.3)}


@pytest.fixture(scope='module')
def case1() -> dict[str, np.ndarray]:
    return record_closed_loop('chen2019_case1_lane_change')


def test_case1_sideslip_acceptance(case1):
    # Project acceptance figures (case 1, x2 steering-gain fault from 5 s, mu 0.5): sideslip
    # RMS error <= 0.2 deg and lag <= 0.05 s (paper Fig 4(a): ~0.12 s). RMS over the whole
    # 20 s run; the lag is the cross-correlation delay (estimation_metrics), > 0 = late.
    fig = sideslip_figures(run_observer(SlidingModeObserver(P, SmoParams(), PERIOD), case1),
                           case1)
    print(f"\ncase 1 SMO: RMS {fig['rms_deg']:.3f} deg (4.5-10 s: {fig['rms_window_deg']:.3f}),"
          f" max {fig['max_deg']:.3f} deg, lag {fig['lag_s']:+.3f} s")
    assert fig['rms_deg'] <= 0.2
    assert fig['rms_window_deg'] <= 0.2  # also during the manoeuvre itself (measured 0.08)
    assert fig['lag_s'] <= 0.05


def test_case1_without_fault_has_no_timing_error():
    # Same manoeuvre without the steering fault: the observer's own delay must be small in
    # either direction (measured +0.009 s). With the fault the estimate LEADS by ~0.06 s:
    # the unmatched beta-channel part b1*delta of the fault (docs/equations.md 1.5 Issue B) adds a
    # bias proportional to the steering angle, which itself leads the sideslip.
    rec = record_closed_loop('chen2019_case1_lane_change_nofault')
    fig = sideslip_figures(run_observer(SlidingModeObserver(P, SmoParams(), PERIOD), rec), rec)
    print(f"\ncase 1 (no fault) SMO: RMS {fig['rms_deg']:.3f} deg, lag {fig['lag_s']:+.3f} s")
    assert abs(fig['lag_s']) <= 0.05
    assert fig['rms_deg'] <= 0.2


def test_module_does_not_import_rclpy() -> None:
    code = "import sys, ftc_observer.smo; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, '-c', code], check=True)


def print_figures() -> None:
    """Case-1 sideslip figures of the SMO (every option) and the Luenberger baseline."""
    from ftc_observer.luenberger import LuenbergerObserver, LuenbergerParams

    observers = {
        'SMO default': lambda: SlidingModeObserver(P, SmoParams(), PERIOD),
        'SMO vector_norm': lambda: SlidingModeObserver(P, SmoParams(switching='vector_norm')),
        'SMO output map': lambda: SlidingModeObserver(P, SmoParams(injection_map='output')),
        'SMO product_crossing': lambda: SlidingModeObserver(
            P, SmoParams(mu_law='product_crossing')),
        'SMO zoh': lambda: SlidingModeObserver(P, SmoParams(measurement_hold='zoh')),
        'SMO no substeps': lambda: SlidingModeObserver(P, SmoParams(max_substep=PERIOD)),
        'Luenberger current': lambda: LuenbergerObserver(P, LuenbergerParams(), PERIOD),
        'Luenberger predictor': lambda: LuenbergerObserver(
            P, LuenbergerParams(form='predictor'), PERIOD),
    }
    for scenario in ('chen2019_case1_lane_change', 'chen2019_case1_lane_change_nofault'):
        rec = record_closed_loop(scenario)
        print(scenario)
        print(f"  {'observer':24s} {'RMS deg':>8s} {'4.5-10 s':>9s} {'max deg':>8s} {'lag s':>7s}")
        for name, make in observers.items():
            fig = sideslip_figures(run_observer(make(), rec), rec)
            print(f"  {name:24s} {fig['rms_deg']:8.3f} {fig['rms_window_deg']:9.3f} "
                  f"{fig['max_deg']:8.3f} {fig['lag_s']:+7.3f}")


if __name__ == '__main__':
    print_figures()
