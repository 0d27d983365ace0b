"""
Tests of the nominal baseline follower (ftc_controller.baseline), no ROS.

Plants simulated here (all written for these tests, docs/equations.md 1.2-1.4, 1.10):
* the linear single-track model of seed 000 (eqs 6, 7) with the small-angle path errors
  (eqs 8, 10), RK4;
* a nonlinear single-track model with saturating tyres Fy = clip(C*alpha, +-mu*Fz_axle),
  exact Frenet kinematics (docs/equations.md 1.3, proposed plant form), a longitudinal speed
  state driven by the wheel torques, and optionally a steering servo (first-order lag with a
  rate limit, the class of ftc_common VehicleParams.front_steer_tau / front_steer_rate_max).
The controller runs at a 10 ms period (zero-order hold), the plants at 1 ms.
"""
from __future__ import annotations

from collections.abc import Callable
import math
import subprocess
import sys
from types import SimpleNamespace

from ftc_common.wheels import FL, FR, RL, RR
from ftc_controller.baseline import (
    BaselineController, BaselineParams, error_model, feedforward, implemented_gain, lqr_gain,
    speed_force, steady_state_cornering)
import numpy as np
import pytest

P = BaselineParams()
DT_PLANT = 1e-3    # [s]
DT_CTRL = 0.01     # [s] lockstep control period (docs/architecture.md)


# --- helpers -------------------------------------------------------------------------------

def rk4(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dt: float) -> np.ndarray:
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def s_curve_curvature(shift: float = 5.0, length: float = 80.0,
                      start: float = 50.0) -> Callable[[float], float]:
    """
    Clothoid S-curve (docs/equations.md 1.10): four clothoids, curvature triangle +k_m then -k_m.

    kappa_m = 8*shift/length^2 gives the lateral shift for small path angles.
    """
    k_m = 8.0 * shift / length**2
    quarter = length / 4.0

    def rho(s: float) -> float:
        u = s - start
        if u <= 0.0 or u >= length:
            return 0.0
        if u < quarter:
            return k_m * u / quarter
        if u < 3.0 * quarter:
            return k_m * (1.0 - (u - quarter) / quarter)
        return -k_m * (1.0 - (u - 3.0 * quarter) / quarter)
    return rho


def simulate_linear(rho: float, vx: float, t_end: float,
                    controller: BaselineController | None = None) -> np.ndarray:
    """Closed-loop linear single-track + error model (eqs 6-8, 10); final [beta, r, psi, e]."""
    c = controller or BaselineController(P)
    m, iz, lf, lr, cf, cr = P.m, P.Iz, P.lf, P.lr, P.Cf, P.Cr
    a1 = -(cf + cr) / (m * vx)
    a2 = -(1.0 + (cf * lf - cr * lr) / (m * vx**2))
    a3 = (cr * lr - cf * lf) / iz
    a4 = -(cf * lf**2 + cr * lr**2) / (iz * vx)
    b1, b2 = cf / (m * vx), cf * lf / iz
    x = np.zeros(4)
    delta = 0.0
    per = round(DT_CTRL / DT_PLANT)
    for i in range(round(t_end / DT_PLANT)):
        if i % per == 0:
            delta = c.step(x[3], x[2], rho, vx, x[1], vx).front_steer

        def f(z: np.ndarray, delta: float = delta) -> np.ndarray:
            beta, r, psi, _ = z
            return np.array([a1 * beta + a2 * r + b1 * delta, a3 * beta + a4 * r + b2 * delta,
                             r - vx * rho, vx * (psi + beta)])
        x = rk4(f, x, DT_PLANT)
    return x


def simulate_nonlinear(rho_of_s: Callable[[float], float], v0: float, t_end: float,
                       mu: float = 0.5, servo_tau: float = 0.0, servo_rate: float = 1.0,
                       e0: float = 0.0) -> dict[str, np.ndarray]:
    """Nonlinear single-track plant with saturating tyres and Frenet kinematics, see module doc."""
    c = BaselineController(P)
    m, iz, lf, lr, cf, cr, g = P.m, P.Iz, P.lf, P.lr, P.Cf, P.Cr, P.g
    fz_f, fz_r = m * g * lr / P.wheelbase, m * g * lf / P.wheelbase
    x = np.array([0.0, e0, 0.0, 0.0, v0, 0.0, 0.0])  # s, e, psi, vy, vx, r, delta applied
    cmd, force = 0.0, 0.0

    def f(z: np.ndarray) -> np.ndarray:
        s, e, psi, vy, vx, r, d = z
        rho = rho_of_s(s)
        alpha_f = d - math.atan2(vy + lf * r, vx)
        alpha_r = -math.atan2(vy - lr * r, vx)
        fy_f = float(np.clip(cf * alpha_f, -mu * fz_f, mu * fz_f))
        fy_r = float(np.clip(cr * alpha_r, -mu * fz_r, mu * fz_r))
        s_dot = (vx * math.cos(psi) - vy * math.sin(psi)) / (1.0 - rho * e)
        d_dot = float(np.clip((cmd - d) / servo_tau, -servo_rate, servo_rate)) \
            if servo_tau > 0.0 else 0.0
        return np.array([
            s_dot, vx * math.sin(psi) + vy * math.cos(psi), r - rho * s_dot,
            (fy_f * math.cos(d) + fy_r) / m - vx * r,
            (force - fy_f * math.sin(d) - P.f_r * m * g) / m + vy * r,
            (lf * fy_f * math.cos(d) - lr * fy_r) / iz, d_dot])

    per = round(DT_CTRL / DT_PLANT)
    log = []
    for i in range(round(t_end / DT_PLANT)):
        if i % per == 0:
            s, e, psi, _, vx, r, _ = x
            out = c.step(e, psi, rho_of_s(s), vx, r, v0)
            cmd = out.front_steer
            force = float(np.sum(out.wheel_torque)) / P.wheel_radius
            if servo_tau == 0.0:
                x[6] = cmd
        x = rk4(f, x, DT_PLANT)
        log.append(x.copy())
    arr = np.array(log)
    return {'s': arr[:, 0], 'e': arr[:, 1], 'psi': arr[:, 2], 'vx': arr[:, 4],
            'delta': arr[:, 6]}


# --- model and gains -----------------------------------------------------------------------

@pytest.mark.parametrize('vx', [10.0, 20.0, 30.0])
def test_error_model_equals_eq11_in_error_coordinates(vx: float) -> None:
    """
    Rajamani's error model is seed 000 eq 11 in the coordinates [e, e_dot, psi, psi_dot].

    [beta, gamma, psi, e] = T*[e, e_dot, psi, psi_dot] + c*w with beta = e_dot/vx - psi and
    gamma = psi_dot + w (w = vx*rho constant); an independent derivation, so a sign slip in
    either model fails. Exact algebra: tolerance is rounding (1e-9 relative).
    """
    m, iz, lf, lr, cf, cr = P.m, P.Iz, P.lf, P.lr, P.Cf, P.Cr
    a11 = np.array([
        [-(cf + cr) / (m * vx), -(1.0 + (cf * lf - cr * lr) / (m * vx**2)), 0.0, 0.0],
        [(cr * lr - cf * lf) / iz, -(cf * lf**2 + cr * lr**2) / (iz * vx), 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [vx, 0.0, vx, 0.0]])
    b11 = np.array([cf / (m * vx), cf * lf / iz, 0.0, 0.0])
    f11 = np.array([0.0, 0.0, -1.0, 0.0])           # psi_dot = gamma - w
    t = np.array([[0.0, 1.0 / vx, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    c = np.array([0.0, 1.0, 0.0, 0.0])
    t_inv = np.linalg.inv(t)
    a, b, e = error_model(P, vx)
    np.testing.assert_allclose(a, t_inv @ a11 @ t, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b, t_inv @ b11, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(e, t_inv @ (a11 @ c + f11), rtol=1e-9, atol=1e-9)


def test_eq11_reference_values_at_20() -> None:
    """docs/equations.md 1.4 unit-test data: b1 = 3.75 1/s, b2 = 47.7 1/s^2 at 20 m/s."""
    _, b, _ = error_model(P, 20.0)
    assert b[1] / 20.0 == pytest.approx(3.75)       # Rajamani B[1] = Cf/m = b1*vx
    assert b[3] == pytest.approx(47.7)


@pytest.mark.parametrize('vx', np.arange(5.0, 35.01, 0.5))
def test_closed_loop_stable_on_error_model(vx: float) -> None:
    """
    All closed-loop eigenvalues in the left half-plane, 5..35 m/s (beyond v_crit = 32.9 m/s).

    Checked for the gain the controller really applies (e_dot ~ vx*psi, implemented_gain),
    not only for the LQR design gain; margin -0.5 rad/s (the design gives <= -0.9) so a loop
    that is only marginally stable fails.
    """
    c = BaselineController(P)
    a, b, _ = error_model(P, vx)
    k = c.gain(vx)
    for gain in (k, implemented_gain(k, vx)):
        eig = np.linalg.eigvals(a - np.outer(b, gain))
        assert eig.real.max() < -0.5, (vx, eig)
    open_loop = np.linalg.eigvals(a)
    if vx > 33.0:  # oversteer above the critical speed: the controller must stabilise it
        assert open_loop.real.max() > 0.0


def _servo_loop(vx: float, gain: np.ndarray, tau: float = 0.03, tau_v: float = 0.005,
                delay: float = 0.01) -> np.ndarray:
    """Error model + servo (lag tau, lag tau_v) + first-order Pade delay; closed-loop matrix."""
    a, b, _ = error_model(P, vx)
    n = 7                        # x(4), applied angle, servo angle, Pade state
    m = np.zeros((n, n))
    m[:4, :4], m[:4, 4] = a, b
    m[4, 4], m[4, 5] = -1.0 / tau_v, 1.0 / tau_v
    # servo input = Pade output y = -u + z, u = -gain*x: y = gain*x + z
    m[5, 5], m[5, 6], m[5, :4] = -1.0 / tau, 1.0 / tau, gain / tau
    m[6, 6], m[6, :4] = -2.0 / delay, -(4.0 / delay) * gain
    return m


@pytest.mark.parametrize('vx', [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0])
def test_closed_loop_damped_with_steering_servo(vx: float) -> None:
    """
    Robustness that motivated the tuning: damping >= 0.4 with the plant's servo class.

    Servo: 30 ms first-order lag, 5 ms velocity loop, 10 ms hold/delay (ftc_common
    VehicleParams front_steer_tau, steer_velocity_tau; control period). The design gives
    >= 0.49; 0.4 leaves room for rounding but fails the stiff first draft (unstable).
    """
    gain = implemented_gain(BaselineController(P).gain(vx), vx)
    eig = np.linalg.eigvals(_servo_loop(vx, gain))
    assert eig.real.max() < 0.0
    assert min(-ev.real / abs(ev) for ev in eig) >= 0.4, eig


def test_gain_scheduling_bins() -> None:
    """Gains are designed at the 0.5 m/s bin centre and cached; speeds far apart differ."""
    c = BaselineController(P)
    np.testing.assert_array_equal(c.gain(20.2), lqr_gain(P, 20.0))
    np.testing.assert_array_equal(c.gain(19.8), c.gain(20.2))
    assert not np.allclose(c.gain(20.0), c.gain(25.0))
    np.testing.assert_array_equal(c.gain(0.0), lqr_gain(P, P.v_min))   # no 1/vx blow-up


def test_feedforward_reduces_to_rajamani_when_k2_is_zero() -> None:
    """
    delta_ff = m*vx^2*rho/l*(lr/Cf - lf/Cr + lf*k3/Cr) + l*rho - lr*k3*rho (Rajamani 3.3).

    With Rajamani's 2*C written as our axle C. Exact algebra (rel 1e-12).
    """
    k = np.array([0.3, 0.0, 1.7, 0.2])
    rho, vx = 0.01, 20.0
    ell = P.wheelbase
    expected = (P.m * vx**2 * rho / ell * (P.lr / P.Cf - P.lf / P.Cr + P.lf * k[2] / P.Cr)
                + ell * rho - P.lr * k[2] * rho)
    assert feedforward(P, k, rho, vx) == pytest.approx(expected, rel=1e-12)


# --- closed-loop behaviour -----------------------------------------------------------------

@pytest.mark.parametrize('rho, vx', [(1.0 / 200.0, 20.0), (-1.0 / 100.0, 20.0),
                                     (1.0 / 50.0, 10.0)])
def test_zero_steady_state_offset_on_constant_curvature(rho: float, vx: float) -> None:
    """
    With the feed-forward, e -> 0 on a constant curvature (linear single-track + error model).

    The equilibrium of the sampled loop is exactly e = 0 in this model (the feed-forward is
    built for it); left after 15 s: the slowest mode (>= 0.9 rad/s) decayed by e^-13, plus
    the vx*sin(psi) vs vx*psi mismatch (~1e-6 m). Tolerance 1e-4 m. Without the feed-forward
    the same loop settles 0.1-1 m off the path (checked below), so the test can fail.
    """
    x = simulate_linear(rho, vx, t_end=15.0)
    assert abs(x[3]) < 1e-4, x
    _, psi_ss = steady_state_cornering(P, rho, vx)
    assert x[2] == pytest.approx(psi_ss, abs=1e-4)
    # pure feedback steady state: solve (A - B*K_impl)*x = -E*w for the same speed
    a, b, e = error_model(P, vx)
    gain = implemented_gain(BaselineController(P).gain(vx), vx)
    x_fb = np.linalg.solve(a - np.outer(b, gain), -e * vx * rho)
    assert abs(x_fb[0]) > 0.1


def test_signs() -> None:
    """ISO signs: left of path or pointing left -> steer right; left turn -> steer left."""
    c = BaselineController(P)
    vx = 20.0
    assert c.step(0.5, 0.0, 0.0, vx, 0.0, vx).front_steer < 0.0
    assert c.step(0.0, 0.05, 0.0, vx, 0.0, vx).front_steer < 0.0
    assert c.step(0.0, 0.0, 0.0, vx, 0.1, vx).front_steer < 0.0    # yawing left on a straight
    assert c.step(-0.5, 0.0, 0.0, vx, 0.0, vx).front_steer > 0.0
    rho = 0.01
    assert c.step(0.0, 0.0, rho, vx, vx * rho, vx).front_steer > 0.0  # left turn on the path
    assert c.step(0.0, 0.0, -rho, vx, -vx * rho, vx).front_steer < 0.0
    assert c.step(10.0, 0.0, 0.0, vx, 0.0, vx).front_steer == -P.steer_limit


def test_steer_limit_sets_saturated() -> None:
    c = BaselineController(P)
    out = c.step(-20.0, 0.0, 0.0, 20.0, 0.0, 20.0)
    assert out.front_steer == P.steer_limit and out.saturated
    assert not c.step(0.1, 0.0, 0.0, 20.0, 0.0, 20.0).saturated


def test_path_builder_gives_the_lateral_shift() -> None:
    """The test's S-curve shifts the path by 5 m (exact geometry, 1 % for the small-angle k_m)."""
    rho = s_curve_curvature()
    ds = 0.01
    s = np.arange(0.0, 200.0, ds)
    heading = np.cumsum([rho(v) for v in s]) * ds
    y = np.cumsum(np.sin(heading)) * ds
    assert y[-1] == pytest.approx(5.0, rel=0.01)
    assert abs(heading[-1]) < 1e-6


@pytest.mark.parametrize('servo_tau', [0.0, 0.03])
def test_lane_change_with_saturating_tyres(servo_tau: float) -> None:
    """
    Clothoid S-curve, 5 m over 80 m at 20 m/s, mu = 0.5: max |e| < 0.15 m (measured 0.04).

    Peak ay = vx^2*8*5/80^2 = 2.5 m/s^2 < mu*g = 4.9 m/s^2, so the manoeuvre is feasible and
    the error comes from the curvature rate the static feed-forward does not anticipate.
    0.15 m is half the 0.3 m the full-plant integration test allows. Run with ideal steering
    and with a 30 ms / 1 rad/s steering servo. The speed must stay within 0.1 m/s of 20 m/s.
    """
    v0 = 20.0
    log = simulate_nonlinear(s_curve_curvature(), v0, t_end=190.0 / v0, servo_tau=servo_tau)
    assert log['s'][-1] > 185.0                      # the manoeuvre (s = 50..130 m) was driven
    assert np.max(np.abs(log['e'])) < 0.15
    assert abs(log['e'][-1]) < 0.02                  # back on the path after it
    assert np.max(np.abs(log['vx'] - v0)) < 0.1


def test_offset_recovery() -> None:
    """From 0.5 m left of a straight path: back within 5 cm in < 2 s, overshoot < 5 cm."""
    log = simulate_nonlinear(lambda s: 0.0, 20.0, t_end=5.0, servo_tau=0.03, e0=0.5)
    e = log['e']
    t_in = (np.nonzero(np.abs(e) > 0.05)[0][-1] + 1) * DT_PLANT
    assert t_in < 2.0
    assert e.min() > -0.05


# --- speed keeping -------------------------------------------------------------------------

def test_speed_force_and_split() -> None:
    """F = m*k_v*(v_ref - vx) + f_r*m*g split by static loads, T_i = r*F_i (docs/equations.md 1.8)."""
    c = BaselineController(P)
    out = c.step(0.0, 0.0, 0.0, 18.0, 0.0, 20.0)
    f_tot = 800.0 * 1.0 * 2.0 + 0.015 * 800.0 * 9.81
    assert out.total_force == pytest.approx(f_tot)
    assert speed_force(P, 20.0, 18.0) == pytest.approx(f_tot)
    front = P.lr / (2.0 * P.wheelbase)                   # 2161.5 N of 7848 N per front wheel
    rear = P.lf / (2.0 * P.wheelbase)
    expected = P.wheel_radius * f_tot * np.array([front, front, rear, rear])
    np.testing.assert_allclose(out.wheel_torque[[FL, FR, RL, RR]], expected, rtol=1e-12)
    assert np.sum(out.wheel_torque) == pytest.approx(P.wheel_radius * f_tot)
    assert not out.saturated
    assert out.wheel_torque.shape == (4,) and not out.wheel_torque.flags.writeable


def test_speed_law_converges() -> None:
    """
    Point mass m*v_dot = F - f_r*m*g: v -> v_ref with time constant 1/k_v = 1 s.

    From 10 m/s to 20 m/s the front wheels first ask for 548 N m > 400 N m (clipped,
    flagged); once the error is below 7.3 m/s nothing clips and it decays as e^-t, so after
    8 s it is < 0.01 m/s. Tolerance 0.05 m/s.
    """
    c = BaselineController(P)
    v, v_ref = 10.0, 20.0
    saturated = []
    for _ in range(round(8.0 / DT_CTRL)):
        out = c.step(0.0, 0.0, 0.0, v, 0.0, v_ref)
        saturated.append(out.saturated)
        force = float(np.sum(out.wheel_torque)) / P.wheel_radius
        v += DT_CTRL * (force - P.f_r * P.m * P.g) / P.m
        assert np.max(np.abs(out.wheel_torque)) <= P.torque_limit
    assert abs(v - v_ref) < 0.05
    assert saturated[0] and not saturated[-1]
    out = c.step(0.0, 0.0, 0.0, v_ref, 0.0, v_ref)
    assert out.total_force == pytest.approx(P.f_r * P.m * P.g)   # rolling resistance only


# --- robustness of the interface -----------------------------------------------------------

@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('position', range(6))
def test_non_finite_input_holds_last_output(bad: float, position: int) -> None:
    c = BaselineController(P)
    good = [0.3, 0.02, 0.005, 19.0, 0.1, 20.0]
    first = c.step(*good)
    args = list(good)
    args[position] = bad
    held = c.step(*args)
    assert held.held and not first.held
    assert held.front_steer == first.front_steer
    np.testing.assert_array_equal(held.wheel_torque, first.wheel_torque)
    assert held.total_force == first.total_force
    assert c.invalid_inputs == 1
    again = c.step(*[0.0, 0.0, 0.0, 20.0, 0.0, 20.0])
    assert not again.held and again.front_steer != first.front_steer


def test_non_finite_before_any_valid_input_gives_zero_commands() -> None:
    c = BaselineController(P)
    out = c.step(math.nan, 0.0, 0.0, 20.0, 0.0, 20.0)
    assert out.held and out.front_steer == 0.0 and out.total_force == 0.0
    np.testing.assert_array_equal(out.wheel_torque, np.zeros(4))
    c.reset()
    assert c.invalid_inputs == 0


# --- parameters ----------------------------------------------------------------------------

def test_params_defaults_are_table_1() -> None:
    assert (P.m, P.Iz, P.lf, P.lr, P.wheel_radius, P.Cf, P.Cr) == \
        (800.0, 1000.0, 0.795, 0.975, 0.245, 60000.0, 40000.0)
    assert sum(P.load_fractions) == pytest.approx(1.0)
    assert P.load_fractions[FL] == P.load_fractions[FR] == pytest.approx(0.975 / 3.54)


def test_params_validation() -> None:
    with pytest.raises(ValueError):
        BaselineParams(m=-1.0)
    with pytest.raises(ValueError):
        BaselineParams(q_e=0.0)
    with pytest.raises(ValueError):
        BaselineParams(load_fractions=(0.3, 0.3, 0.3, 0.3))


def test_from_vehicle_duck_typed() -> None:
    vehicle = SimpleNamespace(m=900.0, Iz=1100.0, lf=1.0, lr=1.2, Cf=50000.0, Cr=45000.0,
                              r=0.3, tyre_factor=2.0, bf=0.8)
    p = BaselineParams.from_vehicle(vehicle, q_e=2.0, steer_limit=0.4)
    assert (p.m, p.Iz, p.lf, p.lr, p.wheel_radius) == (900.0, 1100.0, 1.0, 1.2, 0.3)
    assert (p.Cf, p.Cr) == (100000.0, 90000.0)          # tyre_factor 2 -> axle = 2*C
    assert (p.q_e, p.steer_limit) == (2.0, 0.4)
    assert p.load_fractions[FL] == pytest.approx(1.2 / 4.4)


def test_from_vehicle_params_of_ftc_common() -> None:
    vehicle_module = pytest.importorskip('ftc_common.vehicle')
    v = vehicle_module.VehicleParams()
    p = BaselineParams.from_vehicle(v)
    assert (p.m, p.Cf, p.Cr, p.wheel_radius) == (v.m, v.Cf_axle, v.Cr_axle, v.r)
    np.testing.assert_allclose(p.load_fractions,
                               np.asarray(v.static_wheel_loads) / (v.m * vehicle_module.G_ACC))
    assert p.torque_limit == v.motor_torque_max and p.f_r == v.f_r


def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, ftc_controller.baseline; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)
