"""
No crash at the singularities of the rear-steer FTC (issue 13 item 4), no ROS.

The crash: ``PathGraph.graph`` divided by sin(theta) of the path heading, which is 0 where the
path runs along X, after the frame rule had swapped to 'YX' on the vehicle's COURSE. Two ways
there, both in the shipped configurations (active_ftc, combined_ftc):

* fault-free steady_state_circle with the campaign's sensor noise (seeds 4, 7, 8, at 3.7 s,
  |e| < 0.1 m): the circle is closed, its start and end are the same point, and the first
  (global) foot-point search picked the END on those seeds; the graph then followed the
  straight extension past the end (heading exactly 0) while the car drove the circle, and the
  swap at a course of 50 deg divided by sin(0). The idle controller evaluates the law too;
* a stuck front steer: heading errors of 54-64 deg on a straight (course past 50 deg, path
  heading 0).

The fix (rear_steer module docstring): the foot point is tracked (the start branch wins a
tie), the frame follows the PATH heading at the foot point, and the graph's divisor is
floored, with a tangent-line fallback where the Newton iteration finds no graph point. These
tests drive the graph and the controller where sin and cos of the path heading pass through
0: straights in every direction, full circles, headings across the path, a forced frame, and
the headless drives that crashed.
"""
from __future__ import annotations

import math
from typing import Optional

from ftc_common.paths import make_path, Path
from ftc_common.vehicle import load_vehicle_params
from ftc_controller.rear_steer import (DENOMINATOR_FLOOR, flat_heading, flat_virtual_input,
                                       frame_state, FrameSelector, FunctionGraph, outer_loop,
                                       PATH_SLOPE_FLOOR, PathGraph, RearSteerController,
                                       RearSteerOutput, RearSteerParams)
import numpy as np
import pytest

VEH = load_vehicle_params('chen2019')
L = VEH.lf + VEH.lr
DT = 0.01
P = RearSteerParams()
#: every multiple of 45 deg (sin or cos of the heading is 0 or both are equal) and between
HEADINGS_DEG = (0.0, 30.0, 45.0, 60.0, 90.0, 120.0, 135.0, 150.0, 180.0, 210.0, 225.0, 240.0,
                270.0, 300.0, 315.0, 330.0)
#: |g'| in the frame the rule picks: the path is within 45 + h_sw = 50 deg of the abscissa
MAX_SLOPE = math.tan(math.pi / 4.0 + P.swap_hysteresis)


def straight_path(heading: float, length: float = 400.0) -> Path:
    """A line from the origin at ``heading`` (exact heading at every knot)."""
    s = np.linspace(0.0, length, 41)
    return Path(s, s * math.cos(heading), s * math.sin(heading), np.full(s.size, heading),
                np.zeros(s.size))


def expected_frame(theta: float) -> str:
    """The frame rule's first choice for a path heading theta (no hysteresis yet)."""
    return 'XY' if abs(math.cos(theta)) >= abs(math.sin(theta)) else 'YX'


def finite_output(out: RearSteerOutput) -> bool:
    return all(math.isfinite(v) for v in (
        out.reference_angle, out.reference_rate, out.reference_acceleration,
        out.actuator_torque, out.desired_angle, out.e1, out.e1_dot, out.z1, out.z2, out.phi12,
        out.lyapunov))


def kinematic_with_axle(speed: float, d_f: float, torque: float, s: np.ndarray) -> np.ndarray:
    """Eq 4 rows X, Y, psi (ISO) and the torque-driven rear axle of eq 39 (M_Tr = 0)."""
    psi, d_r, w_r = s[2], s[3], s[4]
    return np.array([speed * math.cos(psi), speed * math.sin(psi),
                     speed * (math.tan(d_f) - math.tan(d_r)) / L, w_r,
                     (torque - VEH.B_r * w_r) / VEH.J_r])


def drive(controller: RearSteerController, reference, s0: np.ndarray, speed: float,
          duration: float, d_f: float = 0.0, active: bool = True,
          noise: Optional[np.random.Generator] = None) -> tuple[list[RearSteerOutput], np.ndarray]:
    """The design model under the controller at 10 ms (Euler substeps of 1 ms, U_r held);
    ``noise``: the controller sees the pose with the campaign's GNSS noise (2 cm, 2 mrad)."""
    s = s0.astype(float).copy()
    outs, states = [], []
    for k in range(int(round(duration / DT))):
        t = k * DT
        if active and not controller.active:
            controller.activate(t, s[3], s[4])
        x, y, psi = s[0], s[1], s[2]
        if noise is not None:
            x, y = x + noise.normal(0.0, 0.02), y + noise.normal(0.0, 0.02)
            psi += noise.normal(0.0, 0.002)
        out = controller.step(t, x, y, psi, speed, 0.0, d_f, s[3], s[4], reference)
        outs.append(out)
        states.append(s.copy())
        torque = out.actuator_torque if out.mode == 'torque' else 0.0
        if out.mode == 'angle':
            s[3], s[4] = out.reference_angle, 0.0
        for _ in range(10):
            ds = kinematic_with_axle(speed, d_f, torque, s)
            if out.mode == 'angle':
                ds[3] = ds[4] = 0.0
            s = s + 0.1 * DT * ds
    return outs, np.array(states)


# --- the path graph -------------------------------------------------------------------------

@pytest.mark.parametrize('heading_deg', HEADINGS_DEG)
def test_path_graph_on_straights_in_every_direction(heading_deg: float) -> None:
    """Both frames at every heading: exact where the path is a graph over the frame's
    abscissa, finite and bounded by the floor where it is (nearly) perpendicular to it."""
    theta = math.radians(heading_deg)
    c, sn = math.cos(theta), math.sin(theta)
    path = straight_path(theta)
    for offset in (-1.5, 0.0, 0.7):
        x, y = 100.0 * c - offset * sn, 100.0 * sn + offset * c
        graph = PathGraph(path)
        # the frame rule reads the path heading at the foot point: the line's heading
        assert math.cos(graph.tangent_heading(x, y)) == pytest.approx(c, abs=1e-12)
        assert math.sin(graph.tangent_heading(x, y)) == pytest.approx(sn, abs=1e-12)
        for frame, a, _b, divisor, other in (('XY', x, y, c, sn), ('YX', y, x, sn, c)):
            g, g1, g2 = graph.graph(frame, x, y)
            assert all(map(math.isfinite, (g, g1, g2)))          # no division by 0
            assert abs(g1) <= 1.0 / PATH_SLOPE_FLOOR + 1e-9     # |g'| <= 1/floor
            assert g2 == 0.0                                     # curvature 0 on a line
            if abs(divisor) >= PATH_SLOPE_FLOOR:
                # a line is exactly the graph b = a*tan (XY) or a*cot (YX) through the origin
                assert g1 == pytest.approx(other / divisor, rel=1e-9, abs=1e-12)
                assert g == pytest.approx(a * other / divisor, abs=1e-7)
            # the frame the rule picks always has a well-conditioned slope
            if frame == expected_frame(theta):
                assert abs(g1) <= 1.0 + 1e-12


def test_path_graph_takes_the_start_of_a_closed_circle() -> None:
    """A full circle ends where it starts: the first search at the start must take s = 0,
    not the end and its straight extension (the branch of the noisy-seed crashes)."""
    path = make_path('circle', {'radius_m': 50.0})
    for x, y in ((0.0, 0.0), (0.01, -0.02), (-0.013, 0.02), (0.02, 0.004), (-0.02, -0.01)):
        graph = PathGraph(path)
        graph.graph('XY', x, y)
        assert abs(graph.foot_s) < 0.05                 # the start (|x| <= 2 cm), not 314 m
    # the state the crash had: the graph point on the extension past the end (heading 0),
    # asked in frame 'YX' (sin = 0). Finite: the tangent-line fallback, divisor floored.
    graph = PathGraph(path, s_hint=path.length + 38.0)
    values = graph.graph('YX', 38.37890829133115, 17.967394003587646)
    assert all(map(math.isfinite, values))


@pytest.mark.parametrize('offset', [-0.3, 0.0, 0.4])
def test_path_graph_around_a_full_circle(offset: float) -> None:
    """Every 0.5 deg of a full turn, 'offset' m left of the path, frames by the rule: the
    tracked foot point advances with the car to the end, and the graph is the circle's."""
    radius = 40.0
    path = make_path('circle', {'radius_m': radius})
    graph = PathGraph(path)
    frames = FrameSelector(P.swap_hysteresis)
    feet, seen = [], set()
    # the rule keeps the tangent at the FOOT point within 50 deg of the abscissa; the graph
    # point (on the vertical or horizontal through the car) is |offset|*|g'| further along,
    # where the tangent has turned by that arc over R (0.5 deg at 0.3 m)
    worst = math.pi / 4.0 + P.swap_hysteresis + abs(offset) * MAX_SLOPE / (radius - abs(offset))
    for phi in np.radians(np.arange(0.0, 359.0, 0.5)):
        r = radius - offset                      # centre (0, R): left of the path is inside
        x, y = r * math.sin(phi), radius - r * math.cos(phi)
        frame = frames.update(graph.tangent_heading(x, y))
        seen.add(frame)
        g, g1, g2 = graph.graph(frame, x, y)
        feet.append(graph.foot_s)
        assert all(map(math.isfinite, (g, g1, g2)))
        assert abs(g1) <= math.tan(worst) * (1.0 + 1e-9)
        # (a, g) on the circle x^2 + (y - R)^2 = R^2, and g' its slope there (implicit
        # derivative: dy/dx = -x/(y - R), dx/dy = -(y - R)/x)
        px, py = (x, g) if frame == 'XY' else (g, y)
        assert math.hypot(px, py - radius) == pytest.approx(radius, abs=1e-7)
        slope = -px / (py - radius) if frame == 'XY' else -(py - radius) / px
        assert g1 == pytest.approx(slope, rel=1e-6, abs=1e-9)
        # g'' = rho/cos^3 (or -rho/sin^3) with the divisor >= cos(worst): bounded
        assert abs(g2) <= (1.0 / radius) / math.cos(worst) ** 3 * (1.0 + 1e-9)
    assert seen == {'XY', 'YX'}
    assert np.all(np.diff(feet) > 0.0)                     # one branch, followed forwards
    assert feet[-1] == pytest.approx(path.length * 359.0 / 360.0 - 0.5 * math.pi * radius
                                     / 360.0, abs=0.5)     # ... to the last sample, not beyond


def test_path_graph_in_a_forced_frame_stays_finite() -> None:
    """frame_swap=False keeps 'XY' on a full circle: at 90 and 270 deg the path is vertical
    (cos = 0). The floor bounds g' to 1/floor and g'' to rho/floor^3 there."""
    radius = 40.0
    path = make_path('circle', {'radius_m': radius})
    graph = PathGraph(path)
    for phi in np.radians(np.arange(0.0, 359.0, 0.25)):
        x, y = radius * math.sin(phi), radius * (1.0 - math.cos(phi))
        g, g1, g2 = graph.graph('XY', x, y)
        assert all(map(math.isfinite, (g, g1, g2)))
        assert abs(g1) <= 1.0 / PATH_SLOPE_FLOOR + 1e-9
        assert abs(g2) <= (1.0 / radius) / PATH_SLOPE_FLOOR ** 3 + 1e-12


# --- the controller -------------------------------------------------------------------------

@pytest.mark.parametrize('heading_deg', HEADINGS_DEG)
def test_controller_on_straights_in_every_direction(heading_deg: float) -> None:
    """Torque mode on eq 4 + eq 39: 0.5 m off and 0.1 rad (5.7 deg) off a straight at any
    heading. The course crosses the 45 +- 5 deg band at the diagonals (where the course rule
    swapped frames), the path heading does not: one frame all drive, and the car converges."""
    theta = math.radians(heading_deg)
    path = straight_path(theta)
    c, sn = math.cos(theta), math.sin(theta)
    s0 = np.array([20.0 * c - 0.5 * sn, 20.0 * sn + 0.5 * c, theta + 0.1, 0.0, 0.0])
    outs, states = drive(RearSteerController(P, VEH, DT), path, s0, 10.0, 6.0, d_f=0.02)
    assert all(finite_output(o) for o in outs)
    frames = {o.frame for o in outs}
    assert len(frames) == 1                    # no swap on a straight, whatever the course
    if abs(abs(c) - abs(sn)) > 1e-9:           # at the diagonals both frames are as good
        assert frames == {expected_frame(theta)}
    x, y = states[-1, 0], states[-1, 1]
    # normal offset after 6 s: the critically damped outer loop (wn = 2 rad/s) leaves
    # (1 + 2t)*exp(-2t)*0.5 m ~ 4e-5 m; the command filter and the axle add little
    assert abs(-x * sn + y * c) < 0.01
    assert max(abs(o.reference_angle) for o in outs) <= VEH.rear_steer_max


def test_controller_across_the_path_is_finite() -> None:
    """The car pointing anywhere (every 7.5 deg, including along -theta and straight across the
    path: D = V*cos(90 deg)/cos(theta) = 0) on straights at 0, 90, 180 and 270 deg: D is floored
    at 0.1*V and the graph is the path's whatever the course, so every output is finite."""
    for heading_deg in (0.0, 90.0, 180.0, 270.0):
        theta = math.radians(heading_deg)
        path = straight_path(theta)
        ctrl = RearSteerController(P, VEH, DT)
        ctrl.activate(0.0, 0.0, 0.0)
        x, y = 50.0 * math.cos(theta) - 2.0 * math.sin(theta), 50.0 * math.sin(theta) \
            + 2.0 * math.cos(theta)
        for k, psi in enumerate(np.radians(np.arange(0.0, 360.0, 7.5))):
            out = ctrl.step(k * DT, x, y, theta + psi, 12.0, 0.0, 0.05, 0.01, 0.0, path,
                            yaw_rate=0.1)
            assert finite_output(out) and not out.held
            assert out.frame == expected_frame(theta)      # the path's frame, not the course's
            assert abs(out.desired_angle) <= VEH.rear_steer_max


@pytest.mark.parametrize('active', [True, False])
def test_controller_full_turn_from_the_start_of_a_closed_circle_with_noise(active: bool) -> None:
    """From the start point of a one-turn circle (start = end) with GNSS noise on the pose:
    the noisy-seed crash case on the design model, idle (the law still runs) and active.
    No exception, finite outputs, the start branch all turn (|e1| at the path-following scale,
    not the 18 m of the extension), and four swaps where the path heading crosses 45 +- 5 deg."""
    radius, speed = 40.0, 10.0
    path = make_path('circle', {'radius_m': radius})
    rng = np.random.default_rng(4)
    ctrl = RearSteerController(P, VEH, DT)
    d_f = math.atan(L / radius)                   # the kinematic steady-state front angle
    duration = 0.98 * 2.0 * math.pi * radius / speed      # a full turn, stop before the end
    outs, states = drive(ctrl, path, np.zeros(5), speed, duration, d_f=d_f, active=active,
                         noise=rng)
    assert all(finite_output(o) for o in outs)
    frames = [o.frame for o in outs]
    swaps = [k for k in range(1, len(frames)) if frames[k] != frames[k - 1]]
    assert len(swaps) == 4                      # 50, 140, 230, 320 deg; noise does not chatter
    for k, nominal in zip(swaps, (50.0, 140.0, 230.0, 320.0)):
        tangent = math.degrees(path.project(states[k, 0], states[k, 1],
                                            s_hint=speed * k * DT).heading) % 360.0
        assert abs(tangent - nominal) < 0.5    # 2 cm of position noise: < 0.1 deg of tangent
    # with e1 the frame's error (vertical or horizontal distance), |e1| <= |e|/cos(50 deg):
    # the car stays within cm of the path, so |e1| < 0.2 m all turn (18 m on the end branch)
    assert max(abs(o.e1) for o in outs) < 0.2
    assert 0.0 < ctrl._graph.foot_s < path.length


def test_the_other_divisions_through_zero_are_guarded() -> None:
    """Every other divisor of the module that a state can drive to 0."""
    # D = a_dot + g'*b_dot is 0 when the car moves perpendicular to the path; with no floor
    # asked (min_denominator 0, the function's default) the absolute floor still applies
    across = frame_state('XY', 10.0, -0.5, 0.0, 12.0)        # path along X, car along Y
    out = outer_loop(across, (0.0, 0.0, 0.0), 0.02, 12.0, L, 4.0, 4.0)
    assert abs(out.denominator) == DENOMINATOR_FLOOR and math.isfinite(out.rear_angle)
    # V_G divides the yaw term and the flat maps: refused at rest, and at |psi| = pi/2 for
    # eq 17 (the singularity the frame swap avoids), instead of ZeroDivisionError
    with pytest.raises(ValueError, match='V_G > 0'):
        outer_loop(across, (0.0, 0.0, 0.0), 0.02, 0.0, L, 4.0, 4.0)
    with pytest.raises(ValueError, match='V_G > 0'):
        flat_heading(0.0, 0.0)
    for y_dot, speed in ((12.0, 12.0), (-12.0, 12.0), (0.0, 0.0)):
        with pytest.raises(ValueError, match='singular'):
            flat_virtual_input(y_dot, 1.0, speed, L)
    assert flat_heading(12.0, 12.0) == pytest.approx(0.5 * math.pi)   # clipped, as documented
    # a user graph that leaves its domain (here 1/x at x = 0) holds the last output
    ctrl = RearSteerController(P, VEH, DT)
    ref = FunctionGraph(lambda x: (0.0, 0.0, 1.0 / x if x else math.inf))
    good = ctrl.step(0.0, 5.0, 0.0, 0.0, 12.0, 0.0, 0.0, 0.0, 0.0, ref)
    bad = ctrl.step(0.01, 0.0, 0.0, 0.0, 12.0, 0.0, 0.0, 0.0, 0.0, ref)
    assert bad.held and not good.held and ctrl.invalid_inputs == 1
    assert bad.desired_angle == good.desired_angle
