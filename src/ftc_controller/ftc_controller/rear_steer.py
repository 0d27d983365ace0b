"""
Active fault-tolerant rear steering of seed 001 (Haddad, Aitouche, Cocquempot, IFAC WC 2014).

Equation numbers refer to the paper as rebuilt in docs/equations.md section 2 (2.1-2.6) and its
gap list (4.2, 4.3). Every angle is ISO (left / CCW positive, docs/equations.md section 0 and 4.2
item 1): the kinematic 4WS model is psi_dot = V_G*(tan d_f - tan d_r)/L (eq 4, 2.1).

Structure (Fig 1 of the paper):

* outer loop (2.4, eqs 18-27): flatness of the lateral subsystem (2.3, eqs 9-17) and a
  Lyapunov design give the rear-angle reference
  ``d_r_des = arctan(tan(d_f) - L*v_Y/(V_G*X_dot))`` (eq 27, atan2 form of eq 26),
  ``v_Y = K0*e1 + K1*e1_dot + Y_ref_ddot``, with the MEASURED front angle d_f, so the rear
  axle makes up for whatever the (faulty) front axle does. Closed loop:
  ``e1_ddot + K1*e1_dot + K0*e1 = 0``;
* frame swap (2.5, eqs 28-30, corrected form 29'): near a course of +-90 deg the roles of X
  and Y are exchanged, with hysteresis;
* inner loop (2.6, eqs 31-45): the rear steering torque U_r that makes the torque-driven rear
  axle (eq 39, J_r*d_r_ddot = U_r - B_r*d_r_dot - M_Tr) follow d_r_des. Default: the corrected
  three-step backstepping of 2.6 [fix]; option ``rear_law='paper'``: the printed law (43).

Reference (spatial parametrisation, 2.4 [proposed] and 4.2 item 12). The reference is the
path written as a graph ``b = g(a)`` in the working frame ((a, b) = (X, Y) in frame 'XY',
(Y, X) in frame 'YX') and evaluated at the vehicle's CURRENT abscissa a, so
``e1 = g(a) - b``, ``e1_dot = g'(a)*a_dot - b_dot`` and the reference acceleration is the
second time derivative of g(a(t)), ``Y_ref_ddot = g''*a_dot^2 + g'*a_ddot``. 2.4 proposes
the approximation ``Y_ref_ddot ~ g''*a_dot^2`` (option ``reference_acceleration='approx'``).
The default ``'exact'`` keeps the ``g'*a_ddot`` term: on the kinematic model
``a_ddot = -b_dot*r_f`` and ``b_ddot = a_dot*r_f`` (r_f = frame yaw rate), so eq 24
``b_ddot = v`` is linear in r_f and solves in closed form,

    r_f_des = (K0*e1 + K1*e1_dot + g''*a_dot^2) / D ,   D = a_dot + g'*b_dot,

which is eq 27 with the exact Y_ref_ddot (with D = a_dot it is the approx form, literally
eq 27 with 2.4's proposal). Why it is the default: (i) e1_ddot + K1*e1_dot + K0*e1 = 0 then
holds exactly for any path, not only where g' = 0; (ii) D = V*cos(chi - theta)/cos(theta)
(chi course, theta path tangent, both in the frame) vanishes only when the vehicle moves
perpendicular to the path, so the X_dot = 0 singularity of eq 27 disappears (the frame swap
is still needed because g' -> inf when the path itself turns vertical); (iii) on a straight
path the law reduces to the frame-free Frenet law ``psi_dot = -(K0*e + K1*V*sin psi_e)/(V*cos
psi_e)`` (e normal offset, psi_e heading error) in BOTH frames, and on any path both frames
agree on the path (see the frame swap below). With 'approx' the frames disagree even on the
path of a turn (feed-forward error factor 1/cos^2(theta), 2.4 at the 50 deg switching course).

Graphs come from :class:`PathGraph` (any :class:`ftc_common.paths.Path`): the vehicle's foot
point is tracked along the path, the path point with the same abscissa as the vehicle is found
by a Newton iteration on the arc length started at the foot point, and ``g' = tan(theta)``,
``g'' = rho/cos(theta)^3`` in frame 'XY', ``g' = cot(theta)``, ``g'' = -rho/sin(theta)^3`` in
frame 'YX' (theta path heading, rho curvature; the divisor is floored, so the values are
finite in any frame, PathGraph). Or from :class:`FunctionGraph` (callables a -> (g, g', g''),
e.g. ``ftc_common.paths.dlc_reference``; frame 'YX' only if its own callable is given).

Frame swap (2.5). In frame 'YX' the frame heading is pi/2 - psi and its yaw rate is -psi_dot
(T of eq 28 is a reflection), hence the sign sigma = -1 in ``psi_dot_des = sigma*r_f_des``;
with the approx reference the result is eq 29', ``d_r_des = arctan(tan d_f + L*v_X/(V*Y_dot))``.
Rule [proposed in 2.5, fix here]: switch XY -> YX when |sin chi| > sin(pi/4 + h_sw), YX -> XY
when |cos chi| > sin(pi/4 + h_sw), h_sw = 5 deg, where chi is the PATH heading theta at the
vehicle's foot point for a path reference (2.5 uses the course atan2(Y_dot, X_dot) of eq 26,
still used for references without a heading, e.g. :class:`FunctionGraph`). Why: the graph's
divisor is the path's cos(theta) (XY) or sin(theta) (YX), and with the exact reference the
law's only other divisor D = V*cos(chi_course - theta)/cos(theta) also depends on the course
only through the frame-free angle to the path; with the course rule the path could be
perpendicular to the frame's abscissa whenever the course and the path heading differ by
~40 deg (a large heading error after a stuck front steer, or a wrong branch), and the graph
divided by sin(theta) = 0 (issue 13 item 4). With theta the graph's |g'| <= tan(pi/4 + h_sw)
= 1.19 at the foot point. On a followed path theta and the course differ by the sideslip and
the heading error, so the swaps move by at most a few periods. State (a, b,
a_dot, b_dot) and the reference (g, g', g'') are swapped together because both are computed
in the frame of the step. Continuity: on the path both frames give the same d_r_des (the
exact form's feed-forward g''*a_dot^2/D is rho*V in both; the approx form's is
rho*V/cos^2(theta), wrong by that factor on turning paths, which is another reason for the
default), and on a straight path they agree everywhere; off a curved path the two frames
regulate different errors (vertical vs horizontal distance), so the raw d_r_des differs at
first order in rho*offset (~0.03 rad at 0.5 m off an R = 40 m circle). The command is kept
continuous by a bumpless transfer: at every swap the rate limiter re-engages, so the angle
reaching the command filter (and the servo in angle mode) ramps from its last value to the
new frame's d_r_des at <= reference_rate_limit. The dirty-derivative state of Phi12
restarts in the new frame (Phi12 changes sign and scale with the frame).

Inner loop details (2.6): the command filter (second order, wn_c = 40 rad/s, zeta = 1,
discretised exactly for a held input) turns the rate-limited, travel-limited d_r_des into the
reference r, r_dot, r_ddot that the backstepping tracks (z1 = d_r - r); Phi12 (eq 36,
generalised: ``Phi12 = -sigma*(V*D/L)*(tan d_r - tan r)/(d_r - r)``, = eq 36 for D = V*cos psi)
is differentiated by a dirty derivative (tau = 0.02 s); e1_ddot in alpha_dot is the model value
``-K0*e1 - K1*e1_dot - Phi12*z1``. U_r is limited to the actuator torque. Va decreases
for exact derivatives of d_r_des; the filter's lag (2*zeta/wn_c = 50 ms) leaves a residual
~Phi12*e1_dot*(r - d_r_des) in Va_dot (small, quantified in the tests).

Yaw-rate model matching [proposed here; not in the paper or docs/equations.md]:
``d_r_des += k_r*(r - psi_dot_des)`` with r the measured (gyro) yaw rate, psi_dot_des the
outer loop's yaw rate and k_r = ``yaw_rate_gain`` = 0.5 s (the value of the nominal front
controller's model-matching loop, ftc_controller.front_nominal). Why: the design model
(non-slipping tyres, eq 4) has no yaw or sideslip dynamics, but the Table 1 car at 16.7 m/s
has single-track poles at -2.7 and -9.4 rad/s, next to the outer loop's 2 rad/s, and a
rear-steer -> lateral-acceleration zero at +8 rad/s. Because eq 27 uses the MEASURED front
angle, the rear axle also cancels whatever the front controller adds beyond the kinematic
demand, its yaw damping included; with k_r = 0 (the paper's outer loop) the rear steering
makes the tracking on the 4WS4WD plant WORSE than no rear steering, with or without the fault
(fault-free, front stand-in kf = 0.5: 0.45 m without, 0.76 m with k_r = 0, 0.39 m with
k_r = 0.5; fault figures in the tests' module docstring). On the
design model r - psi_dot_des = -(V/L)*(tan d_r - tan d_r_des), so the term vanishes when the
rear angle is on the paper's reference and eqs 18-27 and the Va result are unchanged there;
omit ``yaw_rate`` in :meth:`RearSteerController.step` (or set k_r = 0) for the paper's law.

Bumpless start (4.2 item 13): before :meth:`RearSteerController.activate` the output is idle:
``idle='angle'`` (default, recommended for the node) commands the rear angle servo to 0 rad
(RearSteerCommand ANGLE, active false); ``idle='torque'`` drives the torque-mode axle with
the PD law ``U_r = -idle_kp*d_r - idle_kd*d_r_dot``. At activation the command filter starts
from the measured (d_r, d_r_dot) and its input from d_r; d_r_des reaches the filter through
a rate limiter (0.5 rad/s, 2.4) that stays on until the limited signal has caught up with
d_r_des (``rate_limit_mode='activation'``), so U_r starts near 0 instead of jumping to
J_r*wn_c^2*d_r_des. ``'always'`` keeps the limiter on; with a weak nominal front controller
(kf = 0.15) the rate saturation then adds enough phase lag to make the faulty car spin
(tests' module docstring).

Discretisation (10 ms control period, U_r held over the period by the plant). The actuator
loop of the corrected law is z1_dot = -c1*z1 + z2, z2_dot = -(K2/K4)*z1 - K3*z2, i.e.
s^2 + 60*s + 1200 (poles -30 +- 17j rad/s); sampled at 10 ms with the ZOH plant (J_r = 1,
B_r = 20, B_r*d_r_dot sampled) its discrete poles have |z| = 0.71 (-34 +- 19j rad/s
equivalent): stable, so the proposed gains are kept at 10 ms. The command filter is exact
(held input) and the dirty derivative exact for a first-order hold (|z| = e^-0.5). The
closed-loop check on the 4WS4WD plant is in the tests: torque mode works at 10 ms with these
gains. ``actuation='angle'`` sends d_r_des (after the activation ramp) to the plant's rear
angle servo instead (no U_r, no inner loop; works as well on the plant).
The printed law (43) (``rear_law='paper'``) adds Phi12*e1_dot [m^2/(s^3 rad)] to an angular
acceleration: ~150 rad/s^2 at e1_dot = 1 m/s, it drives the rear axle into its stops on the
plant (kept for reproduction only).

Inputs the node needs: pose (X, Y, heading) and body velocities (vx, vy) of the CG, e.g.
vy = vx*tan(sideslip_hat) from the observer (vy = 0 makes chi the heading, ~1 deg error in a
DLC); measured front and rear road-wheel angles, the rear rate and the yaw rate (gyro, for
the model-matching term). Output fields map onto
``ftc_msgs/RearSteerCommand`` (control_mode, active, reference_angle, reference_rate,
actuator_torque); for the plant: ``PlantInputs(rear_torque_mode=(mode == 'torque'),
rear_steer_torque=actuator_torque, rear_steer=reference_angle)``.

Pure Python (numpy/scipy); no ROS imports.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, Callable, NamedTuple, Optional, Protocol

from ftc_common.paths import Path, Projection
import numpy as np
import scipy.linalg
from ftc_common.params import param

#: Frames of 2.5: 'XY' (paper's OXYZ, control Y) and 'YX' (swapped by T of eq 28, control X).
FRAMES = ('XY', 'YX')
REAR_LAWS = ('corrected', 'paper')
ACTUATIONS = ('torque', 'angle')
IDLE_MODES = ('angle', 'torque')
REFERENCE_ACCELERATIONS = ('exact', 'approx')
RATE_LIMIT_MODES = ('activation', 'always')

#: |Dd_r| below which Phi12 of eq 36 takes its limit form [rad] (docs/equations.md 2.6).
PHI12_LIMIT_THRESHOLD = 1e-6
#: Floor of the graph divisor |cos theta| (frame 'XY') or |sin theta| ('YX') of a
#: :class:`PathGraph` [-]: the path is taken at most 84 deg from the abscissa axis (the frame
#: rule keeps it >= sin(pi/4 - h_sw) = 0.64 at the foot point; the floor acts only in a forced
#: frame or far off a tight curve).
PATH_SLOPE_FLOOR = 0.1
#: Absolute floor of |D| in :func:`outer_loop` [m/s] (what is left with min_denominator_ratio 0).
DENOMINATOR_FLOOR = 1e-6

GraphValue = tuple[float, float, float]          # (g, dg/da, d2g/da2) at the abscissa a
GraphFunction = Callable[[float], Any]           # a -> (g, g', g'')


# --- flatness (2.3) ----------------------------------------------------------------------------

def flat_heading(y_dot: float, speed: float) -> float:
    """
    Heading from the flat output's rate, eq 11: psi = arcsin(Y_dot/V_G) = phi2(Y_dot).

    Valid for |psi| < pi/2 (docs/equations.md 2.3); |Y_dot| > V_G is clipped to +-pi/2. V_G <= 0
    raises ValueError (the heading of a car at rest is not a function of Y_dot; the division
    would be by 0).
    """
    if not speed > 0.0:
        raise ValueError(f'flat_heading needs V_G > 0, got {speed!r}')
    return math.asin(max(-1.0, min(1.0, y_dot / speed)))


def flat_virtual_input(y_dot: float, y_ddot: float, speed: float, wheelbase: float) -> float:
    """
    Virtual input u_virt = tan(d_f) - tan(d_r) from (Y_dot, Y_ddot), eqs 14-17 (phi3).

    u_virt = L*Y_ddot / (V_G^2*cos(arcsin(Y_dot/V_G))) = L*Y_ddot/(V_G*sqrt(V_G^2 - Y_dot^2))
    (eq 17; the paper's "u1", renamed, docs/equations.md 4.2 item 2). Valid for |psi| < pi/2:
    at |Y_dot| >= V_G (psi = +-pi/2, the singularity the frame swap of 2.5 avoids) or V_G = 0
    the divisor V_G*sqrt(V_G^2 - Y_dot^2) is 0 and ValueError is raised instead.
    """
    divisor = speed * math.sqrt(max(speed * speed - y_dot * y_dot, 0.0))
    if not divisor > 0.0:
        raise ValueError(f'flat_virtual_input is singular at Y_dot = {y_dot!r}, V_G = {speed!r} '
                         '(|psi| = pi/2 or V_G = 0; use the swapped frame of 2.5)')
    return wheelbase * y_ddot / divisor


def ground_velocity(heading: float, vx: float, vy: float) -> tuple[float, float]:
    """CG velocity (X_dot, Y_dot) [m/s] in the map frame from the body velocities (vx, vy)."""
    c, s = math.cos(heading), math.sin(heading)
    return vx * c - vy * s, vx * s + vy * c


# --- reference graphs (2.4 spatial parametrisation, 2.5 frames) ------------------------------

class GraphReference(Protocol):
    """
    A reference path written as b = g(a) in a frame (see the module docstring).

    Optional: ``tangent_heading(x, y) -> theta`` [rad], the path heading next to the vehicle
    (:class:`PathGraph` has it); the controller then chooses the frame from the path heading
    (2.5, module docstring), otherwise from the vehicle's course.
    """

    def supports(self, frame: str) -> bool:
        """True if :meth:`graph` can be evaluated in ``frame``."""

    def graph(self, frame: str, x: float, y: float) -> GraphValue:
        """(g, g', g'') at the vehicle's abscissa (x in 'XY', y in 'YX')."""

    def reset(self) -> None:
        """Forget any search state (e.g. the arc-length hint)."""


class FunctionGraph:
    """
    Reference given by analytic graphs, e.g. ``FunctionGraph(dlc_reference)``.

    ``xy``: X -> (Y, dY/dX, d2Y/dX2) [m, -, 1/m]; ``yx`` (optional): Y -> (X, dX/dY, d2X/dY2)
    for the swapped frame. Without ``yx`` the controller stays in frame 'XY'.
    """

    def __init__(self, xy: GraphFunction, yx: Optional[GraphFunction] = None) -> None:
        self._xy = xy
        self._yx = yx

    def supports(self, frame: str) -> bool:
        """Frame 'XY' always; 'YX' only with the ``yx`` callable."""
        return frame == 'XY' or self._yx is not None

    def graph(self, frame: str, x: float, y: float) -> GraphValue:
        """Evaluate the graph of ``frame`` at the vehicle's abscissa."""
        if frame == 'XY':
            g, g1, g2 = self._xy(x)
        else:
            if self._yx is None:
                raise ValueError("FunctionGraph without a 'yx' callable has no frame 'YX'")
            g, g1, g2 = self._yx(y)
        return float(g), float(g1), float(g2)

    def reset(self) -> None:
        """Nothing to forget."""


class PathGraph:
    """
    Local graph of a :class:`ftc_common.paths.Path` at the vehicle's abscissa (any path).

    Foot point: the vehicle's foot point on the path is tracked from period to period
    (``Path.project`` started from the previous one, as ``vehicle_sim`` does), so the branch
    next to the vehicle is followed on closed and self-overlapping paths. The first call
    starts from ``s_hint`` if given (e.g. to pick a turn of a multi-turn circle); otherwise it
    prefers the branch through the path's START when that one is as near (within
    :attr:`_TIE` = 0.1 m) as the global nearest point: runs start at s = 0, and on a closed
    path (a full circle) the start and the end (followed by the straight extension along the
    end tangent) are the same point, so the global nearest-knot search alone is a coin toss
    decided by rounding and sensor noise (the two branches differ by ~x^2/(2R) there, 2e-6 m
    at 1.3 cm before the start of an R = 40 m circle; 0.1 m leaves a margin for position
    noise, and a start branch farther off than that is not the car's).
    :meth:`tangent_heading` gives the path heading at the foot point; the controller chooses
    the frame with it (2.5, module docstring).

    Graph point: the point r(s*) with the vehicle's abscissa (x_p(s*) = X in frame 'XY',
    y_p(s*) = Y in 'YX') is found by Newton on s, ``s <- s - (x_p(s) - X)/cos theta(s)``,
    started at the foot point. Then 'XY': g = y_p, g' = tan theta, g'' = rho/cos^3 theta;
    'YX': g = x_p, g' = cot theta, g'' = -rho/sin^3 theta (theta tangent heading, rho
    curvature at s*). This is exact (to the path's interpolation, < 1e-9 m) wherever the path
    is locally a graph over the abscissa, which the frame rule ensures: with the frame chosen
    from the path heading at the foot point, |cos theta| (XY) or |sin theta| (YX) is >=
    sin(pi/4 - h_sw) = 0.64 there.

    Guards (the quantities stay finite in any frame, whatever the vehicle does): where the
    Newton iteration cannot find the graph point (the path is perpendicular to the abscissa
    there, or no convergence), the graph is the path's tangent line at the foot point
    (first order: the exact graph's value and slope at the foot point); and the divisor
    cos theta (XY) or sin theta (YX) is floored at :data:`PATH_SLOPE_FLOOR` (sign kept), i.e.
    the path is taken at most 84 deg from the abscissa axis (|g'| <= 10,
    |g''| <= 1000*|rho|). Neither acts near a followed path with the frame swap on; they act
    when the frame is forced ('XY' with ``frame_swap=False``) on a path that turns across the
    axis, or far off a tight curve.
    """

    _TOL = 1e-9       # [m] abscissa residual accepted
    _MAX_ITER = 20
    _MAX_STEP = 5.0   # [m] per Newton step
    _TIE = 0.1        # [m] first call: the start branch wins if it is this close to the nearest

    def __init__(self, path: Path, s_hint: Optional[float] = None) -> None:
        self.path = path
        self._s_hint = s_hint
        self.reset()

    def supports(self, frame: str) -> bool:
        """Both frames."""
        return frame in FRAMES

    def reset(self) -> None:
        """Back to the constructor's hint (None: the next call searches, preferring the start)."""
        self._s: Optional[float] = self._s_hint
        self._foot: Optional[Projection] = None
        self._foot_xy: Optional[tuple[float, float]] = None

    @property
    def s(self) -> Optional[float]:
        """Arc length [m] of the last graph point (None before the first call)."""
        return self._s

    @property
    def foot_s(self) -> Optional[float]:
        """Arc length [m] of the last foot point (None before the first call)."""
        return None if self._foot is None else self._foot.s

    def foot_point(self, x: float, y: float) -> Projection:
        """Foot point of (x, y) on the path, tracked from the previous call (class docstring)."""
        if self._foot is not None and self._foot_xy == (x, y):
            return self._foot             # asked twice in a period (tangent_heading, graph)
        path = self.path
        if self._foot is not None:
            foot = path.project(x, y, s_hint=self._foot.s)
        elif self._s_hint is not None:
            foot = path.project(x, y, s_hint=self._s_hint)
        else:
            foot = path.project(x, y)
            start = path.project(x, y, s_hint=0.0)
            if abs(start.lateral_offset) <= abs(foot.lateral_offset) + self._TIE:
                foot = start
        self._foot, self._foot_xy = foot, (x, y)
        return foot

    def tangent_heading(self, x: float, y: float) -> float:
        """Path heading theta [rad] at the foot point of (x, y): what the frame rule reads."""
        return self.foot_point(x, y).heading

    def graph(self, frame: str, x: float, y: float) -> GraphValue:
        """(g, g', g'') of the path in ``frame`` at the vehicle's abscissa (always finite)."""
        path = self.path
        foot = self.foot_point(x, y)
        along_x = frame == 'XY'
        target = x if along_x else y
        s = foot.s
        found = False
        for _ in range(self._MAX_ITER):
            px, py, th = path.pose_at(s)
            slope = math.cos(th) if along_x else math.sin(th)
            if abs(slope) < PATH_SLOPE_FLOOR:   # path (nearly) perpendicular to the abscissa
                break                            # here: no well-conditioned graph point
            residual = (px if along_x else py) - target
            step = max(-self._MAX_STEP, min(self._MAX_STEP, residual / slope))
            s -= step
            if abs(residual) < self._TOL:
                found = True
                break
        if found:
            px, py, th = path.pose_at(s)
            rho = path.curvature_at(s)
            found = abs(math.cos(th) if along_x else math.sin(th)) >= PATH_SLOPE_FLOOR
        if found:
            self._s = s
            c, sn = math.cos(th), math.sin(th)
            if along_x:
                return py, sn / c, rho / c ** 3
            return px, c / sn, -rho / sn ** 3
        # Fallback: the tangent line at the foot point, its slope floored (class docstring).
        self._s = foot.s
        c, sn, rho = math.cos(foot.heading), math.sin(foot.heading), foot.curvature
        if along_x:
            c = math.copysign(max(abs(c), PATH_SLOPE_FLOOR), c)
            return foot.y_ref + sn / c * (x - foot.x_ref), sn / c, rho / c ** 3
        sn = math.copysign(max(abs(sn), PATH_SLOPE_FLOOR), sn)
        return foot.x_ref + c / sn * (y - foot.y_ref), c / sn, -rho / sn ** 3


def as_graph_reference(reference: Any) -> GraphReference:
    """Wrap a Path (-> PathGraph) or a callable X -> (Y, Y', Y'') (-> FunctionGraph)."""
    if isinstance(reference, Path):
        return PathGraph(reference)
    if hasattr(reference, 'graph') and hasattr(reference, 'supports'):
        return reference
    if callable(reference):
        return FunctionGraph(reference)
    raise TypeError(f'unsupported rear-steer reference {reference!r}: expected a Path, a '
                    'callable X -> (Y, dY/dX, d2Y/dX2) or a GraphReference')


# --- outer loop (2.4, 2.5) ---------------------------------------------------------------------

class FrameState(NamedTuple):
    """Vehicle state written in a frame: abscissa a, ordinate b and their rates."""

    a: float
    b: float
    a_dot: float
    b_dot: float
    sigma: float   # +1 in 'XY', -1 in 'YX' (psi_dot = sigma * frame yaw rate)


def frame_state(frame: str, x: float, y: float, x_dot: float, y_dot: float) -> FrameState:
    """Apply T of eq 28 (frame 'YX') or the identity (frame 'XY')."""
    if frame == 'XY':
        return FrameState(x, y, x_dot, y_dot, 1.0)
    if frame == 'YX':
        return FrameState(y, x, y_dot, x_dot, -1.0)
    raise ValueError(f'unknown frame {frame!r}; allowed: {FRAMES}')


class OuterLoop(NamedTuple):
    """One evaluation of the outer loop (eqs 18-27 / 29') in a frame."""

    e1: float               # [m] g(a) - b (eq 18; Y_ref - Y in frame 'XY')
    e1_dot: float           # [m/s] g'*a_dot - b_dot
    v: float                # [m/s^2] v_Y of eq 24 (v_X of eq 29 in 'YX'): demanded b_ddot
    denominator: float      # [m/s] D = a_dot + g'*b_dot ('exact') or a_dot ('approx')
    yaw_rate: float         # [rad/s] psi_dot_des (map frame, CCW positive)
    tan_rear: float         # [-] tan(d_r_des) before any limit
    rear_angle: float       # [rad] d_r_des = arctan(tan_rear), not limited


def outer_loop(fs: FrameState, g: GraphValue, d_f: float, speed: float, wheelbase: float,
               K0: float, K1: float, exact: bool = True, min_denominator: float = 0.0
               ) -> OuterLoop:
    """
    Rear-angle reference of the outer loop, eqs 18-27 (frame 'XY') and 29' (frame 'YX').

    e1 = g(a) - b, e1_dot = g'*a_dot - b_dot (eq 18 with the spatial reference of 2.4);
    frame yaw rate r_f = (K0*e1 + K1*e1_dot + g''*a_dot^2)/D with D = a_dot + g'*b_dot
    (exact Y_ref_ddot, default) or D = a_dot (2.4's approximation, i.e. eq 27 verbatim with
    X_dot = a_dot); psi_dot_des = sigma*r_f; kinematic model (eq 4):
    tan(d_r_des) = tan(d_f) - L*psi_dot_des/V_G. In frame 'XY' with D = X_dot this is eq 27,
    in 'YX' eq 29'. ``v`` = a_dot*r_f is the demanded b_ddot (v_Y of eq 24). |D| is floored
    at ``min_denominator`` (sign kept) near the singularity of Remark 1, and never below
    :data:`DENOMINATOR_FLOOR`: D vanishes when the vehicle moves perpendicular to the path
    (exact) or to the abscissa axis (approx), so with ``min_denominator = 0`` an exact 0 would
    otherwise divide. ``speed`` (V_G) must be > 0 (ValueError; the controller evaluates the
    law only from ``min_speed`` on).
    """
    if not speed > 0.0:
        raise ValueError(f'outer_loop needs V_G > 0, got {speed!r}')
    a_dot, b_dot = fs.a_dot, fs.b_dot
    gv, g1, g2 = g
    e1 = gv - fs.b
    e1_dot = g1 * a_dot - b_dot
    denominator = a_dot + g1 * b_dot if exact else a_dot
    floor = max(min_denominator, DENOMINATOR_FLOOR)
    if abs(denominator) < floor:
        denominator = math.copysign(floor, denominator)
    numerator = K0 * e1 + K1 * e1_dot + g2 * a_dot * a_dot
    r_f = numerator / denominator
    yaw_rate = fs.sigma * r_f
    tan_rear = math.tan(d_f) - wheelbase * yaw_rate / speed
    return OuterLoop(e1, e1_dot, a_dot * r_f, denominator, yaw_rate, tan_rear,
                     math.atan(tan_rear))


def phi12(sigma: float, speed: float, denominator: float, wheelbase: float, d_r: float,
          d_r_ref: float) -> float:
    """
    Phi12 of eq 36 [m/(s^2 rad)]: e1_ddot = -K0*e1 - K1*e1_dot - Phi12*(d_r - d_r_ref).

    Generalised to the frame and the exact reference: Phi12 = -sigma*(V*D/L)*(tan d_r -
    tan d_r_ref)/(d_r - d_r_ref); with D = V*cos(psi), sigma = 1 it is eq 36,
    -(V^2/L)*cos(psi)*(tan d_r - tan d_r_des)/Dd_r. Limit -sigma*(V*D/L)/cos^2(d_r_ref)
    for |Dd_r| < 1e-6 rad.
    """
    delta = d_r - d_r_ref
    gain = -sigma * speed * denominator / wheelbase
    if abs(delta) < PHI12_LIMIT_THRESHOLD:
        return gain / math.cos(d_r_ref) ** 2
    return gain * (math.tan(d_r) - math.tan(d_r_ref)) / delta


class FrameSelector:
    """
    Frame rule of 2.5 with hysteresis (eqs 28-30, C3-C6) on a direction angle chi.

    Frame 'XY' while |cos chi| >= |sin chi| (C3, C4) at start; then XY -> YX when
    |sin chi| > sin(pi/4 + h_sw), YX -> XY when |cos chi| > sin(pi/4 + h_sw). The controller
    passes the path heading at the foot point for a path reference (the graph's slope is
    then |tan| <= tan(pi/4 + h_sw) = 1.19 where the vehicle is) and the course of eq 26
    otherwise (module docstring, frame swap).
    """

    def __init__(self, hysteresis: float) -> None:
        self._threshold = math.sin(math.pi / 4.0 + hysteresis)
        self.frame: Optional[str] = None

    def reset(self) -> None:
        """Forget the frame (the next update picks one without hysteresis)."""
        self.frame = None

    def update(self, course: float, allow_swap: bool = True) -> str:
        """Frame for the direction chi [rad]: path heading, or course atan2(Y_dot, X_dot)."""
        c, s = abs(math.cos(course)), abs(math.sin(course))
        if not allow_swap:
            self.frame = 'XY'
        elif self.frame is None:
            self.frame = 'XY' if c >= s else 'YX'
        elif self.frame == 'XY' and s > self._threshold:
            self.frame = 'YX'
        elif self.frame == 'YX' and c > self._threshold:
            self.frame = 'XY'
        return self.frame


# --- inner loop (2.6) --------------------------------------------------------------------------

class CommandFilter:
    """
    Second-order command filter r_ddot = wn^2*(u - r) - 2*zeta*wn*r_dot (docs/equations.md 2.6).

    Gives the reference, its rate and its acceleration for a piecewise-constant input u
    (held over ``period``); the state update is the exact discretisation (matrix exponential),
    so it is stable for any wn*period.
    """

    def __init__(self, wn: float, zeta: float, period: float) -> None:
        self.wn, self.zeta, self.period = wn, zeta, period
        a = np.array([[0.0, 1.0, 0.0], [-wn * wn, -2.0 * zeta * wn, wn * wn], [0.0, 0.0, 0.0]])
        m = scipy.linalg.expm(a * period)
        self._ad = m[:2, :2]
        self._bd = m[:2, 2]
        self.value = 0.0
        self.rate = 0.0

    def reset(self, value: float = 0.0, rate: float = 0.0) -> None:
        """Set the state (value [rad], rate [rad/s])."""
        self.value, self.rate = float(value), float(rate)

    def acceleration(self, u: float) -> float:
        """r_ddot at the current state for the input u."""
        return self.wn * self.wn * (u - self.value) - 2.0 * self.zeta * self.wn * self.rate

    def advance(self, u: float) -> None:
        """Hold u over one period."""
        ad, bd = self._ad, self._bd
        value = ad[0, 0] * self.value + ad[0, 1] * self.rate + bd[0] * u
        rate = ad[1, 0] * self.value + ad[1, 1] * self.rate + bd[1] * u
        self.value, self.rate = value, rate


class DirtyDerivative:
    """
    First-order dirty derivative y = s/(tau*s + 1) * x, discretised for a first-order hold.

    Internal state w (a low-pass of x, exact for x linear between samples); output
    (x - w)/tau, so a sampled ramp gives exactly its slope once the transient (tau) is over.
    Used for Phi12_dot (2.6).
    """

    def __init__(self, tau: float, period: float) -> None:
        self.tau = tau
        self._decay = math.exp(-period / tau)
        self._ramp = 1.0 - tau / period * (1.0 - self._decay)
        self._w: Optional[float] = None
        self._x = 0.0

    def reset(self) -> None:
        """Restart: the next input gives a zero derivative."""
        self._w = None

    def step(self, x: float) -> float:
        """Advance the state from the previous sample to ``x``; the derivative estimate."""
        if self._w is None:
            self._w = x
        else:
            e = self._decay
            self._w = e * self._w + (1.0 - e) * self._x + (x - self._x) * self._ramp
        self._x = x
        return (x - self._w) / self.tau


class InnerLoop(NamedTuple):
    """One evaluation of a backstepping law (2.6)."""

    torque: float       # [N m] U_r before the actuator limit
    z1: float           # [rad] d_r - d_r_ref (Dd_r of eq 31)
    z2: float           # [rad/s] d_r_dot - alpha (corrected) or Dw_r (paper, eq 37)
    alpha: float        # [rad/s] virtual rate (corrected); d_r_ref_dot for 'paper'
    lyapunov: float     # [m^2/s^2] Va (corrected) or V2 of eq 37 (paper, mixed units)


def corrected_backstepping(e1: float, e1_dot: float, d_r: float, d_r_dot: float,
                           ref: float, ref_dot: float, ref_ddot: float, phi: float,
                           phi_dot: float, J_r: float, B_r: float, M_Tr_hat: float,
                           K0: float, K1: float, c1: float, K2: float, K3: float,
                           K4: float) -> InnerLoop:
    """
    Corrected three-step backstepping of 2.6 [fix, default].

    z1 = d_r - d_r_des, alpha = d_r_des_dot - c1*z1 + Phi12*e1_dot/K2, z2 = d_r_dot - alpha,
    alpha_dot = d_r_des_ddot - c1*(d_r_dot - d_r_des_dot) + (Phi12_dot*e1_dot + Phi12*e1_ddot)/K2
    with e1_ddot = -K0*e1 - K1*e1_dot - Phi12*z1 (eqs 21, 41),
    U_r = B_r*d_r_dot + M_Tr_hat + J_r*(alpha_dot - (K2/K4)*z1 - K3*z2);
    Va = V1 + (K2/2)*z1^2 + (K4/2)*z2^2 (V1 of eq 19) and on eqs 6, 39:
    Va_dot = -K1*e1_dot^2 - c1*K2*z1^2 - K3*K4*z2^2.
    """
    z1 = d_r - ref
    alpha = ref_dot - c1 * z1 + phi * e1_dot / K2
    z2 = d_r_dot - alpha
    e1_ddot = -K0 * e1 - K1 * e1_dot - phi * z1
    alpha_dot = (ref_ddot - c1 * (d_r_dot - ref_dot) + (phi_dot * e1_dot + phi * e1_ddot) / K2)
    torque = B_r * d_r_dot + M_Tr_hat + J_r * (alpha_dot - (K2 / K4) * z1 - K3 * z2)
    va = 0.5 * (K0 * e1 * e1 + e1_dot * e1_dot + K2 * z1 * z1 + K4 * z2 * z2)
    return InnerLoop(torque, z1, z2, alpha, va)


def paper_backstepping(e1: float, e1_dot: float, d_r: float, d_r_dot: float, ref: float,
                       ref_dot: float, ref_ddot: float, phi: float, J_r: float, B_r: float,
                       M_Tr_hat: float, K0: float, K2: float, K3: float) -> InnerLoop:
    """
    Printed law (43), rear_law = 'paper' (docs/equations.md 2.6, reconstructed signs).

    U_r = B_r*d_r_dot + J_r*(d_r_des_ddot + Phi12*e1_dot - K2*Dd_r - K3*Dw_r) (+ M_Tr_hat),
    Dd_r = d_r - d_r_des, Dw_r = d_r_dot - d_r_des_dot; V2 of eq 37 (the paper's claim (45)
    that V2_dot <= 0 does not hold: residual Phi12*e1_dot*(Dw_r - Dd_r), 4.2 item 8).
    """
    z1 = d_r - ref
    dw = d_r_dot - ref_dot
    torque = B_r * d_r_dot + M_Tr_hat + J_r * (ref_ddot + phi * e1_dot - K2 * z1 - K3 * dw)
    v2 = 0.5 * (K0 * e1 * e1 + e1_dot * e1_dot + K2 * z1 * z1 + dw * dw)
    return InnerLoop(torque, z1, dw, ref_dot, v2)


# --- the controller ----------------------------------------------------------------------------

@dataclass(frozen=True)
class RearSteerParams:
    """
    Gains, filters, limits and options of the rear-steer FTC (SI units; docs/equations.md 2.4-2.6).

    Defaults: the [fix] forms and [proposed] values of docs/equations.md 2.4-2.6, plus the yaw-rate
    model-matching term (``yaw_rate_gain``, module docstring; 0 = the paper's outer loop).
    ``angle_limit`` and ``torque_limit`` = 0 mean "the vehicle's" rear_steer_max and
    steer_torque_max.
    """

    # [1/s^2] outer loop, eq 19 (wn = 2 rad/s)
    K0: float = param(4.0, "outer-loop gain K0 [1/s^2]", 0.01, 1000.0)
    # [1/s] outer loop, eq 21 (zeta = 1)
    K1: float = param(4.0, "outer-loop gain K1 [1/s]", 0.01, 1000.0)
    # 'corrected' (2.6 [fix]) | 'paper' (eq 43)
    rear_law: str = param('corrected', "inner backstepping law", choices=("corrected", "paper"))
    # [1/s] corrected: z1 gain
    c1: float = param(20.0, "corrected law z1 gain [1/s]", 0.01, 1000.0)
    # [m^2/(s^2 rad^2)] corrected: weight of z1 in Va
    K2: float = param(1000.0, "corrected law weight of z1", 1e-3, 1e7)
    K3: float = param(40.0, "z2 gain of both laws [1/s]", 0.01, 1000.0)  # [1/s] corrected: z2 gain
    # [m^2/rad^2] corrected: weight of z2 in Va
    K4: float = param(2.5, "corrected law weight of z2", 1e-3, 1e7)
    paper_K2: float = 400.0         # [1/s^2] law (43)
    paper_K3: float = 40.0          # [1/s] law (43)
    # [rad/s] command filter natural frequency wn_c
    filter_wn: float = param(40.0, "command filter natural frequency [rad/s]", 0.1, 1000.0)
    filter_zeta: float = 1.0        # [-] command filter damping
    phi_tau: float = 0.02           # [s] dirty-derivative time constant for Phi12_dot
    # [rad/s] on d_r_des (bumpless start, 2.4)
    reference_rate_limit: float = param(
        0.5, "rate limit of the reference at activation [rad/s]", 0.01, 100.0)
    rate_limit_mode: str = 'activation'  # 'activation' (until caught up) | 'always'
    angle_limit: float = 0.0        # [rad] |d_r_des| limit; 0 = vehicle rear_steer_max
    torque_limit: float = 0.0       # [N m] |U_r| limit; 0 = vehicle steer_torque_max
    # active output: 'torque' (U_r, eq 39) | 'angle' (servo)
    actuation: str = param('torque', "active output", choices=("torque", "angle"))
    idle: str = 'angle'             # before activation: 'angle' (servo to 0) | 'torque' (PD)
    idle_kp: float = 400.0          # [N m/rad] idle PD (idle = 'torque')
    idle_kd: float = 20.0           # [N m s/rad] idle PD (with B_r = 20: double pole -20)
    # 'exact' | 'approx' (2.4: Y_ref_ddot ~ Yp''*X_dot^2)
    reference_acceleration: str = param(
        'exact', "reference acceleration", choices=("exact", "approx"))
    # 2.5 frame swap (needs a reference with both frames)
    frame_swap: bool = param(
        True, "swap X and Y near +-90 deg path heading (docs/equations.md 2.5)")
    swap_hysteresis: float = math.radians(5.0)  # [rad] h_sw of 2.5
    min_speed: float = 1.0          # [m/s] below: the law is not evaluated (d_r_des = 0)
    min_denominator_ratio: float = 0.1  # [-] |D| >= ratio*V (|angle to the path| <= 84 deg)
    # [s] k_r of the yaw-rate model-matching term; 0 = paper
    yaw_rate_gain: float = param(
        0.5, "yaw-rate model-matching term [s]; 0 = eq 27 as printed", 0.0, 10.0)

    def __post_init__(self) -> None:
        choices = (('rear_law', REAR_LAWS), ('actuation', ACTUATIONS), ('idle', IDLE_MODES),
                   ('reference_acceleration', REFERENCE_ACCELERATIONS),
                   ('rate_limit_mode', RATE_LIMIT_MODES))
        for name, allowed in choices:
            if getattr(self, name) not in allowed:
                raise ValueError(f'{name} = {getattr(self, name)!r}; allowed: {allowed}')
        positive = ('K0', 'K1', 'c1', 'K2', 'K3', 'K4', 'paper_K2', 'paper_K3', 'filter_wn',
                    'filter_zeta', 'phi_tau', 'reference_rate_limit', 'min_speed')
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        non_negative = ('angle_limit', 'torque_limit', 'idle_kp', 'idle_kd', 'swap_hysteresis',
                        'min_denominator_ratio', 'yaw_rate_gain')
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if self.swap_hysteresis >= math.pi / 4.0:
            raise ValueError('swap_hysteresis must be < pi/4 rad')
        if self.min_denominator_ratio >= 1.0:
            raise ValueError('min_denominator_ratio must be < 1')


@dataclass(frozen=True)
class RearSteerOutput:
    """
    One control period of the rear-steer FTC (fields of ftc_msgs/RearSteerCommand and more).

    mode: 'angle' -> drive the rear angle servo with ``reference_angle``; 'torque' -> drive
    the torque-mode axle with ``actuator_torque`` (PlantInputs.rear_torque_mode = True).
    reference_angle / reference_rate / reference_acceleration: the rear-angle reference the
    actuator follows (torque mode: command-filter outputs r, r_dot, r_ddot; angle mode: the
    angle command, i.e. the rate-limited d_r_des, 0 when idle) [rad, rad/s, rad/s^2].
    desired_angle: the outer-loop d_r_des of eq 27/29' (plus the yaw-rate term) after the
    travel limit, before the rate limit [rad] (computed when idle too). e1, e1_dot [m, m/s],
    frame: outer-loop error in the frame of this step. lyapunov: Va (corrected) or V2
    (paper) [m^2/s^2], 0 when idle. saturated: the travel limit or the torque limit was
    active. held: non-finite inputs (or reference values), the previous output is repeated.
    """

    active: bool
    mode: str
    reference_angle: float
    reference_rate: float
    reference_acceleration: float
    actuator_torque: float
    desired_angle: float
    e1: float
    e1_dot: float
    frame: str
    z1: float = 0.0
    z2: float = 0.0
    phi12: float = 0.0
    lyapunov: float = 0.0
    saturated: bool = False
    held: bool = False


class RearSteerController:
    """
    Outer loop + frame swap + inner loop of seed 001 (see the module docstring).

    ``vehicle_like``: any object with lf, lr (or wheelbase), J_r, B_r, rear_steer_max,
    steer_torque_max and optionally rear_aligning_stiffness (M_Tr_hat = k_sa*d_r), e.g.
    ``ftc_common.vehicle.load_vehicle_params('chen2019')``. ``period``: control period [s]
    (the node graph: 0.01). Call :meth:`activate` when the fault monitor's alarm trips, then
    :meth:`step` once per period.
    """

    def __init__(self, params: RearSteerParams = RearSteerParams(),
                 vehicle_like: Any = None, period: float = 0.01) -> None:
        if vehicle_like is None:
            from ftc_common.vehicle import load_vehicle_params
            vehicle_like = load_vehicle_params('chen2019')
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be > 0 s, got {period!r}')
        wheelbase = getattr(vehicle_like, 'wheelbase', None)
        if wheelbase is None:
            wheelbase = float(vehicle_like.lf) + float(vehicle_like.lr)
        self.wheelbase = float(wheelbase)                        # [m] L
        self.J_r = float(vehicle_like.J_r)                        # [kg m^2]
        self.B_r = float(vehicle_like.B_r)                        # [N m s/rad]
        self.travel = float(vehicle_like.rear_steer_max)          # [rad]
        self.actuator_torque_max = float(vehicle_like.steer_torque_max)   # [N m]
        self.k_sa = float(getattr(vehicle_like, 'rear_aligning_stiffness', 0.0) or 0.0)
        self.period = float(period)
        self._params = params
        self._build()
        self._graph: Optional[GraphReference] = None
        self._graph_source: Any = None
        self.reset()

    # --- configuration ---------------------------------------------------------------------
    @property
    def params(self) -> RearSteerParams:
        """Current parameters."""
        return self._params

    def set_params(self, params: RearSteerParams) -> None:
        """Replace the parameters (filters rebuilt; an active controller restarts bumplessly)."""
        self._params = params
        rate = self._filter.rate
        value = self._filter.value
        self._build()
        self._filter.reset(value, rate)

    def _build(self) -> None:
        p = self._params
        self._filter = CommandFilter(p.filter_wn, p.filter_zeta, self.period)
        self._phi_dot = DirtyDerivative(p.phi_tau, self.period)
        self._frames = FrameSelector(p.swap_hysteresis)
        self.angle_limit = p.angle_limit if p.angle_limit > 0.0 else self.travel
        self.torque_limit = p.torque_limit if p.torque_limit > 0.0 else self.actuator_torque_max

    # --- state -----------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """True after :meth:`activate` (until :meth:`reset`)."""
        return self._active

    @property
    def activation_time(self) -> Optional[float]:
        """Time [s] given to :meth:`activate`, None while idle."""
        return self._t_active

    def reset(self) -> None:
        """Back to idle: filters, frame, reference search and last output cleared."""
        self._active = False
        self._t_active: Optional[float] = None
        self._filter.reset()
        self._phi_dot.reset()
        self._frames.reset()
        self._u_prev = 0.0
        self._ramping = False
        self._last: Optional[RearSteerOutput] = None
        if self._graph is not None:
            self._graph.reset()
        self.invalid_inputs = 0

    def activate(self, t: float, d_r: float, d_r_dot: float) -> None:
        """
        Switch the FTC in (the fault monitor's alarm tripped): bumpless start.

        The command filter starts at the measured rear angle d_r [rad] and rate d_r_dot
        [rad/s], the rate limiter's output at d_r; calling it again while active does nothing.
        """
        if self._active:
            return
        d_r = float(d_r) if math.isfinite(d_r) else 0.0
        d_r_dot = float(d_r_dot) if math.isfinite(d_r_dot) else 0.0
        self._active = True
        self._t_active = float(t)
        self._filter.reset(d_r, d_r_dot)
        self._u_prev = d_r
        self._ramping = True
        self._phi_dot.reset()

    # --- one period ------------------------------------------------------------------------
    def _reference(self, reference: Any) -> GraphReference:
        if reference is not self._graph_source or self._graph is None:
            self._graph = as_graph_reference(reference)
            self._graph_source = reference
        return self._graph

    def step(self, t: float, x: float, y: float, heading: float, vx: float, vy: float,
             d_f: float, d_r: float, d_r_dot: float, reference: Any,
             yaw_rate: Optional[float] = None) -> RearSteerOutput:
        """
        Compute one control period.

        :param t: time [s] (used only for bookkeeping)
        :param x: CG position X [m] (map frame)
        :param y: CG position Y [m]
        :param heading: vehicle heading psi_h [rad], CCW positive
        :param vx: body longitudinal velocity [m/s]
        :param vy: body lateral velocity [m/s] (vx*tan(sideslip); 0 if unknown)
        :param d_f: MEASURED front road-wheel angle [rad] (eq 27)
        :param d_r: measured rear road-wheel angle [rad]
        :param d_r_dot: measured rear steering rate [rad/s]
        :param reference: a :class:`ftc_common.paths.Path`, a callable X -> (Y, Y', Y''), or a
            :class:`GraphReference` (kept between calls while the same object is passed)
        :param yaw_rate: measured yaw rate [rad/s] for the model-matching term; None = off
        :return: the rear-steer command; non-finite inputs repeat the previous output
            (held = True), or the idle output before any valid period
        """
        values = (t, x, y, heading, vx, vy, d_f, d_r, d_r_dot)
        if yaw_rate is not None:
            values += (yaw_rate,)
        if not all(math.isfinite(v) for v in values):
            self.invalid_inputs += 1
            previous = self._last if self._last is not None else self._idle(0.0, 0.0)
            return replace(previous, held=True)
        p = self._params
        graph = self._reference(reference)
        x_dot, y_dot = ground_velocity(heading, vx, vy)
        speed = math.hypot(x_dot, y_dot)
        course = math.atan2(y_dot, x_dot)                        # eq 26, atan2 form
        allow_swap = p.frame_swap and graph.supports('YX')
        previous_frame = self._frames.frame
        # Frame from the PATH heading where the reference has one (2.5, module docstring): the
        # graph's divisor cos/sin is the path's, so choosing it from the course made the graph
        # of a path crossing the abscissa axis singular (ZeroDivisionError) whenever course and
        # path heading differ by ~40 deg or more (large heading error, or a wrong branch).
        tangent = getattr(graph, 'tangent_heading', None)
        direction = course if tangent is None else tangent(x, y)
        frame = self._frames.update(direction, allow_swap)
        if previous_frame is not None and frame != previous_frame:
            self._phi_dot.reset()                                 # Phi12 changes with the frame
            self._ramping = True                                  # bumpless frame transfer
        fs = frame_state(frame, x, y, x_dot, y_dot)
        exact = p.reference_acceleration == 'exact'
        if speed >= p.min_speed:
            g = graph.graph(frame, x, y)
            if not (math.isfinite(g[0]) and math.isfinite(g[1]) and math.isfinite(g[2])):
                # Only a user callable (FunctionGraph) can give this (PathGraph is finite in
                # any frame): treated like a non-finite input, the last output is held.
                self.invalid_inputs += 1
                previous = self._last if self._last is not None else self._idle(0.0, 0.0)
                return replace(previous, held=True)
            outer = outer_loop(fs, g, d_f, speed, self.wheelbase, p.K0, p.K1, exact,
                               p.min_denominator_ratio * speed)
        else:
            outer = OuterLoop(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        raw = outer.rear_angle
        if yaw_rate is not None and p.yaw_rate_gain > 0.0 and speed >= p.min_speed:
            raw += p.yaw_rate_gain * (yaw_rate - outer.yaw_rate)    # model matching
        desired = max(-self.angle_limit, min(self.angle_limit, raw))
        travel_saturated = desired != raw

        if not self._active:
            out = self._idle(d_r, d_r_dot, outer, desired, frame)
            self._last = out
            return out

        # Rate limit (bumpless start, 2.4) then the command filter (2.6).
        max_step = p.reference_rate_limit * self.period
        u_prev = self._u_prev
        if (self._ramping or p.rate_limit_mode == 'always') \
                and abs(desired - u_prev) > max_step:
            u = u_prev + math.copysign(max_step, desired - u_prev)
        else:
            u = desired
            self._ramping = False
        self._u_prev = u
        if p.actuation == 'angle':
            rate = (u - u_prev) / self.period
            out = RearSteerOutput(True, 'angle', u, rate, 0.0, 0.0, desired, outer.e1,
                                  outer.e1_dot, frame, z1=d_r - u, saturated=travel_saturated)
            self._last = out
            return out

        ref, ref_dot = self._filter.value, self._filter.rate
        ref_ddot = self._filter.acceleration(u)
        self._filter.advance(u)
        if speed >= p.min_speed:
            phi = phi12(fs.sigma, speed, outer.denominator, self.wheelbase, d_r, ref)
        else:
            phi = 0.0
        phi_dot = self._phi_dot.step(phi)
        m_hat = self.k_sa * d_r
        if p.rear_law == 'corrected':
            inner = corrected_backstepping(outer.e1, outer.e1_dot, d_r, d_r_dot, ref, ref_dot,
                                           ref_ddot, phi, phi_dot, self.J_r, self.B_r, m_hat,
                                           p.K0, p.K1, p.c1, p.K2, p.K3, p.K4)
        else:
            inner = paper_backstepping(outer.e1, outer.e1_dot, d_r, d_r_dot, ref, ref_dot,
                                       ref_ddot, phi, self.J_r, self.B_r, m_hat, p.K0,
                                       p.paper_K2, p.paper_K3)
        torque = max(-self.torque_limit, min(self.torque_limit, inner.torque))
        out = RearSteerOutput(True, 'torque', ref, ref_dot, ref_ddot, torque, desired, outer.e1,
                              outer.e1_dot, frame, z1=inner.z1, z2=inner.z2, phi12=phi,
                              lyapunov=inner.lyapunov,
                              saturated=travel_saturated or torque != inner.torque)
        self._last = out
        return out

    def _idle(self, d_r: float, d_r_dot: float, outer: Optional[OuterLoop] = None,
              desired: float = 0.0, frame: str = 'XY') -> RearSteerOutput:
        p = self._params
        e1 = outer.e1 if outer is not None else 0.0
        e1_dot = outer.e1_dot if outer is not None else 0.0
        if p.idle == 'angle':
            return RearSteerOutput(False, 'angle', 0.0, 0.0, 0.0, 0.0, desired, e1, e1_dot,
                                   frame)
        raw = -p.idle_kp * d_r - p.idle_kd * d_r_dot + self.k_sa * d_r
        torque = max(-self.torque_limit, min(self.torque_limit, raw))
        return RearSteerOutput(False, 'torque', 0.0, 0.0, 0.0, torque, desired, e1, e1_dot,
                               frame, z1=d_r, saturated=torque != raw)


__all__ = ['ACTUATIONS', 'CommandFilter', 'DirtyDerivative', 'FRAMES', 'FrameSelector',
           'FrameState', 'FunctionGraph', 'GraphReference', 'IDLE_MODES', 'InnerLoop',
           'OuterLoop', 'PathGraph', 'RATE_LIMIT_MODES', 'REAR_LAWS', 'REFERENCE_ACCELERATIONS',
           'RearSteerController', 'RearSteerOutput', 'RearSteerParams', 'as_graph_reference',
           'corrected_backstepping', 'flat_heading', 'flat_virtual_input', 'frame_state',
           'ground_velocity', 'outer_loop', 'paper_backstepping', 'phi12']
