"""
Tests of the nominal front-steering controller (ftc_controller.front_nominal), no ROS.

The design model is the kinematic 4WS model of seed 001, eq 4 rows 1-3 (docs/equations.md 2.1):
X_dot = V*cos(psi), Y_dot = V*sin(psi), psi_dot = V*(tan(d_f) - tan(d_r))/L, simulated here
with RK4 and the control law evaluated at every RK4 stage (continuous-time feedback, no
actuator), so the outer-loop error dynamics of 2.4 hold up to the integration error. The
closed-loop checks on the plant (vehicle_sim) run the seed-001 double lane change.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import math
import subprocess
import sys
from types import SimpleNamespace

from ftc_common.paths import dlc_reference, make_path
from ftc_controller.front_nominal import (
    course_angle, flat_heading, flat_virtual_input, FrontNominalController, FrontNominalParams,
    steer_for_lateral_acceleration)
import numpy as np
import pytest
import scipy.linalg

L = 1.77            # [m] seed 000 Table 1 wheelbase (lf + lr)
V = 16.666667       # [m/s] 60 km/h (seed 001, 2.8)
DT = 1e-3           # [s] RK4 step of the kinematic model
BARE = FrontNominalParams(k0=4.0, k1=4.0, yaw_rate_gain=0.0)  # 2.7 as proposed


def kinematic(state: np.ndarray, d_f: float, d_r: float = 0.0, v: float = V) -> np.ndarray:
    """Eq 4 rows 1-3 (ISO angles): d/dt [X, Y, psi]."""
    return np.array([v * math.cos(state[2]), v * math.sin(state[2]),
                     v * (math.tan(d_f) - math.tan(d_r)) / L])


def rk4(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dt: float) -> np.ndarray:
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def closed_loop(ctrl: FrontNominalController, x0: np.ndarray, duration: float,
                reference: Callable[[np.ndarray], object], v: float = V) -> np.ndarray:
    """Kinematic model under the bare law (k_r = 0); rows [t, X, Y, psi, e1, e1_dot]."""
    assert ctrl.params.yaw_rate_gain == 0.0

    def steer(s: np.ndarray) -> tuple[float, float, float]:
        out = ctrl.step(s[0], s[1], s[2], v, 0.0, 0.0, reference(s))
        assert not out.held and not out.saturated
        return out.front_steer, out.e1, out.e1_dot

    n = int(round(duration / DT))
    rows = np.zeros((n + 1, 6))
    x = np.asarray(x0, dtype=float)
    for k in range(n + 1):
        d, e1, e1_dot = steer(x)
        rows[k] = [k * DT, *x, e1, e1_dot]
        x = rk4(lambda s: kinematic(s, steer(s)[0], v=v), x, DT)
    return rows


def analytic_error(k0: float, k1: float, e0: float, e0_dot: float, t: np.ndarray) -> np.ndarray:
    """e1(t) of e1_ddot + K1*e1_dot + K0*e1 = 0 (2.4 closed loop)."""
    a = np.array([[0.0, 1.0], [-k0, -k1]])
    return np.array([(scipy.linalg.expm(a * ti) @ [e0, e0_dot])[0] for ti in t])


# --- flatness relations (docs/equations.md 2.3) ---------------------------------------------------


def test_flatness_recovers_heading_and_virtual_input_from_y_and_its_derivatives() -> None:
    # Known inputs, front and rear (eq 14 has both); Y, Y_dot, Y_ddot from the trajectory.
    def inputs(t: float) -> tuple[float, float]:
        return 0.04 * math.sin(1.3 * t), 0.01 * math.sin(0.7 * t + 0.3)

    n = 4000
    x = np.array([0.0, 0.0, 0.05])
    rows = []
    for k in range(n):
        t = k * DT
        d_f, d_r = inputs(t)
        rows.append([t, x[1], x[2], math.tan(d_f) - math.tan(d_r)])
        x = rk4(lambda s, t=t: kinematic(s, *inputs(t + 0.5 * DT)), x, DT)
    t, y, psi, u_virt = np.array(rows).T
    y_dot = np.gradient(y, DT, edge_order=2)
    y_ddot = np.gradient(y_dot, DT, edge_order=2)
    inner = slice(10, n - 10)
    np.testing.assert_allclose(flat_heading(y_dot, V)[inner], psi[inner], atol=1e-6)   # eq 11
    np.testing.assert_allclose(flat_virtual_input(y_dot, y_ddot, V, L)[inner],          # eq 17
                               u_virt[inner], atol=2e-5)
    # Y_ddot = V^2*cos(psi)*u_virt/L (eq 15) and the closed form of eq 16/17
    np.testing.assert_allclose(y_ddot[inner], (V**2 * np.cos(psi) * u_virt / L)[inner],
                               atol=1e-3)
    np.testing.assert_allclose(V**2 * np.cos(np.arcsin(y_dot / V)),
                               V * np.sqrt(V**2 - y_dot**2), rtol=1e-12)


def test_steer_for_lateral_acceleration_inverts_eq_15() -> None:
    for psi in (0.0, 0.3, -0.5, 2.8):
        for v_y in (-3.0, 0.5, 6.0):
            x_dot = V * math.cos(psi)
            d = steer_for_lateral_acceleration(v_y, V, x_dot, L)
            assert V**2 * math.cos(psi) * math.tan(d) / L == pytest.approx(v_y, rel=1e-12)


# --- outer-loop error dynamics on the kinematic model (2.4) -------------------------------------


@pytest.mark.parametrize('k0, k1', [(4.0, 4.0), (16.0, 8.0), (9.0, 2.0)])
def test_spatial_exact_form_gives_second_order_error_dynamics_on_the_dlc(k0: float,
                                                                       k1: float) -> None:
    ctrl = FrontNominalController(replace(BARE, k0=k0, k1=k1, spatial_form='exact'), L)
    x0 = np.array([20.0, float(dlc_reference(20.0)[0]) - 0.5, 0.08])
    rows = closed_loop(ctrl, x0, 4.0, lambda s: dlc_reference)
    t, e1, e1_dot = rows[:, 0], rows[:, 4], rows[:, 5]
    expected = analytic_error(k0, k1, e1[0], e1_dot[0], t)
    np.testing.assert_allclose(e1, expected, atol=1e-6)
    # Lyapunov function of eq 19 never increases (eq 23: V1_dot = -K1*e1_dot^2 <= 0)
    v1 = 0.5 * k0 * e1**2 + 0.5 * e1_dot**2
    assert np.all(np.diff(v1) <= 1e-9)


def test_spatial_approx_form_is_exact_for_a_constant_reference_and_close_on_the_dlc() -> None:
    ctrl = FrontNominalController(BARE, L)
    x0 = np.array([0.0, -0.5, 0.05])
    rows = closed_loop(ctrl, x0, 3.0, lambda s: (lambda x: (1.0, 0.0, 0.0)))
    np.testing.assert_allclose(rows[:, 4], analytic_error(4.0, 4.0, rows[0, 4], rows[0, 5],
                                                          rows[:, 0]), atol=1e-6)
    # On the DLC, approx (2.4 default) neglects Yp'*X_ddot: small, nonzero tracking error.
    rows = closed_loop(ctrl, np.array([0.0, 0.0, 0.0]), 7.0, lambda s: dlc_reference)
    worst = np.max(np.abs(rows[:, 4]))
    assert 1e-3 < worst < 0.05


def test_frenet_form_gives_second_order_error_dynamics_on_a_circle() -> None:
    path = make_path('circle', {'radius_m': 40.0, 'direction': 'left', 'turns': 1.0})
    k0, k1 = 16.0, 8.0
    ctrl = FrontNominalController(replace(BARE, k0=k0, k1=k1), L)
    # start 0.6 m right of the circle with a heading error of -0.05 rad
    x0 = np.array([0.0, -0.6, -0.05])
    rows = closed_loop(ctrl, x0, 3.0, lambda s: path.project(s[0], s[1], s[2]))
    t, e1, e1_dot = rows[:, 0], rows[:, 4], rows[:, 5]
    assert e1[0] == pytest.approx(0.6, abs=1e-9)  # e1 = -e: the path is left of the car
    np.testing.assert_allclose(e1, analytic_error(k0, k1, e1[0], e1_dot[0], t), atol=1e-6)


def test_frenet_and_spatial_forms_agree_on_a_straight_path() -> None:
    path = make_path('straight', {'length_m': 300.0})
    ctrl_a, ctrl_b = FrontNominalController(), FrontNominalController()
    for x, y, h, vy in ((10.0, 0.4, 0.1, 0.3), (50.0, -1.0, -0.2, -0.2), (5.0, 0.0, 0.0, 0.0)):
        a = ctrl_a.step(x, y, h, V, vy, 0.1, path.project(x, y, h))
        b = ctrl_b.step(x, y, h, V, vy, 0.1, lambda X: (0.0, 0.0, 0.0))
        assert a.front_steer == pytest.approx(b.front_steer, abs=1e-12)
        assert (a.e1, a.e1_dot, a.v_y) == pytest.approx((b.e1, b.e1_dot, b.v_y), abs=1e-12)


def test_curvature_feedforward_is_the_kinematic_steer_on_the_path() -> None:
    path = make_path('circle', {'radius_m': 50.0, 'direction': 'right'})
    pose = path.pose_at(30.0)
    out = FrontNominalController(replace(BARE, k0=4.0)).step(
        pose.x, pose.y, pose.heading, V, 0.0, 0.0, path.project(pose.x, pose.y, pose.heading))
    assert out.e1 == pytest.approx(0.0, abs=1e-9)
    assert out.front_steer == pytest.approx(math.atan(-L / 50.0), abs=1e-9)


# --- eq 26: atan2 quadrant fix --------------------------------------------------------------


def test_course_angle_forms() -> None:
    assert course_angle(-1.0, 0.1) == pytest.approx(math.pi - math.atan(0.1))
    assert course_angle(-1.0, 0.1, 'arctan') == pytest.approx(-math.atan(0.1))
    assert course_angle(0.0, 2.0, 'arctan') == pytest.approx(0.5 * math.pi)
    with pytest.raises(ValueError):
        course_angle(1.0, 0.0, 'atan')


def test_atan2_fix_steers_correctly_when_driving_towards_minus_x() -> None:
    def ref(x):   # Y_ref = 1 m, the car at Y = 0 drives towards -X
        return (1.0, 0.0, 0.0)
    # Reaching +Y while heading along -X is a right (clockwise) turn: negative steer.
    fixed = FrontNominalController(BARE).step(0.0, 0.0, math.pi, V, 0.0, 0.0, ref)
    literal = FrontNominalController(replace(BARE, heading_form='arctan')).step(
        0.0, 0.0, math.pi, V, 0.0, 0.0, ref)
    assert fixed.front_steer < 0.0 < literal.front_steer
    assert literal.front_steer == pytest.approx(-fixed.front_steer)
    # closed loop: the fix converges, the printed arctan form diverges
    x0 = np.array([0.0, 0.0, math.pi])
    good = closed_loop(FrontNominalController(BARE), x0, 4.0, lambda s: ref)
    assert abs(good[-1, 4]) < 0.01
    bad_ctrl = FrontNominalController(replace(BARE, heading_form='arctan', steer_limit=1.2))
    y, x = [], x0.copy()
    for _ in range(1500):
        out = bad_ctrl.step(x[0], x[1], x[2], V, 0.0, 0.0, ref)
        x = rk4(lambda s, steer=out.front_steer: kinematic(s, steer), x, DT)
        y.append(x[1])
    assert min(y) < -0.5  # moves away from Y_ref = 1


def test_singular_denominator_is_floored() -> None:
    # heading +pi/2: X_dot = 0, eq 27's singularity (2.5, Remark 1)
    out = FrontNominalController(BARE).step(0.0, 0.0, 0.5 * math.pi, V, 0.0, 0.0,
                                            lambda x: (1.0, 0.0, 0.0))
    assert out.singular and math.isfinite(out.front_steer)


# --- model-matching yaw-rate loop ---------------------------------------------------------------


def test_yaw_rate_loop_is_silent_on_the_kinematic_model_and_steers_towards_the_model() -> None:
    p = FrontNominalParams()
    bare = FrontNominalController(replace(p, yaw_rate_gain=0.0)).step(
        10.0, -0.3, 0.02, V, 0.0, 0.0, dlc_reference)
    d_des = bare.front_steer
    r_model = V * math.tan(d_des) / L  # what eq 4 row 3 gives for d_des
    ctrl = FrontNominalController(p)
    assert ctrl.step(10.0, -0.3, 0.02, V, 0.0, r_model, dlc_reference).front_steer \
        == pytest.approx(d_des, abs=1e-12)
    slow = ctrl.step(10.0, -0.3, 0.02, V, 0.0, r_model - 0.1, dlc_reference).front_steer
    assert slow == pytest.approx(d_des + p.yaw_rate_gain * 0.1, abs=1e-12)


# --- output handling ----------------------------------------------------------------------------


def test_non_finite_inputs_hold_the_previous_output() -> None:
    ctrl = FrontNominalController()
    first = ctrl.step(0.0, 0.0, math.nan, V, 0.0, 0.0, dlc_reference)
    assert first.held and first.front_steer == 0.0 and ctrl.invalid_inputs == 1
    good = ctrl.step(30.0, 1.0, 0.1, V, 0.0, 0.0, dlc_reference)
    held = ctrl.step(30.0, 1.0, 0.1, V, 0.0, 0.0, lambda x: (math.inf, 0.0, 0.0))
    assert held.held and held.front_steer == good.front_steer and ctrl.invalid_inputs == 2
    path = make_path('straight')
    proj = replace(path.project(1.0, 0.0), curvature=math.nan)
    assert ctrl.step(1.0, 0.0, 0.0, V, 0.0, 0.0, proj).held


def test_steering_is_clipped() -> None:
    out = FrontNominalController().step(0.0, -20.0, 0.0, V, 0.0, 0.0, lambda x: (0.0, 0.0, 0.0))
    assert out.saturated and out.front_steer == pytest.approx(0.5)


def test_command_filter_and_torque_form_track_the_angle() -> None:
    """2.7 torque form on the steering axle J_f*d_ddot = U_f - B_f*d_dot (eq 4 row 6, M_Tf = 0)."""
    p = FrontNominalParams()
    ctrl = FrontNominalController(p, L, period=0.01)
    no_meas = ctrl.step(0.0, 0.0, 0.0, V, 0.0, 0.0, lambda x: (0.1, 0.0, 0.0))
    assert math.isnan(no_meas.front_steer_torque) and no_meas.front_steer_rate == 0.0
    ctrl.reset()
    def ref(x):
        return (0.2, 0.0, 0.0)
    d, d_dot, rates, angles = 0.0, 0.0, [], []
    for _ in range(150):
        out = ctrl.step(0.0, 0.0, 0.0, V, 0.0, 0.0, ref, front_steer_angle=d,
                        front_steer_rate=d_dot)
        assert math.isfinite(out.front_steer_torque)
        rates.append(out.front_steer_rate)
        for _ in range(10):  # 1 ms Euler substeps, torque held (ZOH)
            d_ddot = (out.front_steer_torque - p.B_f * d_dot) / p.J_f
            d, d_dot = d + 1e-3 * d_dot, d_dot + 1e-3 * d_ddot
        angles.append(d)
    # constant pose: the command is constant, the first sample starts the filter on it
    assert rates[0] == 0.0 and max(abs(r) for r in rates) < 1e-12
    assert d == pytest.approx(out.front_steer, abs=1e-4)


def test_command_filter_rate_follows_a_step() -> None:
    ctrl = FrontNominalController(FrontNominalParams(), L, period=0.01)
    ctrl.step(0.0, 0.0, 0.0, V, 0.0, 0.0, lambda x: (0.0, 0.0, 0.0))
    outs = [ctrl.step(0.0, 0.0, 0.0, V, 0.0, 0.0, lambda x: (0.1, 0.0, 0.0)) for _ in range(60)]
    rates = np.array([o.front_steer_rate for o in outs])
    assert np.all(rates >= 0.0) and rates.max() > 0.0
    # integral of the filtered rate = filtered value, which reaches the command
    assert np.sum(rates[:-1]) * 0.01 == pytest.approx(outs[-1].front_steer, rel=0.02)


def test_params_validation_and_from_vehicle() -> None:
    with pytest.raises(ValueError):
        FrontNominalParams(k0=0.0)
    with pytest.raises(ValueError):
        FrontNominalParams(yaw_rate_gain=-0.1)
    with pytest.raises(ValueError):
        FrontNominalParams(heading_form='atan')
    with pytest.raises(ValueError):
        FrontNominalParams(spatial_form='exactly')
    with pytest.raises(ValueError):
        FrontNominalController(wheelbase=0.0)
    p = FrontNominalParams.from_vehicle(SimpleNamespace(J_f=2.0, B_f=10.0,
                                                        steer_torque_max=300.0), k0=9.0)
    assert (p.J_f, p.B_f, p.torque_limit, p.k0) == (2.0, 10.0, 300.0, 9.0)


def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, ftc_controller.front_nominal; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True)


# --- closed loop on the plant (vehicle_sim), docs/equations.md 2.8 ---------------------------------


def plant_run(scenario: str, params: FrontNominalParams) -> tuple[np.ndarray, np.ndarray]:
    """Front nominal controller only, rear angle 0, speed law of baseline.py; (t, e_true)."""
    pytest.importorskip('vehicle_sim')
    from ftc_controller.baseline import BaselineController, BaselineParams
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation

    sim = Simulation(load_scenario(scenario))
    ctrl = FrontNominalController(FrontNominalParams.from_vehicle(sim.vehicle, **{
        f: getattr(params, f) for f in ('k0', 'k1', 'yaw_rate_gain')}),
        sim.vehicle.wheelbase, sim.period)
    speed = BaselineController(BaselineParams.from_vehicle(sim.vehicle))
    t, e = np.zeros(sim.n_steps), np.zeros(sim.n_steps)
    for k in range(sim.n_steps):
        o = sim.outputs()
        m, truth, sensed = o.measurement, o.truth, o.sensed
        # vx, vy: ground velocity in the body frame (GNSS velocity), eqs 25-26
        c = ctrl.step(m.x, m.y, m.heading, truth.vx, truth.vy, m.yaw_rate, dlc_reference)
        b = speed.step(sensed.lateral_offset, sensed.heading_error, sensed.curvature, m.speed,
                       m.yaw_rate, o.reference_speed)
        t[k], e[k] = o.t, o.true.lateral_offset
        sim.step(PlantInputs(front_steer=c.front_steer, wheel_torque=b.wheel_torque))
    return t, e


ROAD_EXIT = 0.5 * (3.5 - 1.7)  # [m] (W_lane - W_veh)/2, docs/equations.md 2.2


def test_plant_fault_free_double_lane_change_stays_in_lane() -> None:
    _, e = plant_run('haddad2014_double_lane_change_nofault', FrontNominalParams())
    assert np.max(np.abs(e)) < 0.25  # measured 0.200 m; detection threshold 0.5 m


def test_plant_faulty_double_lane_change_front_only() -> None:
    # The feedback doubles its command and compensates the 0.5 efficiency drop: no road exit
    # (the paper's front-only car leaves the road at 4.58 s). Measured max |e| 0.329 m.
    t, e = plant_run('haddad2014_double_lane_change', FrontNominalParams())
    assert np.max(np.abs(e)) < ROAD_EXIT


def test_plant_bare_law_leaves_the_lane_even_without_fault() -> None:
    # Why the yaw-rate loop exists: 2.7 with K0 = K1 = 4 and k_r = 0 (module docstring).
    t, e = plant_run('haddad2014_double_lane_change_nofault', BARE)
    exit_time = t[np.flatnonzero(np.abs(e) > ROAD_EXIT)[0]]
    assert exit_time == pytest.approx(3.15, abs=0.05)
