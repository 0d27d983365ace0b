"""
Tests of the active rear-steer FTC of seed 001 (ftc_controller.rear_steer), no ROS.

Equation numbers: docs/equations.md section 2 (2.1-2.6), 4.2. Models used here:

* the design model: kinematic 4WS model (eq 4 rows X, Y, psi; eq 6) with V_G constant,
  integrated with RK4, and the torque-driven rear axle of eq 39, J_r*d_r_ddot = U_r -
  B_r*d_r_dot (M_Tr = 0); on it the algebra of 2.3-2.6 is exact, so the flatness,
  error-dynamics and Lyapunov checks have tight tolerances;
* the numba 4WS4WD plant of vehicle_sim (brush tyres, load transfer, servo lags) in the
  ``haddad2014_double_lane_change`` scenario for the closed-loop checks. The nominal front
  controller there is a TEST STAND-IN (2.7 + a yaw-rate model-matching term, like
  ftc_controller.front_nominal; gain kf), the alarm a fixed-time stand-in at 3.9 s (the
  fault monitor is someone else's), wheel torques from ftc_controller.baseline.

Closed-loop figures measured while writing these tests (10 ms period, 1 ms plant, ideal
sensors, vx/vy from the plant truth; "exit" = |lateral offset| > 0.9 m; rate RMS over
t >= alarm [rad/s]; alarm stand-in at 3.9 s unless noted):

=====================================  ========  =========  ========  ========  =========
front / rear-steer configuration       exit [s]  max|e| m   max|d_r|  rate RMS  max|rate|
=====================================  ========  =========  ========  ========  =========
kf = 0.5, no rear steering             none      0.676      0         -         -
kf = 0.5, rear default (torque)        none      0.546      0.056     0.059     0.27
kf = 0.5, rear actuation='angle'       none      0.543      0.048     0.050     0.26
kf = 0.5, rear 'approx' reference      none      0.573      0.079     0.081     0.31
kf = 0.5, rear yaw_rate_gain = 0       5.02      1.17       0.098     0.116     0.29
kf = 0.5, rear_law = 'paper' (43)      5.43      27 (spin)  0.1745    0.79      13.8
kf = 0.5, rear default, alarm 4.3 s    none      0.693      0.075     0.080     0.50
kf = 0.15, no rear steering            4.72      1.27       0         -         -
kf = 0.15, rear default (torque)       none      0.692      0.1745    0.184     1.0
kf = 0.15, rear actuation='angle'      none      0.694      0.174     0.184     0.50
kf = 0.15, rear rate_limit 'always'    7.12      23 (spin)  0.1745    0.75      13.8
kf = 0.15, rear default, alarm 4.0 s   5.62      19 (spin)  0.1745    0.61      6.5
front_nominal (defaults), no rear      none      0.330      0         -         -
front_nominal, rear default            none      0.222      0.065     0.068     0.45
front_nominal, rear yaw_rate_gain = 0  none      0.441      0.124     0.065     0.25
=====================================  ========  =========  ========  ========  =========

kf = 0.15 reproduces the paper's "road exit without FTC" (4.72 s here, 4.58 s in the paper);
with it the rescue is marginal (rear at its 10 deg travel, rear tyres at the friction limit)
and needs the early 3.9 s alarm. Torque steps after activation <= 9 N m (default runs).
"""
from __future__ import annotations

import math
import subprocess
import sys
from typing import Any, Callable, Optional

from ftc_common.paths import dlc_reference, make_path, Path
from ftc_common.vehicle import load_vehicle_params
from ftc_controller.rear_steer import (
    CommandFilter, corrected_backstepping, DirtyDerivative, flat_heading, flat_virtual_input,
    frame_state, FrameSelector, FunctionGraph, outer_loop, paper_backstepping, PathGraph,
    phi12, RearSteerController, RearSteerOutput, RearSteerParams)
import numpy as np
import pytest
import scipy.linalg

VEH = load_vehicle_params('chen2019')
L = VEH.lf + VEH.lr          # [m] 1.77
J_R, B_R = VEH.J_r, VEH.B_r  # [kg m^2], [N m s/rad]
P = RearSteerParams()
DT = 0.01                    # [s] control period of the node graph


# --- design-model helpers -----------------------------------------------------------------

def rk4(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray,
        h: float) -> np.ndarray:
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def kinematic(speed: float, d_f: float, d_r: float, psi: float) -> np.ndarray:
    """Eq 4 rows 1-3 (ISO): X_dot, Y_dot, psi_dot."""
    return np.array([speed * math.cos(psi), speed * math.sin(psi),
                     speed * (math.tan(d_f) - math.tan(d_r)) / L])


def kinematic_with_axle(speed: float, d_f: float, torque: float,
                        s: np.ndarray) -> np.ndarray:
    """State (X, Y, psi, d_r, d_r_dot): eq 4 + eq 39 (M_Tr = 0)."""
    x_dot, y_dot, psi_dot = kinematic(speed, d_f, s[3], s[2])
    return np.array([x_dot, y_dot, psi_dot, s[4], (torque - B_R * s[4]) / J_R])


def critically_damped(e0: float, e0_dot: float, t: np.ndarray) -> np.ndarray:
    """Solution of e_ddot + 4 e_dot + 4 e = 0 (K0 = K1 = 4: double root -2)."""
    return (e0 + (e0_dot + 2.0 * e0) * t) * np.exp(-2.0 * t)


def straight_path(heading: float, length: float = 400.0) -> Path:
    """A line from the origin at ``heading`` (for frame checks off the x axis)."""
    s = np.linspace(0.0, length, 41)
    return Path(s, s * math.cos(heading), s * math.sin(heading), np.full(s.size, heading),
                np.zeros(s.size))


def simulate_axle(controller: RearSteerController, reference: Any, s0: np.ndarray,
                  speed: float, duration: float, d_f: Callable[[float], float],
                  substeps: int = 10, activate_at: Optional[float] = 0.0
                  ) -> tuple[list[RearSteerOutput], np.ndarray]:
    """
    Design model (eq 4 + eq 39) under the controller, U_r held over each period (ZOH).

    Idle outputs (angle mode) hold the rear axle at 0 rad and angle commands are applied
    exactly (servo modelled as ideal). No yaw rate is passed: on this model the
    model-matching term is zero at d_r = d_r_des anyway (module docstring of rear_steer).
    Returns the outputs and the states at the sample times.
    """
    s = s0.astype(float).copy()
    period = controller.period
    outs, states = [], []
    t = 0.0
    for _ in range(int(round(duration / period))):
        if activate_at is not None and t >= activate_at - 1e-12 and not controller.active:
            controller.activate(t, s[3], s[4])
        front = d_f(t)
        out = controller.step(t, s[0], s[1], s[2], speed, 0.0, front, s[3], s[4], reference)
        outs.append(out)
        states.append(s.copy())
        if out.mode == 'angle' and not out.active:
            s[3], s[4] = 0.0, 0.0
        if out.mode == 'torque':
            for _ in range(substeps):
                s = rk4(lambda _t, x, front=front, u=out.actuator_torque: kinematic_with_axle(speed, front, u, x),
                        t, s, period / substeps)
        else:
            s[3], s[4] = out.reference_angle, 0.0
            for _ in range(substeps):
                s = rk4(lambda _t, x, front=front: np.append(kinematic(speed, front, x[3], x[2]), [0, 0]),
                        t, s, period / substeps)
        t += period
    return outs, np.array(states)


# --- purity ------------------------------------------------------------------------------

def test_module_does_not_import_rclpy() -> None:
    code = 'import sys, ftc_controller.rear_steer; assert "rclpy" not in sys.modules'
    assert subprocess.run([sys.executable, '-c', code], timeout=60).returncode == 0


# --- flatness (2.3) ----------------------------------------------------------------------

def test_flatness_map_recovers_heading_and_virtual_input() -> None:
    """Eqs 11 and 17 from Y samples ONLY (finite differences) on the kinematic model."""
    speed, h = 16.67, 1e-3

    def steer(t: float) -> tuple[float, float]:
        return 0.05 * math.sin(1.3 * t), -0.03 * math.sin(0.7 * t + 0.4)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        d_f, d_r = steer(t)
        return kinematic(speed, d_f, d_r, x[2])

    n = 4000
    xs = np.zeros((n, 3))
    xs[0] = [0.0, 0.0, 0.2]
    for k in range(n - 1):
        xs[k + 1] = rk4(f, k * h, xs[k], h)
    y = xs[:, 1]
    k = np.arange(1, n - 1)
    y_dot = (y[k + 1] - y[k - 1]) / (2.0 * h)
    y_ddot = (y[k + 1] - 2.0 * y[k] + y[k - 1]) / h**2
    psi = np.array([flat_heading(a, speed) for a in y_dot])
    u = np.array([flat_virtual_input(a, b, speed, L) for a, b in zip(y_dot, y_ddot)])
    u_true = np.array([math.tan(steer(kk * h)[0]) - math.tan(steer(kk * h)[1]) for kk in k])
    # Central differences: error h^2/6*|Y'''| ~ 1e-6 m/s on Y_dot (|Y'''| ~ 5 m/s^3) and
    # h^2/12*|Y''''| + roundoff (1e-15*|Y|/h^2 ~ 1e-8) on Y_ddot; so 1e-6 rad on psi and a
    # relative 1e-4 on u are 10x margins; a sign or factor error would be O(1).
    assert np.max(np.abs(psi - xs[k, 2])) < 1e-6
    assert np.max(np.abs(u - u_true)) < 1e-4 * np.max(np.abs(u_true))
    assert np.max(np.abs(xs[:, 2])) > 0.2  # the heading moved, the check is not trivial


# --- outer loop (2.4, 2.5) ------------------------------------------------------------------

def _outer_loop_run(reference: Any, frame: str, x0: np.ndarray, speed: float, exact: bool,
                    duration: float, d_f: Callable[[float], float]) -> tuple[np.ndarray, ...]:
    """Continuous-time outer loop on eq 4 (d_r = d_r_des applied exactly, no limits)."""
    h = 1e-3

    def law(t: float, x: np.ndarray) -> Any:
        xd, yd = speed * math.cos(x[2]), speed * math.sin(x[2])
        fs = frame_state(frame, x[0], x[1], xd, yd)
        return outer_loop(fs, reference.graph(frame, x[0], x[1]), d_f(t), speed, L, P.K0,
                          P.K1, exact)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return kinematic(speed, d_f(t), law(t, x).rear_angle, x[2])

    n = int(round(duration / h))
    t = np.arange(n + 1) * h
    x = x0.astype(float).copy()
    e1, e1_dot, d_r = [], [], []
    for k in range(n + 1):
        o = law(t[k], x)
        e1.append(o.e1)
        e1_dot.append(o.e1_dot)
        d_r.append(o.rear_angle)
        if k < n:
            x = rk4(f, t[k], x, h)
    return t, np.array(e1), np.array(e1_dot), np.array(d_r)


def test_outer_loop_error_dynamics_on_the_dlc_with_arbitrary_front_angle() -> None:
    """e1_ddot + K1*e1_dot + K0*e1 = 0 (2.4) with the spatial reference and any d_f."""
    ref = FunctionGraph(dlc_reference)
    speed = 16.67
    x0 = np.array([40.0, dlc_reference(40.0)[0] - 0.6, 0.15])  # 0.6 m right, mid lane change

    def d_f(t: float) -> float:        # "faulty" front: arbitrary, measured
        return 0.04 * math.sin(3.0 * t) + 0.02

    t, e1, e1_dot, d_r = _outer_loop_run(ref, 'XY', x0, speed, True, 3.0, d_f)
    expected = critically_damped(e1[0], e1_dot[0], t)
    # RK4 at 1 ms on a smooth closed loop: global error ~1e-10 m; 1e-7 m leaves margin for
    # the DLC's 1/m-scale curvature terms. The 'approx' form of 2.4 must miss by far more.
    assert np.max(np.abs(e1 - expected)) < 1e-7
    assert abs(e1[0]) > 0.5 and np.ptp(d_r) > 0.05   # a real transient, rear compensating d_f
    _, e1_a, e1_dot_a, _ = _outer_loop_run(ref, 'XY', x0, speed, False, 3.0, d_f)
    assert np.max(np.abs(e1_a - critically_damped(e1_a[0], e1_dot_a[0], t))) > 1e-3


def test_outer_loop_error_dynamics_in_the_swapped_frame() -> None:
    """Frame 'YX' (eq 29', T of eq 28) near a course of 90 deg on a circle: X is controlled."""
    path = make_path('circle', {'radius_m': 40.0})
    ref = PathGraph(path)
    px, py, th = path.pose_at(40.0 * math.radians(90.0))
    offset = 0.5                                      # left of the path, heading 3 deg off
    x0 = np.array([px - offset * math.sin(th), py + offset * math.cos(th), th + 0.05])
    t, e1, e1_dot, d_r = _outer_loop_run(ref, 'YX', x0, 10.0, True, 2.0,
                                         lambda t: 0.03 * math.cos(2.0 * t))
    assert np.max(np.abs(e1 - critically_damped(e1[0], e1_dot[0], t))) < 1e-7
    assert abs(e1[0]) > 0.4       # e1 = X_ref(Y) - X, about the offset at a 90 deg tangent


def test_outer_loop_signs() -> None:
    """Check list (section 5): e1 > 0 (path to the left) -> Y_ddot > 0: less rear angle."""
    fs = frame_state('XY', 10.0, -0.5, 16.0, 0.0)
    on = outer_loop(frame_state('XY', 10.0, 0.0, 16.0, 0.0), (0.0, 0.0, 0.0), 0.02, 16.0, L,
                    4.0, 4.0)
    right = outer_loop(fs, (0.0, 0.0, 0.0), 0.02, 16.0, L, 4.0, 4.0)
    assert on.rear_angle == pytest.approx(0.02, abs=1e-15)   # on the path: d_r = d_f
    assert right.e1 == pytest.approx(0.5) and right.v > 0.0 and right.yaw_rate > 0.0
    assert right.rear_angle < on.rear_angle                   # ISO: negative d_r turns left
    # eq 27 with D = X_dot (approx form, straight path): arctan(tan d_f - L*v_Y/(V*X_dot)).
    assert right.rear_angle == pytest.approx(math.atan(math.tan(0.02) - L * 2.0 / 16.0**2))
    # The swapped frame reverses the yaw sign (eq 29'): X short of X_ref and moving +Y.
    yx = outer_loop(frame_state('YX', -0.5, 10.0, 0.0, 16.0), (0.0, 0.0, 0.0), 0.02, 16.0,
                    L, 4.0, 4.0)
    assert yx.yaw_rate < 0.0
    assert yx.rear_angle == pytest.approx(math.atan(math.tan(0.02) + L * 2.0 / 16.0**2))


def test_phi12_matches_eq36_and_its_limit() -> None:
    v, psi, d_r, ref = 16.0, 0.2, 0.05, 0.03
    d = v * math.cos(psi)
    expected = -(v**2 / L) * math.cos(psi) * (math.tan(d_r) - math.tan(ref)) / (d_r - ref)
    assert phi12(1.0, v, d, L, d_r, ref) == pytest.approx(expected, rel=1e-12)
    assert phi12(1.0, v, d, L, ref + 1e-9, ref) == pytest.approx(
        -(v**2 / L) * math.cos(psi) / math.cos(ref)**2, rel=1e-7)
    assert phi12(-1.0, v, d, L, d_r, ref) == pytest.approx(-expected, rel=1e-12)


# --- frame swap (2.5) ---------------------------------------------------------------------

def test_frame_selector_hysteresis() -> None:
    sel = FrameSelector(math.radians(5.0))
    assert sel.update(math.radians(44.0)) == 'XY'
    assert sel.update(math.radians(49.0)) == 'XY'          # inside the band: keep
    assert sel.update(math.radians(50.5)) == 'YX'          # |sin| > sin(50 deg)
    assert sel.update(math.radians(41.0)) == 'YX'          # back inside the band: keep
    assert sel.update(math.radians(39.5)) == 'XY'          # |cos| > sin(50 deg)
    assert sel.update(math.radians(180.0)) == 'XY'         # C4 (driving towards -X)
    assert sel.update(math.radians(-95.0)) == 'YX'
    sel.reset()
    assert sel.update(math.radians(60.0)) == 'YX'          # first call: no hysteresis
    assert sel.update(math.radians(60.0), allow_swap=False) == 'XY'


@pytest.mark.parametrize('heading_deg', [40.0, 50.0, 135.0, -60.0])
def test_frames_agree_on_a_straight_path(heading_deg: float) -> None:
    """Exact form: the same d_r_des in both frames anywhere off a straight path (2.5)."""
    heading = math.radians(heading_deg)
    path = straight_path(heading)
    for offset, psi_e in ((0.7, 0.08), (-1.2, -0.05), (0.0, 0.0)):
        s = 100.0
        x = s * math.cos(heading) - offset * math.sin(heading)
        y = s * math.sin(heading) + offset * math.cos(heading)
        xd, yd = 12.0 * math.cos(heading + psi_e), 12.0 * math.sin(heading + psi_e)
        values = [outer_loop(frame_state(fr, x, y, xd, yd), PathGraph(path).graph(fr, x, y),
                             0.03, 12.0, L, 4.0, 4.0).rear_angle for fr in ('XY', 'YX')]
        assert values[0] == pytest.approx(values[1], abs=1e-9)


def test_frames_agree_on_a_circle_only_on_the_path_and_approx_does_not() -> None:
    path = make_path('circle', {'radius_m': 40.0})
    for theta_deg in (42.0, 48.0):
        px, py, th = path.pose_at(40.0 * math.radians(theta_deg))
        xd, yd = 10.0 * math.cos(th), 10.0 * math.sin(th)
        laws = {}
        for exact in (True, False):
            laws[exact] = [outer_loop(frame_state(fr, px, py, xd, yd),
                                      PathGraph(path).graph(fr, px, py), 0.03, 10.0, L, 4.0,
                                      4.0, exact).rear_angle for fr in ('XY', 'YX')]
        assert laws[True][0] == pytest.approx(laws[True][1], abs=1e-9)
        # exact feed-forward: rho*V, i.e. d_r = atan(tan d_f - L/R) on the path
        assert laws[True][0] == pytest.approx(math.atan(math.tan(0.03) - L / 40.0), abs=1e-9)
        # approx: rho*V/cos^2(theta) in XY, rho*V/sin^2(theta) in YX: > 0.01 rad apart
        assert abs(laws[False][0] - laws[False][1]) > 0.01


def test_frame_swap_full_lap_on_a_circle_is_continuous() -> None:
    """Torque mode on eq 4 + eq 39 at 10 ms: four swaps per lap, continuous commands."""
    path = make_path('circle', {'radius_m': 40.0, 'turns': 2.0})
    px, py, th = path.pose_at(40.0 * math.radians(41.0))   # start 9 deg before a swap
    s0 = np.array([px - 0.8 * math.sin(th), py + 0.8 * math.cos(th), th + 0.05, 0.0, 0.0])
    speed = 10.0
    ctrl = RearSteerController(P, VEH, DT)
    lap = 2.0 * math.pi * 40.0 / speed + 0.5
    graph = PathGraph(path, s_hint=40.0 * math.radians(41.0))   # first turn of two
    outs, states = simulate_axle(ctrl, graph, s0, speed, lap,
                                 lambda t: 0.5 * math.atan(L / 40.0))
    frames = [o.frame for o in outs]
    swaps = [k for k in range(1, len(frames)) if frames[k] != frames[k - 1]]
    assert len(swaps) == 4                                  # 50, 140, 230, 320 deg (+-)
    # The frame follows the PATH heading at the foot point (2.5 rule on theta, rear_steer
    # docstring): each swap is at the first sample past 45 +- 5 deg of tangent, i.e. within
    # one period of tangent turn (V*DT/R = 0.143 deg on the path, 2 % more 0.8 m inside) of
    # it, although the car starts 0.8 m off the path and converges with a heading error of
    # 4.4 deg at the first swap (the course rule swapped there at 53.7 deg of tangent).
    s_start = 40.0 * math.radians(41.0)
    tangents = [math.degrees(path.project(states[k, 0], states[k, 1],
                                          s_hint=s_start + speed * k * DT).heading) % 360.0
                for k in swaps]
    for tangent, nominal in zip(tangents, (50.0, 140.0, 230.0, 320.0)):
        assert 0.0 <= tangent - nominal < 0.15             # hysteresis of 5 deg past 45
    torque = np.array([o.actuator_torque for o in outs])
    ref = np.array([o.reference_angle for o in outs])
    desired = np.array([o.desired_angle for o in outs])
    # The first swap happens 0.7 m off the path: the raw frame laws differ there (first
    # order in rho*offset); the bumpless transfer ramps the filter input, so the reference
    # rate stays below the ramp rate. The torque steps by J_r*K3*(change of the cross term
    # Phi12*e1_dot/K2 between the frames) ~ 40*0.015 = 7 N m there: < 2 % of its limit.
    first = swaps[0]
    assert abs(desired[first] - desired[first - 1]) > 5e-3
    for k in swaps:
        assert abs(ref[k] - ref[k - 1]) <= P.reference_rate_limit * DT
        assert abs(torque[k] - torque[k - 1]) < 10.0
    # elsewhere the largest step is where the activation ramp meets d_r_des: a kink of the
    # filter input (slope 0.5 -> -0.2 rad/s) steps r_ddot by wn_c^2*0.7*DT ~ 11 rad/s^2
    assert np.max(np.abs(np.diff(torque))) < 0.03 * VEH.steer_torque_max
    offsets = [path.project(s[0], s[1], s_hint=40.0 * math.radians(41.0) + speed * k * DT)
               .lateral_offset for k, s in enumerate(states)]
    assert max(abs(e) for e in offsets[int(4.0 / DT):]) < 0.01   # on the path all the lap
    assert max(abs(o.reference_angle) for o in outs) < VEH.rear_steer_max
    # Angle actuation (the command goes to the servo as is): the raw law jumps by more than
    # one ramp step at the first swap (1.2 m off the path), the command does not.
    s1 = np.array([px - 1.2 * math.sin(th), py + 1.2 * math.cos(th), th + 0.05, 0.0, 0.0])
    ctrl = RearSteerController(RearSteerParams(actuation='angle'), VEH, DT)
    outs, _ = simulate_axle(ctrl, PathGraph(path, s_hint=40.0 * math.radians(41.0)), s1,
                            speed, 3.0, lambda t: 0.5 * math.atan(L / 40.0))
    k = next(k for k in range(1, len(outs)) if outs[k].frame != outs[k - 1].frame)
    step = P.reference_rate_limit * DT
    assert abs(outs[k].desired_angle - outs[k - 1].desired_angle) > 1.2 * step
    assert abs(outs[k].reference_angle - outs[k - 1].reference_angle) <= step + 1e-12


# --- inner loop (2.6) ---------------------------------------------------------------------

def _random_inner_state(rng: np.random.Generator) -> dict[str, float]:
    return dict(e1=rng.normal(0, 0.5), e1_dot=rng.normal(0, 0.5), d_r=rng.normal(0, 0.05),
                d_r_dot=rng.normal(0, 0.3), ref=rng.normal(0, 0.05), ref_dot=rng.normal(0, 0.3),
                ref_ddot=rng.normal(0, 3.0), phi=-rng.uniform(50, 200),
                phi_dot=rng.normal(0, 100.0))


def test_corrected_backstepping_gives_the_negative_definite_va_dot() -> None:
    """Va_dot = -K1*e1_dot^2 - c1*K2*z1^2 - K3*K4*z2^2 on eqs 6, 39 (2.6 [fix])."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        s = _random_inner_state(rng)
        out = corrected_backstepping(s['e1'], s['e1_dot'], s['d_r'], s['d_r_dot'], s['ref'],
                                     s['ref_dot'], s['ref_ddot'], s['phi'], s['phi_dot'],
                                     J_R, B_R, 0.0, P.K0, P.K1, P.c1, P.K2, P.K3, P.K4)
        z1 = s['d_r'] - s['ref']
        e1_ddot = -P.K0 * s['e1'] - P.K1 * s['e1_dot'] - s['phi'] * z1          # eq 41
        d_r_ddot = (out.torque - B_R * s['d_r_dot']) / J_R                        # eq 39
        alpha_dot = (s['ref_ddot'] - P.c1 * (s['d_r_dot'] - s['ref_dot'])
                     + (s['phi_dot'] * s['e1_dot'] + s['phi'] * e1_ddot) / P.K2)  # 2.6 text
        va_dot = (P.K0 * s['e1'] * s['e1_dot'] + s['e1_dot'] * e1_ddot
                  + P.K2 * z1 * (s['d_r_dot'] - s['ref_dot'])
                  + P.K4 * out.z2 * (d_r_ddot - alpha_dot))
        claim = -P.K1 * s['e1_dot']**2 - P.c1 * P.K2 * z1**2 - P.K3 * P.K4 * out.z2**2
        assert va_dot == pytest.approx(claim, rel=1e-9, abs=1e-9)
        assert out.z1 == pytest.approx(z1)


def test_paper_law_43_is_selectable_and_its_claim_45_fails() -> None:
    rng = np.random.default_rng(2)
    residuals = []
    for _ in range(50):
        s = _random_inner_state(rng)
        out = paper_backstepping(s['e1'], s['e1_dot'], s['d_r'], s['d_r_dot'], s['ref'],
                                 s['ref_dot'], s['ref_ddot'], s['phi'], J_R, B_R, 0.0, P.K0,
                                 P.paper_K2, P.paper_K3)
        dd, dw = s['d_r'] - s['ref'], s['d_r_dot'] - s['ref_dot']
        expected = B_R * s['d_r_dot'] + J_R * (s['ref_ddot'] + s['phi'] * s['e1_dot']
                                               - P.paper_K2 * dd - P.paper_K3 * dw)  # (43)
        assert out.torque == pytest.approx(expected, rel=1e-12)
        e1_ddot = -P.K0 * s['e1'] - P.K1 * s['e1_dot'] - s['phi'] * dd
        d_r_ddot = (out.torque - B_R * s['d_r_dot']) / J_R
        v2_dot = (P.K0 * s['e1'] * s['e1_dot'] + s['e1_dot'] * e1_ddot + P.paper_K2 * dd * dw
                  + dw * (d_r_ddot - s['ref_ddot']))                                # (38)
        claim = -P.K1 * s['e1_dot']**2 - P.paper_K3 * dw**2                          # (45)
        residual = s['phi'] * s['e1_dot'] * (dw - dd)                                # 4.2-8
        assert v2_dot - claim == pytest.approx(residual, rel=1e-9, abs=1e-9)
        residuals.append(abs(residual))
    assert max(residuals) > 1.0          # (45) is off by O(1) m^2/s^3 in random states
    ctrl = RearSteerController(RearSteerParams(rear_law='paper'), VEH, DT)
    assert ctrl.params.rear_law == 'paper'
    with pytest.raises(ValueError):
        RearSteerParams(rear_law='literal')


def test_lyapunov_function_decreases_along_trajectories() -> None:
    """
    Va on eq 4 + eq 39 under the controller class (outer + corrected inner loop).

    Va is a Lyapunov function for EXACT d_r_des derivatives; the command filter supplies
    them with a lag 2*zeta/wn_c. To test the law and not the filter, wn_c = 400 rad/s
    (lag 5 ms) and a 0.2 ms step (wn_c*h = 0.08, so the held r_ddot matches the filter's
    trajectory); no rate limit, no limits. The remaining increase per step is the filter lag
    times Phi12*e1_dot: ~0.3 rad/s * 5 ms * 150 * 0.1 m/s * 0.2 ms ~ 5e-6 m^2/s^2; the bound
    1e-5*Va(0) per step is about that, while Va falls by > 99 %.
    """
    period = 2e-4
    params = RearSteerParams(filter_wn=400.0, phi_tau=0.002, reference_rate_limit=1e6,
                             torque_limit=1e9, angle_limit=1.0)
    ctrl = RearSteerController(params, VEH, period)
    speed = 16.67
    s0 = np.array([20.0, dlc_reference(20.0)[0] - 0.5, 0.05, 0.0, 0.0])
    first = ctrl.step(0.0, s0[0], s0[1], s0[2], speed, 0.0, 0.0, 0.0, 0.0, dlc_reference)
    s0[3] = first.desired_angle             # start on the reference: z1 = 0, z2 != 0
    ctrl.activate(0.0, s0[3], 0.0)
    outs, _ = simulate_axle(ctrl, dlc_reference, s0, speed, 3.0,
                            lambda t: 0.03 * math.sin(2.0 * t), substeps=1, activate_at=None)
    va = np.array([o.lyapunov for o in outs])
    assert all(o.active and o.mode == 'torque' for o in outs)
    assert np.max(np.diff(va)) < 1e-5 * va[0]
    assert va[-1] < 1e-2 * va[0]
    assert abs(outs[0].z2) > 0.05          # the inner-loop state starts off its manifold


def test_inner_loop_is_stable_at_the_10ms_period() -> None:
    """Sampled actuator loop (eq 39 + ZOH): discrete poles and a simulated reference step."""
    a = np.array([[0.0, 1.0], [0.0, -B_R / J_R]])
    b = np.array([[0.0], [1.0 / J_R]])
    m = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 3))]]) * DT)
    ad, bd = m[:2, :2], m[:2, 2:]
    # Linear part of the corrected law for a frozen reference: U = B_r*d_r_dot -
    # J_r*((K2/K4 + c1*K3)*d_r + (c1 + K3)*d_r_dot)  (Phi12*e1_dot terms frozen).
    kp = P.K2 / P.K4 + P.c1 * P.K3
    kd = P.c1 + P.K3
    k = np.array([[J_R * kp, J_R * kd - B_R]])
    poles = np.abs(np.linalg.eigvals(ad - bd @ k))
    assert np.max(poles) < 0.75                             # 0.71: -34 +- 19j rad/s
    # The class on eq 4 + 39, straight path, on the path, constant d_f = 0.05 rad: the rear
    # axle must settle at d_r_des = d_f (no yaw demand). While it moves there, the heading
    # drifts and the outer loop raises d_r_des to ~0.068 rad; the inner loop follows its
    # filtered reference within a few mrad (z1; the ramp and Phi12*e1_dot/(c1*K2) coupling).
    ctrl = RearSteerController(P, VEH, DT)
    path = make_path('straight')
    outs, states = simulate_axle(ctrl, path, np.zeros(5), 16.67, 3.0, lambda t: 0.05)
    d_r = states[:, 3]
    z1 = np.array([o.z1 for o in outs])
    assert np.max(np.abs(z1)) < 0.01
    assert np.max(np.abs(z1[-50:])) < 5e-4
    assert abs(d_r[-1] - 0.05) < 1e-3
    assert max(abs(o.actuator_torque) for o in outs) < 0.1 * VEH.steer_torque_max


# --- command filter and dirty derivative -------------------------------------------------

def test_command_filter_step_response_is_exact_at_the_samples() -> None:
    """Held input: the exact discretisation equals the continuous response at the samples."""
    cf = CommandFilter(40.0, 1.0, DT)
    t = np.arange(50) * DT
    values, rates, accels = [], [], []
    for _ in t:
        values.append(cf.value)
        rates.append(cf.rate)
        accels.append(cf.acceleration(1.0))
        cf.advance(1.0)
    wn = 40.0
    np.testing.assert_allclose(values, 1.0 - (1.0 + wn * t) * np.exp(-wn * t), atol=1e-12)
    np.testing.assert_allclose(rates, wn**2 * t * np.exp(-wn * t), atol=1e-10)
    np.testing.assert_allclose(accels, wn**2 * (1.0 - wn * t) * np.exp(-wn * t), atol=1e-8)


def test_command_filter_gives_rate_and_acceleration_of_a_known_signal() -> None:
    """u = A*sin(w t), w = 2 rad/s: steady state = H(jw)*u, jw*H*u, -w^2*H*u."""
    period, w, amp, wn = 1e-3, 2.0, 0.05, 40.0
    cf = CommandFilter(wn, 1.0, period)
    h = wn**2 / (wn**2 - w**2 + 2j * wn * w)
    n = 3000
    out = np.zeros((n, 3))
    for k in range(n):
        u = amp * math.sin(w * k * period)
        out[k] = cf.value, cf.rate, cf.acceleration(u)
        cf.advance(u)
    t = np.arange(n) * period
    # Held (staircase) input = the sine delayed by half a sample: factor exp(-jw*h/2).
    phasor = amp * h * np.exp(-0.5j * w * period) * np.exp(1j * w * t)
    steady = t > 0.5                                         # 20 filter time constants
    np.testing.assert_allclose(out[steady, 0], phasor.imag[steady], atol=1e-6 * amp)
    # The staircase minus the delayed sine is a sawtooth of amplitude amp*w*h/2 at 2*pi/h
    # rad/s: ripple on the rate |jW*H(jW)|*amp*w*h/2 ~ wn^2*h/(2*pi)*amp*w*h/2 = 1.3e-5.
    ripple = wn**2 * period / (2.0 * math.pi) * amp * w * period / 2.0
    np.testing.assert_allclose(out[steady, 1], (1j * w * phasor).imag[steady],
                               atol=2.0 * ripple)
    # the acceleration uses the held input, so it keeps the full ripple: wn^2*amp*w*h/2
    np.testing.assert_allclose(out[steady, 2], (-(w**2) * phasor).imag[steady],
                               atol=wn**2 * amp * w * period)
    # and it IS the derivative within the filter's lag (phase 2*zeta*w/wn = 0.1 rad)
    u_dot = amp * w * np.cos(w * t)
    assert np.max(np.abs(out[steady, 1] - u_dot[steady])) < 0.11 * amp * w


def test_dirty_derivative_of_a_ramp() -> None:
    dd = DirtyDerivative(0.02, DT)
    values = [dd.step(3.0 * k * DT) for k in range(100)]
    assert values[0] == 0.0
    assert values[-1] == pytest.approx(3.0, rel=1e-6)   # e^-50: fully converged


# --- activation, idle, held ---------------------------------------------------------------

def test_bumpless_activation() -> None:
    """No U_r jump at the alarm: filter from the current angle, rate-limited reference."""
    ctrl = RearSteerController(P, VEH, DT)
    speed = 16.67

    def d_f(t: float) -> float:   # the faulty front: 0.4 x what the path needs
        return 0.4 * math.atan(L * dlc_reference(40.0 + speed * t)[2])

    s0 = np.array([40.0, dlc_reference(40.0)[0] - 1.0, 0.1, 0.0, 0.0])
    outs, _ = simulate_axle(ctrl, dlc_reference, s0, speed, 2.0, d_f, activate_at=0.5)
    k_on = next(k for k, o in enumerate(outs) if o.active)
    before, after = outs[:k_on], outs[k_on:]
    assert all(o.mode == 'angle' and o.reference_angle == 0.0 for o in before)   # idle
    assert abs(before[-1].desired_angle) > 0.03     # the outer loop already asks for a lot
    torque = np.array([o.actuator_torque for o in after])
    # Bumpless: the reference ramps at rho = 0.5 rad/s, so the first torque is about
    # J_r*(wn_c^2*rho*DT + K3*|Phi12*e1_dot|/K2) = 8 + 3 N m (measured 9.7) and no step is
    # larger: bound 15 N m = 3 % of the limit. A naive start (filter input jumping to
    # d_r_des) asks J_r*wn_c^2*d_r_des ~ 1600*0.033 = 53 N m at once.
    assert abs(torque[0]) < 15.0
    assert np.max(np.abs(np.diff(torque))) < 15.0
    refs = np.array([o.reference_angle for o in after])
    assert np.max(np.abs(np.diff(refs))) <= P.reference_rate_limit * DT + 1e-12
    naive = RearSteerController(RearSteerParams(reference_rate_limit=1e6), VEH, DT)
    outs_n, _ = simulate_axle(naive, dlc_reference, s0, speed, 0.6, d_f, activate_at=0.5)
    first = next(o for o in outs_n if o.active)
    assert abs(first.actuator_torque) > 40.0


def test_idle_modes() -> None:
    angle_idle = RearSteerController(P, VEH, DT)
    out = angle_idle.step(0.0, 5.0, 0.3, 0.0, 16.0, 0.0, 0.02, 0.01, 0.1, dlc_reference)
    assert (not out.active and out.mode == 'angle' and out.reference_angle == 0.0
            and out.actuator_torque == 0.0)
    torque_idle = RearSteerController(RearSteerParams(idle='torque'), VEH, DT)
    out = torque_idle.step(0.0, 5.0, 0.3, 0.0, 16.0, 0.0, 0.02, 0.01, 0.1, dlc_reference)
    assert out.mode == 'torque' and not out.active
    assert out.actuator_torque == pytest.approx(-P.idle_kp * 0.01 - P.idle_kd * 0.1)
    torque_idle.activate(0.0, 0.01, 0.1)
    assert torque_idle.active and torque_idle.activation_time == 0.0
    torque_idle.reset()
    assert not torque_idle.active


def test_non_finite_inputs_hold_the_last_output() -> None:
    ctrl = RearSteerController(P, VEH, DT)
    held = ctrl.step(0.0, math.nan, 0.0, 0.0, 16.0, 0.0, 0.0, 0.0, 0.0, dlc_reference)
    assert held.held and not held.active and ctrl.invalid_inputs == 1
    ctrl.activate(0.0, 0.0, 0.0)
    good = ctrl.step(0.0, 5.0, 0.3, 0.0, 16.0, 0.0, 0.02, 0.0, 0.0, dlc_reference)
    again = ctrl.step(0.01, 5.2, 0.3, 0.0, 16.0, 0.0, 0.02, 0.0, 0.0, dlc_reference,
                      yaw_rate=math.inf)
    assert again.held and again.actuator_torque == good.actuator_torque


def test_path_graph_matches_the_analytic_dlc() -> None:
    path = make_path('smooth_double_lane_change')
    graph = PathGraph(path)
    for x, y in ((5.0, 0.1), (30.0, 1.5), (61.0, 1.0), (90.0, -1.0)):
        np.testing.assert_allclose(graph.graph('XY', x, y), dlc_reference(x), atol=1e-7)


def test_parameter_validation() -> None:
    for bad in (dict(K0=0.0), dict(actuation='servo'), dict(idle='pd'), dict(K2=math.nan),
                dict(swap_hysteresis=1.0), dict(reference_acceleration='exactish'),
                dict(rate_limit_mode='never'), dict(yaw_rate_gain=-0.1)):
        with pytest.raises(ValueError):
            RearSteerParams(**bad)


# --- closed loop on the 4WS4WD plant ------------------------------------------------------

class FrontStandIn:
    """2.7 (eq 27 with d_r = 0, approx spatial reference) + yaw-rate model matching (kf)."""

    def __init__(self, yaw_rate_gain: float) -> None:
        self.kf = yaw_rate_gain

    def step(self, tr: Any) -> float:
        c, s = math.cos(tr.heading), math.sin(tr.heading)
        xd, yd = tr.vx * c - tr.vy * s, tr.vx * s + tr.vy * c
        speed = math.hypot(xd, yd)
        g, g1, g2 = dlc_reference(tr.x)
        v_y = 4.0 * (g - tr.y) + 4.0 * (g1 * xd - yd) + g2 * xd * xd
        d_kin = math.atan(L * v_y / (speed * xd))
        d_f = d_kin + self.kf * (speed * math.tan(d_kin) / L - tr.yaw_rate)
        return max(-0.5, min(0.5, d_f))


def run_plant(front: Callable[[Any], float], rear: Optional[RearSteerParams],
              t_alarm: float = 3.9) -> dict[str, Any]:
    """The haddad2014 DLC with the front fault; rear steering activated at t_alarm."""
    from ftc_controller.baseline import BaselineController, BaselineParams
    from vehicle_sim.plant import PlantInputs
    from vehicle_sim.scenario import load_scenario
    from vehicle_sim.simulation import Simulation
    sim = Simulation(load_scenario('haddad2014_double_lane_change'))
    speed_ctrl = BaselineController(BaselineParams.from_vehicle(sim.vehicle))
    ctrl = RearSteerController(rear or P, sim.vehicle, sim.period)
    log: dict[str, list[float]] = {k: [] for k in ('t', 'e', 'd_r', 'rate', 'torque')}
    while not sim.finished:
        o = sim.outputs()
        tr, m = o.truth, o.measurement
        d_f = front(tr)
        wheel = speed_ctrl.step(o.sensed.lateral_offset, o.sensed.heading_error,
                                o.sensed.curvature, tr.vx, m.yaw_rate,
                                o.reference_speed).wheel_torque
        inputs = PlantInputs(front_steer=d_f, wheel_torque=wheel)
        if rear is not None:
            if o.t >= t_alarm - 1e-9 and not ctrl.active:
                ctrl.activate(o.t, m.rear_steer_angle, m.rear_steer_rate)
            out = ctrl.step(o.t, m.x, m.y, m.heading, tr.vx, tr.vy, m.front_steer_angle,
                            m.rear_steer_angle, m.rear_steer_rate, sim.path,
                            yaw_rate=m.yaw_rate)
            inputs.rear_torque_mode = out.mode == 'torque'
            inputs.rear_steer_torque = out.actuator_torque
            inputs.rear_steer = out.reference_angle
            log['torque'].append(out.actuator_torque)
        else:
            log['torque'].append(0.0)
        log['t'].append(o.t)
        log['e'].append(o.true.lateral_offset)
        log['d_r'].append(tr.rear_steer_angle)
        log['rate'].append(tr.rear_steer_rate)
        sim.step(inputs)
    res: dict[str, Any] = {k: np.array(v) for k, v in log.items()}
    t, e = res['t'], res['e']
    out_of_lane = np.abs(e) > (3.5 - 1.7) / 2.0
    res['exit'] = float(t[np.argmax(out_of_lane)]) if out_of_lane.any() else None
    res['max_e'] = float(np.max(np.abs(e)))
    after = t >= t_alarm
    res['rate_rms'] = float(np.sqrt(np.mean(res['rate'][after] ** 2)))
    rate = res['rate'][after]
    # chattering indicator: rate sign reversals (ignoring |rate| < 0.01 rad/s) per second
    signs = np.sign(rate[np.abs(rate) > 0.01])
    res['reversals_per_s'] = float(np.count_nonzero(np.diff(signs)) / (t[-1] - t_alarm))
    res['max_dtorque'] = float(np.max(np.abs(np.diff(res['torque'][after]))))
    return res


@pytest.fixture(scope='module')
def plant_runs() -> dict[str, dict[str, Any]]:
    pytest.importorskip('vehicle_sim.simulation')
    return {
        'kf05_none': run_plant(FrontStandIn(0.5).step, None),
        'kf05_rear': run_plant(FrontStandIn(0.5).step, P),
        'kf05_angle': run_plant(FrontStandIn(0.5).step, RearSteerParams(actuation='angle')),
        'kf015_none': run_plant(FrontStandIn(0.15).step, None),
        'kf015_rear': run_plant(FrontStandIn(0.15).step, P),
    }


def test_closed_loop_rear_steering_keeps_the_lane_and_improves_tracking(
        plant_runs: dict[str, dict[str, Any]]) -> None:
    none, rear = plant_runs['kf05_none'], plant_runs['kf05_rear']
    assert rear['exit'] is None and rear['max_e'] <= 0.9
    # measured 0.676 -> 0.546 m: ask for >= 10 % less peak error
    assert rear['max_e'] < 0.9 * none['max_e']
    assert np.max(np.abs(rear['d_r'])) <= VEH.rear_steer_max + 1e-9
    # no chattering: measured rate RMS 0.06 rad/s, a few reversals per second (the DLC's
    # own motion), torque steps of a few N m per period
    assert rear['rate_rms'] < 0.15
    assert rear['reversals_per_s'] < 5.0
    assert rear['max_dtorque'] < 0.05 * VEH.steer_torque_max
    assert np.all(rear['d_r'][rear['t'] < 3.9] == 0.0)   # idle before the alarm


def test_closed_loop_angle_actuation_works_too(plant_runs: dict[str, dict[str, Any]]) -> None:
    angle = plant_runs['kf05_angle']
    assert angle['exit'] is None and angle['max_e'] < 0.9 * plant_runs['kf05_none']['max_e']
    assert np.all(angle['torque'] == 0.0)
    assert angle['rate_rms'] < 0.15


def test_closed_loop_paper_like_road_exit_is_avoided(
        plant_runs: dict[str, dict[str, Any]]) -> None:
    """Weak nominal front (kf = 0.15): road exit without FTC (paper: 4.58 s), none with it."""
    none, rear = plant_runs['kf015_none'], plant_runs['kf015_rear']
    assert none['exit'] is not None and 4.3 < none['exit'] < 5.0    # measured 4.72 s
    assert rear['exit'] is None and rear['max_e'] <= 0.9             # measured 0.69 m
    assert np.max(np.abs(rear['d_r'])) <= VEH.rear_steer_max + 1e-9
    assert rear['rate_rms'] < 0.3                                    # measured 0.18 rad/s


def test_closed_loop_with_the_repository_front_controller() -> None:
    """ftc_controller.front_nominal (someone else's, at its defaults) + rear steering."""
    fn = pytest.importorskip('ftc_controller.front_nominal')
    pytest.importorskip('vehicle_sim.simulation')
    try:
        ctrl = fn.FrontNominalController(fn.FrontNominalParams(), L, DT)
        ctrl.step(0.0, 0.0, 0.0, 16.0, 0.0, 0.0, dlc_reference)
    except TypeError as err:          # its API is still moving
        pytest.skip(f'front_nominal API differs: {err}')

    def make_front() -> Callable[[Any], float]:
        front = fn.FrontNominalController(fn.FrontNominalParams(), L, DT)
        return lambda tr: front.step(tr.x, tr.y, tr.heading, tr.vx, tr.vy, tr.yaw_rate,
                                     dlc_reference).front_steer

    none = run_plant(make_front(), None)
    rear = run_plant(make_front(), P)
    assert rear['exit'] is None and rear['max_e'] <= 0.9
    assert rear['max_e'] < none['max_e']          # measured 0.33 -> 0.22 m
    assert rear['rate_rms'] < 0.15
