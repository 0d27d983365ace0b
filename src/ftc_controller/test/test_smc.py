"""
Tests of the upper-layer sliding-mode controller of seed 000 (ftc_controller.smc), no ROS.

Equation numbers: docs/equations.md section 1 (seed 000). Two kinds of plant:

* the design model of eq 11 itself (ftc_common.design_model), integrated here with RK4 and
  a zero-order hold of the controller output; on it the SMC algebra is exact, so the
  Lyapunov (eq 22), surface-dynamics (1.7) and sign checks have tight tolerances;
* the numba 4WS4WD plant of vehicle_sim (tyre saturation, servo and motor lags, load
  transfer) for the closed-loop checks. It needs wheel torques, which the seed-000 lower
  layer (someone else's allocator, eqs 23-32) produces; here a TEST STAND-IN replaces it:
  Fx_i = Bx_i/sum(Bx^2)*DeltaMz with the physical row Bx of eq 3', plus the speed-keeping
  force F = m*k_v*(v_ref - vx) + f_r*m*g of 1.8 split equally, T_i = r*Fx_i clipped to the
  motor limit. beta_hat is the TRUE sideslip (the observer is someone else's).
"""
from __future__ import annotations

from dataclasses import replace
import math
import subprocess
import sys
from typing import Callable, Optional

from ftc_common.design_model import B, B1, B_rear, coefficients, DesignParams, f
from ftc_common.vehicle import load_vehicle_params
from ftc_common.wheels import FL, FR, RL, RR
from ftc_controller.smc_reference import matrix_form_control
from ftc_controller.smc import (
    SlidingModeController, sliding_characteristic_polynomial, SmcOutput, SmcParams,
    surface_matrix, yaw_rate_limit)
import numpy as np
import pytest

DESIGN = DesignParams.from_vehicle(load_vehicle_params('chen2019'))
P = SmcParams()
DT = 0.01     # [s] control period of the node graph
VX = 20.0     # [m/s] seed 000 simulation speed

# docs/equations.md 1.4 reference values at vx = 20 m/s (tyre_factor 1), printed to 5 digits.
REF = dict(a1=-6.25, a2=-1.0271875, a3=-8.7, a4=-3.797325, b1=3.75, b2=47.7, b3=1.0e-3)
REF_B1_INV = np.array([[0.26667, 0.0], [-12720.0, 1000.0]])


# --- helpers -------------------------------------------------------------------------------

def fresh_step(x: np.ndarray, rho: float = 0.0, g_hat: Optional[np.ndarray] = None,
               params: SmcParams = P, vx: float = VX) -> SmcOutput:
    """One step of a new controller: the curvature filter has no history, gamma_d_dot = 0."""
    ctl = SlidingModeController(DESIGN, params, DT)
    return ctl.step(np.asarray(x, dtype=float), vx, rho,
                    np.zeros(4) if g_hat is None else np.asarray(g_hat, dtype=float))


def x1_acceleration(x: np.ndarray, out: SmcOutput, rho: float = 0.0,
                    g1: Optional[np.ndarray] = None, vx: float = VX) -> np.ndarray:
    """x1_dot = f1 + B1*u + g1 on the design model (eq 17)."""
    c = coefficients(DESIGN, vx)
    u = np.array([out.front_steer, out.yaw_moment])
    return f(x, rho, c)[:2] + B1(c) @ u + (np.zeros(2) if g1 is None else g1)


def surface_rate(x: np.ndarray, out: SmcOutput, rho: float = 0.0,
                 g1: Optional[np.ndarray] = None, params: SmcParams = P,
                 vx: float = VX) -> np.ndarray:
    """s_dot = x1_dot - x1r_dot + k*x2_dot on the design model, with x1r_dot = 0 (eq 22)."""
    c = coefficients(DESIGN, vx)
    k = surface_matrix(params, vx)
    return x1_acceleration(x, out, rho, g1, vx) + k @ f(x, rho, c)[2:]


def rk4(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    k1 = fun(x)
    k2 = fun(x + 0.5 * h * k1)
    k3 = fun(x + 0.5 * h * k2)
    k4 = fun(x + h * k3)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def simulate_design_model(x0: np.ndarray, g1_of_t: Callable[[float], np.ndarray],
                          params: SmcParams, steps: int, g_hat_delay: bool = True,
                          period: float = DT, rho: float = 0.0
                          ) -> tuple[np.ndarray, list[SmcOutput]]:
    """
    Closed loop on eq 11 with fault g = [g1(t); 0; 0], controller output held over a period.

    g_hat = g1 one period late (what the time-delay estimator of eq 16 would return with an
    exact state) or g1 itself. Returns the states at the samples and the outputs.
    """
    ctl = SlidingModeController(DESIGN, params, period)
    c = coefficients(DESIGN, VX)
    bm = B(c)
    x = np.asarray(x0, dtype=float)
    xs, outs = [x.copy()], []
    for i in range(steps):
        t = i * period
        g_hat = np.concatenate([g1_of_t(t - period if g_hat_delay else t), np.zeros(2)])
        out = ctl.step(x, VX, rho, g_hat)
        u = np.array([out.front_steer, out.yaw_moment])

        def rhs(z: np.ndarray, t0: float = t, u: np.ndarray = u) -> np.ndarray:
            return f(z, rho, c) + bm @ u + np.concatenate([g1_of_t(t0), np.zeros(2)])
        sub = 10  # RK4 at period/10 with a frozen fault: the fault varies slowly over 1 ms
        for _ in range(sub):
            x = rk4(rhs, x, period / sub)
        xs.append(x.copy())
        outs.append(out)
    return np.array(xs), outs


# --- design-model algebra -------------------------------------------------------------------

def test_coefficients_and_b1_inverse_match_the_reference_values() -> None:
    """u = B1^-1*(-f1 - k*f2 + u2) (eqs 19-20) computed with docs/equations.md 1.4's numbers."""
    c = coefficients(DESIGN, VX)
    for name, value in REF.items():
        assert getattr(c, name) == pytest.approx(value, rel=1e-12), name
    x = np.array([0.01, 0.05, 0.02, 0.3])
    rho = 0.004
    out = fresh_step(x, rho)
    # The same law written out with the printed coefficients (k of 1.7 at 20 m/s).
    k = np.array([[0.0, 0.0], [2.0 * P.zeta * P.wn, P.wn**2 / VX]])
    f1 = np.array([REF['a1'] * x[0] + REF['a2'] * x[1], REF['a3'] * x[0] + REF['a4'] * x[1]])
    f2 = np.array([x[1] - VX * rho, VX * (x[2] + x[0])])
    s = x[:2] - np.array([0.0, VX * rho]) + k @ x[2:]
    u2 = -P.epsilon * s / max(np.linalg.norm(s), P.xi2)
    w = -f1 - k @ f2 + u2
    u = np.array([out.front_steer, out.yaw_moment])
    np.testing.assert_allclose(out.surface, s, rtol=1e-12)
    # The printed inverse has 5 significant digits (0.26667 = 4/15 to 1.25e-5).
    np.testing.assert_allclose(u, REF_B1_INV @ w, rtol=2e-5)
    b1_ref = np.array([[REF['b1'], 0.0], [REF['b2'], REF['b3']]])
    np.testing.assert_allclose(b1_ref @ u, w, rtol=1e-9)  # inverse used, not transposed
    assert not out.saturated and out.in_layer is False


@pytest.mark.parametrize('vx', [5.0, 20.0, 35.0])
@pytest.mark.parametrize('wn, zeta', [(2.0, 0.9), (3.0, 0.9), (1.5, 0.7)])
def test_sliding_dynamics_have_the_designed_polynomial(vx: float, wn: float,
                                                       zeta: float) -> None:
    """On s = 0: lambda^2 + 2*zeta*wn*lambda + wn^2 whatever vx (k22 = wn^2/vx, 1.7)."""
    params = replace(P, wn=wn, zeta=zeta)
    k = surface_matrix(params, vx)
    np.testing.assert_allclose(sliding_characteristic_polynomial(k, vx),
                               [1.0, 2.0 * zeta * wn, wn**2], rtol=1e-12)


def test_surface_matrix_reference_value() -> None:
    """1.7: k = [0 0; 3.6 0.2] at 20 m/s with wn = 2, zeta = 0.9."""
    np.testing.assert_allclose(surface_matrix(replace(P, wn=2.0), 20.0),
                               [[0.0, 0.0], [3.6, 0.2]], rtol=1e-12)


@pytest.mark.parametrize('params, layer_poles', [
    (P, (-10.0, -10.0)),  # vector_norm: -epsilon/xi2 on both channels
    (replace(P, switching='componentwise', epsilon_componentwise=(0.05, 0.2),
             xi2_componentwise=(0.005, 0.04)), (-10.0, -5.0)),
])
def test_closed_loop_poles_on_the_design_model(params: SmcParams,
                                               layer_poles: tuple[float, float]) -> None:
    """
    Linearised closed loop of eq 11 + SMC inside the layer (g = 0, rho = 0).

    Expect the two surface poles -tau/xi2 and the roots of the 1.7 polynomial. Inside the
    layer u is affine in x, so central differences are exact up to round-off.
    """
    c = coefficients(DESIGN, VX)

    def u_of(x: np.ndarray) -> np.ndarray:
        out = fresh_step(x, params=params)
        assert out.in_layer
        return np.array([out.front_steer, out.yaw_moment])
    h = 1e-7
    du = np.column_stack([(u_of(h * e) - u_of(-h * e)) / (2.0 * h) for e in np.eye(4)])
    a_cl = np.array([[c.a1, c.a2, 0, 0], [c.a3, c.a4, 0, 0], [0, 1, 0, 0], [VX, 0, VX, 0]]) \
        + B(c) @ du
    expected = np.concatenate([layer_poles,
                               np.roots([1.0, 2.0 * params.zeta * params.wn, params.wn**2])])
    got = np.linalg.eigvals(a_cl)
    # Match each expected pole to the nearest computed one; round-off of the repeated pole
    # is ~sqrt(1e-16 * |entries|) ~ 1e-5.
    for pole in expected:
        assert np.min(np.abs(got - pole)) < 1e-4, (pole, got)


# --- Lyapunov function (eq 22) ---------------------------------------------------------------

def test_v2_derivative_is_negative_outside_the_layer() -> None:
    """
    Eq 22 pointwise: V2_dot = s'*(u2 + g1) <= -(tau - ||g1||)*||s|| on the design model.

    Random states (fixed seed) with s outside the layer, fault estimates up to 3 in each
    channel and an estimation error of at most 0.9*epsilon, so ||g1|| < tau. The identity
    s_dot = u2 + g1 is exact algebra, hence the round-off tolerance.
    """
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        x = rng.uniform([-0.05, -0.3, -0.1, -1.0], [0.05, 0.3, 0.1, 1.0])
        g1_hat = rng.uniform(-3.0, 3.0, 2)
        d = rng.normal(size=2)
        g1 = g1_hat + 0.9 * P.epsilon * rng.uniform() * d / np.linalg.norm(d)
        out = fresh_step(x, g_hat=np.concatenate([g1_hat, [0.0, 0.0]]))
        if out.in_layer or out.saturated:
            continue
        s = out.surface
        s_dot = surface_rate(x, out, g1=g1)
        u2 = -out.tau * s / np.linalg.norm(s)
        np.testing.assert_allclose(s_dot, u2 + g1, atol=1e-9)
        v2_dot = float(s @ s_dot)
        bound = -(out.tau - np.linalg.norm(g1)) * np.linalg.norm(s)
        assert v2_dot <= bound + 1e-9 and bound < 0.0
        checked += 1
    assert checked > 100  # enough samples fell outside the layer


@pytest.mark.parametrize('period', [0.001, DT])
def test_v2_decreases_along_trajectories_until_the_layer(period: float) -> None:
    """
    Eq 22 along a closed-loop trajectory of eq 11 with a bounded, time-varying fault.

    g1(t) = [0.3*sin(2t), 1.5*cos(3t)] (||g1|| <= 1.53), g_hat = g1 one period late (error <=
    period*||g1_dot|| <= 0.046 < epsilon = 0.3). Start 0.25 m left of the path, outside the
    layer (s2 = k22*0.25 = 0.2 rad/s with the default wn = 4; larger offsets make the reaching
    phase ask for more than the 5000 N m limit, and eq 22 holds only unsaturated). While the
    surface is outside the (effective) layer at two successive samples V2 must drop; eq 22 gives
    d||s||/dt <= -(epsilon - 0.046), which bounds the reaching time; afterwards the layer is
    invariant in continuous time, and the hold of one period may only overshoot it by
    O(period*(tau + ||g1||)/xi2_eff) ~ 5 % (bound 10 %).
    """
    def g1(t: float) -> np.ndarray:
        return np.array([0.3 * math.sin(2.0 * t), 1.5 * math.cos(3.0 * t)])
    steps = int(round(3.0 / period))
    x0 = np.array([0.0, 0.0, 0.0, 0.25])
    _, outs = simulate_design_model(x0, g1, P, steps, period=period)
    assert not any(o.saturated for o in outs)
    v2 = np.array([0.5 * o.surface @ o.surface for o in outs])
    outside = np.array([not o.in_layer for o in outs])
    assert outside[0]
    both = outside[:-1] & outside[1:]
    assert np.all(np.diff(v2)[both] < 0.0)
    first_in = int(np.argmin(outside))
    assert first_in > 0
    t_reach_bound = np.linalg.norm(outs[0].surface) / (P.epsilon - 0.046)
    assert first_in * period <= t_reach_bound
    assert all(np.linalg.norm(o.surface) <= 1.1 * o.layer[0] for o in outs[first_in:])


def test_discrete_layer_is_sane_at_10_ms() -> None:
    """
    1.11's check tau*dt/xi2 << 1, with a large fault on the design model at 10 ms.

    g1 = [0, 5] rad/s^2 (g_hat exact): tau = 5.3. Inside the layer eq 21 makes the sampled
    surface s2_k+1 - s* = (1 - tau*dt/xi2_eff)*(s2_k - s*), so successive increments have
    the ratio 1 - tau*dt/xi2_eff. Printed layer (layer_gain_max effectively infinite):
    tau*dt/xi2 = 1.77, ratio -0.77, a sign-alternating (chattering) surface that any actuator
    lag destabilises. Default widening xi2_eff = tau/layer_gain_max: ratio 1 - 0.2 = 0.8,
    monotone, and s settles at g1*xi2_eff/tau = g1/layer_gain_max. Tolerance 0.02 on the
    ratio: the held equivalent control cancels the drift only at the samples (measured
    offsets ~0.01). (The actuator limits are lifted: 5 rad/s^2 is 5000 N m of yaw moment by
    itself, and this test is about the layer only.) The printed-layer case is run at wn = 3:
    the ratio neglects the path-error drift k*f2 between samples, which grows with the
    surface's wn (offsets 0.015 at wn = 3, 0.035 at the default 4, in the chattering case
    only; the widened default layer stays within 0.004 at wn = 4).
    """
    def g1(_: float) -> np.ndarray:
        return np.array([0.0, 5.0])
    x0 = np.array([0.0, 0.0, 0.0, 0.5])
    unlimited = replace(P, yaw_moment_limit=1e6, steer_limit=10.0)
    for params in (replace(unlimited, layer_gain_max=1e9, wn=3.0), unlimited):
        _, outs = simulate_design_model(x0, g1, params, 300, g_hat_delay=False)
        assert not any(o.saturated for o in outs)
        ratio = max(o.tau * DT / o.layer[0] for o in outs)
        s2 = np.array([o.surface[1] for o in outs])
        first = next(i for i, o in enumerate(outs) if o.in_layer)
        increments = np.diff(s2[first:first + 16])
        np.testing.assert_allclose(increments[1:] / increments[:-1], 1.0 - ratio, atol=0.02)
        if params.layer_gain_max > 1e6:
            assert ratio == pytest.approx(5.3 * DT / P.xi2)
        else:
            assert ratio == pytest.approx(P.layer_gain_max * DT)
            assert s2[-1] == pytest.approx(5.0 / P.layer_gain_max, rel=1e-3)


# --- signs, limits, options ------------------------------------------------------------------

@pytest.mark.parametrize('x, yaw_sign', [
    ([0.0, 0.0, 0.0, 0.2], -1.0),    # left of the path -> turn right
    ([0.0, 0.0, 0.0, -0.2], 1.0),
    ([0.0, 0.0, 0.02, 0.0], -1.0),   # pointing left -> turn right
    ([0.0, 0.05, 0.0, 0.0], -1.0),   # yawing left faster than gamma_d = 0
])
def test_path_errors_give_the_right_turning_demand(x: list[float], yaw_sign: float) -> None:
    """
    1.7 sign check: e > 0 (left of the path) lowers the yaw-rate target, i.e. turns right.

    In the decoupled design the path errors act through the yaw channel: the commanded yaw
    acceleration (eq 17 on the design model) and DeltaMz take the sign; delta_f only holds
    beta = 0 (it is exactly 0 when beta = gamma = 0, and counters gamma's sideslip build-up
    otherwise).
    """
    x = np.array(x)
    out = fresh_step(x)
    assert np.sign(x1_acceleration(x, out)[1]) == yaw_sign
    assert np.sign(out.yaw_moment) == yaw_sign
    assert np.sign(out.surface[1]) == -yaw_sign
    if x[1] == 0.0:
        assert out.front_steer == pytest.approx(0.0, abs=1e-15)


def test_sideslip_is_steered_out() -> None:
    """
    beta > 0 -> s1 > 0 -> commanded beta_dot < 0 on the design model (s1_dot = u2_1).

    The steering sign itself is not invariant: the equivalent control (20) cancels the
    natural sideslip damping a1*beta (+6.25*beta of beta_dot). Inside the layer the layer
    gain tau/xi2 = 10 1/s exceeds |a1|, so delta_f < 0; far outside (beta = 0.3 rad) the
    switching term is bounded by tau and delta_f > 0 while beta still decreases.
    """
    for beta, steer_sign in ((0.02, -1.0), (0.3, 1.0)):
        x = np.array([beta, 0.0, 0.0, 0.0])
        out = fresh_step(x)
        assert out.surface[0] > 0.0 and np.sign(out.front_steer) == steer_sign
        assert x1_acceleration(x, out)[0] == pytest.approx(-out.tau * min(beta / P.xi2, 1.0))


def test_left_turn_reference() -> None:
    """rho > 0 on the path while driving straight: gamma_d = vx*rho > 0, turn left."""
    x = np.zeros(4)
    out = fresh_step(x, rho=0.005)
    assert out.reference_yaw_rate == pytest.approx(VX * 0.005)
    assert out.yaw_moment > 0.0 and x1_acceleration(x, out, rho=0.005)[1] > 0.0


def test_saturation_flags_and_yaw_channel_priority() -> None:
    """Limits of 1.9 step 6; DeltaMz is recomputed with the limited delta_f (B1 triangular)."""
    nominal = fresh_step(np.array([0.005, 0.02, 0.01, 0.1]))
    assert not nominal.saturated
    # Outside the layer eq 21 is bounded by tau, so a large offset alone is not enough:
    # the heading error enters the equivalent control through -k22*vx*psi (-9000 N m here).
    big_psi = fresh_step(np.array([0.0, 0.0, 1.0, 0.0]))
    assert big_psi.saturated and big_psi.yaw_moment == -P.yaw_moment_limit
    assert big_psi.front_steer == pytest.approx(0.0, abs=1e-15)
    # Steering-only saturation: yawing at 0.15 rad/s asks for delta_f = 0.041 rad, limited
    # to 0.02; DeltaMz (-2.5 kN m free, -1.5 kN m limited) stays inside its limit.
    x = np.array([0.0, 0.15, 0.0, 0.0])
    tight = replace(P, steer_limit=0.02)
    limited = fresh_step(x, params=tight)
    free = fresh_step(x)
    assert not free.saturated and free.front_steer > tight.steer_limit
    assert limited.saturated and limited.front_steer == tight.steer_limit
    assert abs(limited.yaw_moment) < P.yaw_moment_limit
    # same commanded yaw acceleration with the limited steering
    assert x1_acceleration(x, limited)[1] == pytest.approx(x1_acceleration(x, free)[1],
                                                           rel=1e-9)
    small = replace(P, steer_limit=0.01, yaw_moment_limit=100.0)
    out = fresh_step(np.array([0.01, 0.1, 0.05, 1.0]), params=small)
    assert out.saturated and abs(out.front_steer) <= 0.01 and abs(out.yaw_moment) <= 100.0


def _run_reference(params: SmcParams, rhos: np.ndarray) -> list[SmcOutput]:
    """Feed a curvature sequence with the vehicle exactly on the path (x = 0, gamma = vx*rho)."""
    ctl = SlidingModeController(DESIGN, params, DT)
    return [ctl.step(np.array([0.0, VX * r, 0.0, 0.0]), VX, float(r), np.zeros(4))
            for r in rhos]


def test_literal_and_fixed_feedforward_differ_only_when_gamma_d_varies() -> None:
    """
    Eq 20 [fix] vs printed: the difference is B1^-1*[0, gamma_d_dot] = [0, gamma_d_dot/b3].

    Constant curvature: identical outputs. A ramp and a step: same steering, yaw moments
    differing by exactly gamma_d_dot/b3, and gamma_d_dot integrates to vx*delta_rho.
    """
    b3 = coefficients(DESIGN, VX).b3
    constant = np.full(50, 0.004)
    fixed = _run_reference(P, constant)
    literal = _run_reference(replace(P, feedforward='literal'), constant)
    for a, b in zip(fixed, literal):
        assert a.front_steer == b.front_steer and a.yaw_moment == b.yaw_moment
    varying = np.concatenate([np.zeros(20), np.linspace(0.0, 0.004, 50), np.full(50, 0.004),
                              np.zeros(150)])
    fixed = _run_reference(P, varying)
    literal = _run_reference(replace(P, feedforward='literal'), varying)
    diffs = np.array([a.yaw_moment - b.yaw_moment for a, b in zip(fixed, literal)])
    gdd = np.array([a.reference_yaw_rate_dot for a in fixed])
    np.testing.assert_allclose([a.front_steer for a in fixed],
                               [b.front_steer for b in literal], atol=1e-15)
    np.testing.assert_allclose(diffs, gdd / b3, rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(diffs)) > 100.0           # a real difference while rho moves
    np.testing.assert_allclose(diffs[:20], 0.0, atol=1e-9)
    # gamma_d_dot integrates to vx*rho_f: up by vx*0.004 over the ramp and plateau (the
    # ramp's 0.1 s filter lag has decayed to e^-5 of itself, 0.1 % of the rise, by sample
    # 120), back to 0 after the step down (15 filter time constants: e^-15 left).
    assert np.sum(gdd[:120]) * DT == pytest.approx(VX * 0.004, rel=2e-3)
    assert abs(np.sum(gdd) * DT) < 1e-7


def test_curvature_step_is_never_differentiated_raw() -> None:
    """
    A curvature step of 0.01 1/m at 20 m/s (case-2 arc exit): the raw difference would be
    vx*0.01/dt = 20 rad/s^2 (2e4 N m of yaw moment in one sample); the filtered derivative
    peaks at vx*0.01*(1 - exp(-dt/tau))/dt = 1.90 rad/s^2 and integrates to vx*0.01 exactly.
    """
    rhos = np.concatenate([np.full(10, -0.01), np.zeros(200)])
    gdd = np.array([o.reference_yaw_rate_dot for o in _run_reference(P, rhos)])
    peak = VX * 0.01 * (1.0 - math.exp(-DT / P.rho_filter_tau)) / DT
    assert np.max(np.abs(gdd)) == pytest.approx(peak, rel=1e-9)
    assert np.sum(gdd) * DT == pytest.approx(VX * 0.01, rel=1e-6)  # 200 steps = 20 tau


def test_friction_clamp_of_the_reference_yaw_rate() -> None:
    """|gamma_d| <= 0.85*mu*g/vx (1.7); gamma_d_dot = 0 while clamped."""
    params = replace(P, mu_road=0.5)
    limit = 0.85 * 0.5 * 9.81 / VX
    assert yaw_rate_limit(params, VX) == pytest.approx(limit)
    outs = _run_reference(params, np.concatenate([np.zeros(5), np.full(100, 0.05)]))
    assert outs[-1].reference_yaw_rate == pytest.approx(limit)
    assert outs[-1].reference_yaw_rate_dot == 0.0
    assert max(abs(o.reference_yaw_rate) for o in outs) <= limit + 1e-15
    neg = _run_reference(params, np.full(3, -0.05))
    assert neg[-1].reference_yaw_rate == pytest.approx(-limit)


def test_componentwise_switching() -> None:
    """1.7 option: u2_i = -(|g1_hat_i| + epsilon_i)*sat(s_i/xi2_i), per channel."""
    params = replace(P, switching='componentwise')
    x = np.array([0.02, 0.0, 0.0, 0.01])  # s1 = 0.02 > 0.005 (outside), s2 = 0.0045
    g_hat = np.array([0.1, -0.4, 0.0, 0.0])
    out = fresh_step(x, g_hat=g_hat, params=params)
    taus = np.abs(g_hat[:2]) + np.array(params.epsilon_componentwise)
    np.testing.assert_allclose(out.tau_components, taus, rtol=1e-12)
    # layer widened in the yaw channel: tau_2/layer_gain_max = 0.03 > xi2_2 = 0.02
    layers = np.maximum(np.array(params.xi2_componentwise), taus / params.layer_gain_max)
    np.testing.assert_allclose(out.layer, layers, rtol=1e-12)
    assert out.layer[1] > params.xi2_componentwise[1]
    expected_u2 = -taus * np.clip(out.surface / layers, -1, 1)
    np.testing.assert_allclose(surface_rate(x, out, params=params), expected_u2, atol=1e-12)
    assert not out.in_layer and expected_u2[0] == -taus[0]


def test_explicit_compensation_cancels_the_estimate() -> None:
    """
    1.7 [proposed]: u1 includes -g1_hat and tau = epsilon + tde_error_bound, so on the
    design model s_dot = u2 + g1 - g1_hat: with an exact estimate only u2 is left.
    """
    params = replace(P, explicit_compensation=True, tde_error_bound=0.05)
    x = np.array([0.01, 0.02, 0.01, 0.2])
    g1 = np.array([0.2, 1.5])
    out = fresh_step(x, g_hat=np.concatenate([g1, [0.0, 0.0]]), params=params)
    assert out.tau == pytest.approx(P.epsilon + 0.05)
    s = out.surface
    u2 = -out.tau * s / max(np.linalg.norm(s), out.layer[0])
    np.testing.assert_allclose(surface_rate(x, out, g1=g1, params=params), u2, atol=1e-12)
    passive = fresh_step(x, g_hat=np.concatenate([g1, [0.0, 0.0]]))
    assert passive.tau == pytest.approx(np.linalg.norm(g1) + P.epsilon)


def test_rear_steer_zero_is_eq20() -> None:
    """rear_steer = 0 (the default) gives the same commands bit for bit, period after period."""
    a, b = (SlidingModeController(DESIGN, P, DT) for _ in range(2))
    for k in range(20):
        x = np.array([0.01, 0.05 - 0.002 * k, 0.02, 0.3 - 0.01 * k])
        g_hat = np.array([0.1, 0.5 * math.sin(0.3 * k), 0.0, 0.0])
        rho = 0.004 if k < 10 else 0.0
        out_a, out_b = a.step(x, VX, rho, g_hat), b.step(x, VX, rho, g_hat, rear_steer=0.0)
        assert (out_a.front_steer, out_a.yaw_moment) == (out_b.front_steer, out_b.yaw_moment)
        np.testing.assert_array_equal(out_a.surface, out_b.surface)


@pytest.mark.parametrize('d_r', [math.radians(2.0), -math.radians(1.0)])
def test_rear_steer_is_a_known_input_the_equivalent_control_removes(d_r: float) -> None:
    """
    docs/equations.md 4.3 item 1: x1_dot = f1 + B1*u + B1_rear*d_r. With the measured d_r the
    command differs from the one without rear steer by exactly -B1^-1*B1_rear*d_r, so the
    design model's x1_dot, hence s_dot (eq 22), is the same: the rear axle is cancelled,
    not fought through the fault estimate. In-phase rear steer to the left (d_r > 0) is
    answered by the front to the right (delta_f -= (Cr/Cf)*d_r).
    """
    x = np.array([0.01, 0.05, 0.02, 0.3])
    g_hat = np.array([0.2, -0.8, 0.0, 0.0])
    plain = fresh_step(x, 0.004, g_hat)
    ctl = SlidingModeController(DESIGN, P, DT)
    told = ctl.step(x, VX, 0.004, g_hat, rear_steer=d_r)
    c = coefficients(DESIGN, VX)
    rear = B_rear(c)[:2] * d_r
    np.testing.assert_allclose(x1_acceleration(x, told, 0.004) + rear,
                               x1_acceleration(x, plain, 0.004), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(told.surface, plain.surface)   # s does not depend on d_r
    assert told.tau == plain.tau
    assert told.front_steer - plain.front_steer == pytest.approx(
        -DESIGN.Cr / DESIGN.Cf * d_r, rel=1e-9)
    assert not (told.saturated or plain.saturated)
    # a non-finite rear angle holds the last output like any other input
    assert ctl.step(x, VX, 0.004, g_hat, rear_steer=math.nan).held


def test_a_constant_rear_angle_does_not_move_the_closed_loop() -> None:
    """
    Closed loop on the design model with 3 deg of rear steer from 0.5 s (a step the SMC is
    told of, the observer's role played by the exact state): the trajectory is the one
    without rear steer to rounding (the algebra is exact on the design model); without the
    angle the same step (g_hat = 0, not estimated) moves the car off its path.
    """
    c = coefficients(DESIGN, VX)
    bm, br = B(c), B_rear(c)

    def run(rear_on: bool, tell: bool) -> np.ndarray:
        ctl = SlidingModeController(DESIGN, P, DT)
        x = np.array([0.0, 0.0, 0.01, 0.2])
        xs = [x.copy()]
        for i in range(300):
            d_r = math.radians(3.0) if rear_on and i * DT >= 0.5 else 0.0
            out = ctl.step(x, VX, 0.0, np.zeros(4), rear_steer=d_r if tell else 0.0)
            u = np.array([out.front_steer, out.yaw_moment])
            for _ in range(10):
                x = rk4(lambda z, u=u, d_r=d_r: f(z, 0.0, c) + bm @ u + br * d_r, x, DT / 10)
            xs.append(x.copy())
        return np.array(xs)

    base = run(False, False)
    np.testing.assert_allclose(run(True, True), base, atol=1e-9)
    assert np.max(np.abs(run(True, False)[:, 3] - base[:, 3])) > 1.0   # measured 29 m


def test_non_finite_inputs_hold_the_last_output() -> None:
    ctl = SlidingModeController(DESIGN, P, DT)
    first = ctl.step(np.array([0.0, 0.0, 0.0, 0.1]), VX, 0.0, np.zeros(4))
    held = ctl.step(np.array([0.0, math.nan, 0.0, 0.1]), VX, 0.0, np.zeros(4))
    assert held.held and held.yaw_moment == first.yaw_moment and ctl.invalid_inputs == 1
    assert ctl.step(np.zeros(4), math.inf, 0.0, np.zeros(4)).held
    ctl.reset()
    zero = ctl.step(np.zeros(4), VX, 0.0, np.array([math.nan, 0.0, 0.0, 0.0]))
    assert zero.held and zero.front_steer == 0.0 and zero.yaw_moment == 0.0


def test_parameter_validation() -> None:
    with pytest.raises(ValueError, match='switching'):
        SmcParams(switching='norm')
    with pytest.raises(ValueError, match='feedforward'):
        SmcParams(feedforward='paper')
    with pytest.raises(ValueError, match='xi2 '):
        SmcParams(xi2=0.0)
    with pytest.raises(ValueError, match='epsilon_componentwise'):
        SmcParams(epsilon_componentwise=(0.1, -1.0))
    with pytest.raises(ValueError, match='period'):
        SlidingModeController(DESIGN, P, 0.0)
    assert SmcParams(xi2_componentwise=[0.01, 0.02]).xi2_componentwise == (0.01, 0.02)


@pytest.mark.parametrize('switching', ['vector_norm', 'componentwise'])
@pytest.mark.parametrize('feedforward, explicit', [('fixed', False), ('literal', True)])
def test_step_is_the_matrix_form(switching, feedforward, explicit):
    params = SmcParams(switching=switching, feedforward=feedforward,
                       explicit_compensation=explicit, tde_error_bound=0.1 if explicit else 0.0)
    ctrl = SlidingModeController(DESIGN, params, DT)
    rng = np.random.default_rng(11)
    for k in range(300):
        x = rng.normal(size=4) * [0.02, 0.2, 0.05, 0.5] * (3.0 if k % 7 == 0 else 1.0)
        g_hat = rng.normal(size=4) * 0.5
        vx, rho = 0.5 + 25.0 * rng.random(), rng.normal() * 0.02
        rear = rng.normal() * 0.01 if k % 2 else 0.0
        out = ctrl.step(x, vx, rho, g_hat, rear_steer=rear)
        delta, moment, s, taus, xis = matrix_form_control(DESIGN, params, out, x, vx, rho, g_hat, rear)
        np.testing.assert_allclose([out.front_steer, out.yaw_moment], [delta, moment],
                                   rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out.surface, s, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.tau_components, taus, rtol=1e-12)
        np.testing.assert_allclose(out.layer, xis, rtol=1e-12)


def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, ftc_controller.smc; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)


# --- closed loop on the 4WS4WD plant ---------------------------------------------------------

def stand_in_torques(yaw_moment: float, delta: float, total_force: float, vp) -> np.ndarray:
    """
    TEST STAND-IN for the lower layer (the real allocator is someone else's).

    Fx_i = Bx_i/sum(Bx^2)*DeltaMz (minimum-norm forces for the moment, physical row of
    eq 3' in WHEELS order) plus total_force/4 on each wheel; T_i = r*Fx_i within +-T_max.
    """
    bx = np.empty(4)
    bx[FL] = -vp.bf * math.cos(delta) + vp.lf * math.sin(delta)
    bx[FR] = vp.bf * math.cos(delta) + vp.lf * math.sin(delta)
    bx[RL] = -vp.br
    bx[RR] = vp.br
    fx = bx / np.sum(bx**2) * yaw_moment + total_force / 4.0
    return np.clip(vp.r * fx, -vp.motor_torque_max, vp.motor_torque_max)


def run_plant(scenario: str, tde: bool, params: SmcParams = P) -> dict[str, float]:
    """
    Drive a scenario with the SMC; return max |e| [m], heading-error range [deg], max |beta|
    [deg] and the RMS second difference of DeltaMz over 3-7 s [N m] (chatter measure).

    tde=False: g_hat = 0 ("without FTC", 1.10). tde=True: a crude stand-in for eq 16 from
    the true state, g_hat_k = (x_k - x_k-1)/dt - f(x_k-1) - B*u_k-1 (g2 set to 0).
    Speed keeping: F = m*k_v*(v_ref - vx) + f_r*m*g, k_v = 1 1/s (1.8).
    """
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario(scenario))
    vp = sim.vehicle
    design = DesignParams.from_vehicle(vp)
    ctl = SlidingModeController(design, replace(params, mu_road=sim.scenario.mu), sim.period)
    g_hat = np.zeros(4)
    previous = None
    e, psi, beta, moment, t = [], [], [], [], []
    while not sim.finished:
        out = sim.outputs()
        truth = out.truth
        x = np.array([truth.sideslip, out.measurement.yaw_rate, out.sensed.heading_error,
                      out.sensed.lateral_offset])
        rho = out.sensed.curvature
        if tde and previous is not None:
            x_prev, u_prev, rho_prev, vx_prev = previous
            c = coefficients(design, vx_prev)
            g_hat = (x - x_prev) / sim.period - f(x_prev, rho_prev, c) - B(c) @ u_prev
            g_hat[2:] = 0.0
        cmd = ctl.step(x, truth.vx, rho, g_hat)
        force = vp.m * 1.0 * (sim.scenario.speed - truth.vx) + vp.f_r * vp.m * 9.81
        torque = stand_in_torques(cmd.yaw_moment, truth.front_steer_angle, force, vp)
        previous = (x, np.array([cmd.front_steer, cmd.yaw_moment]), rho, truth.vx)
        e.append(out.true.lateral_offset)
        moment.append(cmd.yaw_moment)
        t.append(out.t)
        psi.append(out.true.heading_error)
        beta.append(truth.sideslip)
        sim.step(PlantInputs(front_steer=cmd.front_steer, wheel_torque=torque))
    result = dict(e_max=float(np.max(np.abs(e))), psi_min=math.degrees(min(psi)),
                  psi_max=math.degrees(max(psi)),
                  beta_max=math.degrees(float(np.max(np.abs(beta)))))
    window = np.array(moment)[(np.array(t) > 3.0) & (np.array(t) < 7.0)]
    result['moment_chatter'] = float(np.sqrt(np.mean(np.diff(window, 2)**2)))
    print(f'\n{scenario} tde={tde}: ' + ', '.join(f'{k}={v:.3f}' for k, v in result.items()))
    return result


def test_fault_free_lane_change_without_fault_estimate() -> None:
    """
    chen2019_case1_lane_change_nofault, g_hat = 0: the acceptance figures of case 1
    (max |e| <= 0.15 m, heading error in [-2, 2] deg, sideslip within +-1 deg).
    Measured with the defaults: 0.071 m, [-0.30, 0.29] deg, 0.27 deg (wn = 3: 0.098 m).
    """
    r = run_plant('chen2019_case1_lane_change_nofault', tde=False)
    assert r['e_max'] <= 0.15
    assert -2.0 <= r['psi_min'] and r['psi_max'] <= 2.0
    assert r['beta_max'] <= 1.0


def test_faulty_lane_change_without_ftc_loses_the_path() -> None:
    """
    chen2019_case1_lane_change (steering gain x2 from 5 s), g_hat = 0 ("without FTC"): tau
    stays at epsilon and the lane change is lost (paper Fig 6: the offset grows to -15 m).
    Measured: the car spins, max |e| ~ 5.5 m. Threshold 1 m: an order of magnitude above
    the with-estimate run below.
    """
    r = run_plant('chen2019_case1_lane_change', tde=False)
    assert r['e_max'] > 1.0


def test_faulty_lane_change_with_a_true_state_fault_estimate() -> None:
    """
    Same scenario with the crude true-state TDE (passive FTC: tau = ||g1_hat|| + epsilon):
    the case-1 acceptance figures. Measured: 0.043 m, [-0.20, 0.21] deg, 0.12 deg
    (wn = 3: 0.066 m).
    """
    r = run_plant('chen2019_case1_lane_change', tde=True)
    assert r['e_max'] <= 0.15
    assert -2.0 <= r['psi_min'] and r['psi_max'] <= 2.0
    assert r['beta_max'] <= 1.0


def test_circle_with_a_true_state_fault_estimate() -> None:
    """
    chen2019_case2_circle (sine yaw-moment fault, mu 0.8) with the crude TDE.

    Measured: max |e| = 0.185 m with the default wn = 4 (0.285 m at wn = 3): holding
    beta = 0 on the R = 100 m arc drives the front tyres to ~80 % of their friction, which
    leaves a persistent g1 ~ [0.1, 1.1] that the passive law only reduces to
    s2 ~ g1/layer_gain_max, i.e. e ~ s2*vx/wn^2 (module docstring). Bound 0.4 m: a
    regression guard (wn = 2 gives 0.56 m), not the acceptance figure (the chain's is checked
    by ftc_tools' headless runs). Chatter guard: RMS of the second difference of DeltaMz over
    3-7 s (a smooth 2000 N m, 0.5 Hz sine alone gives 1.4 N m) is 21 N m with the defaults
    (10 N m at wn = 3), 72 N m with layer_gain_max = 27 and wn = 3, 1.4 kN m with the
    printed (unwidened) layer; bound 40 N m.
    """
    r = run_plant('chen2019_case2_circle', tde=True)
    assert r['e_max'] <= 0.4
    assert r['beta_max'] <= 1.5
    assert r['moment_chatter'] <= 40.0
