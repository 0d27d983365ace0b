"""
Nominal front-steering controller of seed 001 (docs/equations.md 2.7), flatness-based.

Haddad et al. (2014) assume "a nominal control strategy previously designed for the
front-wheel steering system" and do not give it. docs/equations.md 2.7 proposes the outer-loop law
of 2.4 with the rear angle held at zero: the lateral position Y is a flat output of the
kinematic subsystem (eq 6), so with the virtual input u_virt = tan(d_f) - tan(d_r) (eq 14)

    Y_ddot = V_G^2*cos(psi)*u_virt/L                                         (15)
    v_Y    = K0*e1 + K1*e1_dot + Y_ref_ddot ,  e1 = Y_ref - Y                (18, 24)
    d_f_des = arctan( L*v_Y / (V_G*X_dot) )                      (27 with d_r = 0, 2.7)

which makes e1_ddot + K1*e1_dot + K0*e1 = 0 on the kinematic model (eq 4 rows 1-3), i.e.
V1 = K0*e1^2/2 + e1_dot^2/2 of eq 19 decreases as -K1*e1_dot^2 (eq 23, LaSalle, 2.4 [fix]).

Inputs and forms (the defaults are the docs/equations.md [fix]/[proposed] forms):

* V_G = sqrt(X_dot^2 + Y_dot^2) (eq 25) and psi = atan2(Y_dot, X_dot) (eq 26 [fix]) are the
  ground speed and the COURSE angle from the global velocity, X_dot = vx*cos(h) - vy*sin(h),
  Y_dot = vx*sin(h) + vy*cos(h) (h = heading, vx, vy body velocities). The kinematic model
  has no sideslip, so course = heading there; on a real car pass vy (GNSS velocity or an
  observer's sideslip estimate, vy = vx*tan(beta_hat)), or vy = 0 to use the heading.
  With atan2, (X_dot^2 + Y_dot^2)*cos(psi) = V_G*X_dot exactly. ``heading_form='arctan'``
  keeps the paper-literal psi = arctan(Y_dot/X_dot), whose cos is never negative, so the law
  steers the wrong way when driving towards -X (2.4 [fix], 4.2 item 5).
* Reference as a function Y_ref = Yp(X) (:data:`SpatialReference`, e.g.
  ``ftc_common.paths.dlc_reference``), evaluated at the vehicle's current X (2.4 [proposed],
  spatial parametrisation, because V_G is constant and X is not controlled):
  Y_ref_dot = Yp'(X)*X_dot, Y_ref_ddot ~ Yp''(X)*X_dot^2 (``spatial_form='approx'``, the 2.4
  default). The neglected term Yp'(X)*X_ddot depends on the steering itself
  (X_ddot = -Y_dot*psi_dot); ``spatial_form='exact'`` solves for it, which only changes the
  denominator: d_f_des = arctan( L*v_Y / (V_G^2*(cos(psi) + Yp'(X)*sin(psi))) ), exact
  e1 dynamics on the kinematic model for any Yp (the approx form leaves a forcing of order
  Yp'^2*Yp''*X_dot^2, ~4 % of the lateral acceleration on the double lane change).
  Singular where the denominator vanishes (psi -> +-pi/2, the frame swap of 2.5 is not
  done here): its magnitude is floored at ``min_cos``*V_G^2 (sign kept, ``singular`` set).
* Reference as a path projection (``ftc_common.paths.Projection``, the generalisation to any
  path, documented here, not in the paper): the same law written in the path's Serret-Frenet
  frame (docs/equations.md 1.3), with the lateral offset e (> 0 left) as "Y" and the foot point
  as the reference: e1 = -e, e1_dot = -e_dot = -V_G*sin(psi_c) (eq 9 with the course error
  psi_c = course - path tangent), and the curvature term
  Y_ref_ddot := rho*V_G^2*cos(psi_c)^2/(1 - rho*e) (what the frame rotation adds to e_ddot),
  d_f_des = arctan( L*v_Y / (V_G^2*cos(psi_c)) ). Exact on the kinematic model
  (e_ddot + K1*e_dot + K0*e = 0); for a straight path along X it is the Y(X) law with
  Yp = 0; 1 - rho*e is floored at 0.2 as in ftc_common.paths.

Model-matching yaw-rate loop [proposed here, not in the paper or docs/equations.md]: the design
model is kinematic (non-slipping tyres, psi_dot = V_G*tan(d_f)/L, eq 4 row 3). On a car with
tyre slip, the CG lateral position has poorly damped zero dynamics (with the lateral
acceleration held, the yaw mode has wn = sqrt(L*Cr/Iz) = 8.4 rad/s and zeta = 0.25 at
16.7 m/s for the seed-000 vehicle), and the bare law leaves the lane in the FAULT-FREE double
lane change (K0 = K1 = 4, exact course: at 3.15 s, sideslip 22 deg; heading only: at 5.0 s).
So the commanded angle is

    d_f_cmd = d_f_des + k_r*( V_G*tan(d_f_des)/L - r )       (r = measured yaw rate)

which makes the real yaw rate follow the one the kinematic model assumes; ``yaw_rate_gain``
k_r = 0 gives the bare 2.7 law.

Gains (2.4 proposes K0 = 4 1/s^2, K1 = 4 1/s; tuned here, measured on the plant, double lane
change at 60 km/h with the exact course): K0 = 16 1/s^2, K1 = 8 1/s (wn = 4 rad/s,
zeta = 1) and k_r = 0.5 s. Max |e| fault-free: 0.20 m (K0 = K1 = 4 with k_r = 0.5: 0.45 m,
too close to the 0.5 m detection threshold of 2.2). With vy = 0 (heading as the course) the
same gains give 0.37 m; k_r >= 0.8 then destabilises the steady-state circle.

Output: the plant's front steering is an angle servo, so the command is the angle d_f_cmd
(clipped to +-steer_limit). A second-order command filter (wn, zeta = 1, docs/equations.md 2.6
[proposed], exact ZOH discretisation) supplies its filtered value, rate and acceleration;
the rate is published as ``front_steer_rate`` and all three feed the torque law of 2.7 for a
torque-driven front actuator (``front_steer_torque``, computed when the measured front
angle and rate are given):

    U_f = B_f*d_f_dot + J_f*( d_f_des_ddot - Kf2*(d_f - d_f_des) - Kf3*(d_f_dot - d_f_des_dot) )

with Kf2 = 400 1/s^2, Kf3 = 40 1/s (2.7 [proposed]).

Conventions (docs/equations.md section 0): ISO angles (left positive), e > 0 left of the path,
curvature > 0 turning left. Pure Python (numpy/scipy), no ROS.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
import math
from typing import Any, Optional, Union

from ftc_common.paths import Projection
import numpy as np
from numpy.typing import NDArray
import scipy.linalg
from ftc_common.params import param

FloatArray = NDArray[np.float64]

#: Y_ref(X) -> (Y_ref, dY_ref/dX, d2Y_ref/dX2) [m, -, 1/m], e.g. ftc_common.paths.dlc_reference.
SpatialReference = Callable[[float], tuple[Any, Any, Any]]
Reference = Union[SpatialReference, Projection]

HEADING_FORMS = ('atan2', 'arctan')
SPATIAL_FORMS = ('approx', 'exact')
#: Floor of 1 - rho*e in the Frenet form (same as ftc_common.paths' projection).
MIN_FRENET_DENOM = 0.2


@dataclass(frozen=True)
class FrontNominalParams:
    """
    Gains, options and limits of the nominal front controller (SI units, docs/equations.md 2.4, 2.7).

    ``heading_form``: 'atan2' (eq 26 [fix], default) | 'arctan' (eq 26 as printed).
    ``spatial_form``: 'approx' (2.4 [proposed]: Y_ref_ddot = Yp''*X_dot^2, default) |
    'exact' (also Yp'*X_ddot, module docstring). Both only matter for a Y(X) reference.
    """

    # [1/s^2] K0 of eq 19/24 (2.4 proposes 4; module docstring)
    k0: float = param(
        16.0, "K0 of eq 24 [1/s^2]", 0.01, 1000.0)
    # [1/s]   K1 of eq 21/24 (2.4 proposes 4)
    k1: float = param(
        8.0, "K1 of eq 24 [1/s]", 0.01, 1000.0)
    # [s] k_r of the model-matching yaw-rate loop; 0 = bare 2.7
    yaw_rate_gain: float = param(
        0.5, "model-matching yaw-rate loop gain [s]; 0 = bare 2.7 law", 0.0, 10.0)
    heading_form: str = param('atan2', "course angle form", choices=("atan2", "arctan"))
    spatial_form: str = 'approx'
    # [rad] |d_f_des| (docs/equations.md 1.9 step 6)
    steer_limit: float = param(
        0.5, "|front steer command| limit [rad]", 0.01, 1.0)
    min_speed: float = 1.0        # [m/s] V_G floor of the denominators (standstill)
    min_cos: float = 0.1          # [-] |cos(psi)| floor, psi -> +-pi/2 singularity (2.5)
    filter_wn: float = 40.0       # [rad/s] command filter (2.6 [proposed])
    filter_zeta: float = 1.0      # [-]
    kf2: float = 400.0            # [1/s^2] torque form of 2.7
    kf3: float = 40.0             # [1/s]
    J_f: float = 1.0              # [kg m^2] front steering inertia (2.8)
    B_f: float = 20.0             # [N m s/rad] front steering damping (2.8)
    torque_limit: float = 500.0   # [N m] |U_f| (2.8)

    def __post_init__(self) -> None:
        for name in ('k0', 'k1', 'steer_limit', 'min_speed', 'min_cos', 'filter_wn',
                     'filter_zeta', 'kf2', 'kf3', 'J_f', 'torque_limit'):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        for name in ('B_f', 'yaw_rate_gain'):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if self.min_cos >= 1.0:
            raise ValueError(f'min_cos must be < 1, got {self.min_cos!r}')
        if self.heading_form not in HEADING_FORMS:
            raise ValueError(f'heading_form {self.heading_form!r} is not allowed; allowed: '
                             f'{", ".join(HEADING_FORMS)}')
        if self.spatial_form not in SPATIAL_FORMS:
            raise ValueError(f'spatial_form {self.spatial_form!r} is not allowed; allowed: '
                             f'{", ".join(SPATIAL_FORMS)}')

    @classmethod
    def from_vehicle(cls, p: Any, **overrides: Any) -> 'FrontNominalParams':
        """
        Take J_f, B_f and the steering torque limit from a vehicle object (duck-typed).

        Uses ``J_f``, ``B_f``, ``steer_torque_max`` when present (ftc_common VehicleParams);
        keyword overrides are applied last.
        """
        values: dict[str, Any] = {}
        for src, dst in (('J_f', 'J_f'), ('B_f', 'B_f'), ('steer_torque_max', 'torque_limit')):
            if getattr(p, src, None) is not None:
                values[dst] = float(getattr(p, src))
        values.update(overrides)
        return cls(**values)


@dataclass(frozen=True)
class FrontNominalOutput:
    """
    One control period of the nominal front controller.

    front_steer: angle command d_f_cmd [rad] (d_f_des + yaw-rate loop), ISO left positive,
        clipped to +-steer_limit.
    v_y: commanded lateral acceleration v_Y of eq 24 [m/s^2] (path frame for a Projection).
    e1, e1_dot: tracking error Y_ref - Y [m] and its rate [m/s] (eq 18; -e, -e_dot for a
        Projection), > 0 when the reference is to the left of the vehicle.
    front_steer_rate: rate of the command filter's output [rad/s].
    front_steer_torque: U_f of 2.7 [N m], clipped; NaN without the measured front angle/rate.
    saturated: d_f_cmd (or U_f) was clipped. singular: a denominator was floored (2.5).
    held: an input was not finite; the previous output is repeated.
    """

    front_steer: float
    v_y: float
    e1: float
    e1_dot: float
    front_steer_rate: float = 0.0
    front_steer_torque: float = math.nan
    saturated: bool = False
    singular: bool = False
    held: bool = False


# --- flatness relations (docs/equations.md 2.3) ---------------------------------------------------


def course_angle(x_dot: float, y_dot: float, form: str = 'atan2') -> float:
    """psi of eq 26: atan2(Y_dot, X_dot) ([fix], default) or the printed arctan(Y_dot/X_dot)."""
    if form == 'atan2':
        return math.atan2(y_dot, x_dot)
    if form == 'arctan':
        return math.atan(y_dot / x_dot) if x_dot != 0.0 else math.copysign(0.5 * math.pi, y_dot)
    raise ValueError(f'form {form!r} is not allowed; allowed: {", ".join(HEADING_FORMS)}')


def flat_heading(y_dot: Any, v_g: Any) -> Any:
    """psi = arcsin(Y_dot/V_G) = phi2(Y_dot), eq 11 (valid for |psi| < pi/2)."""
    return np.arcsin(np.asarray(y_dot) / np.asarray(v_g))


def flat_virtual_input(y_dot: Any, y_ddot: Any, v_g: Any, wheelbase: float) -> Any:
    """u_virt = tan(d_f) - tan(d_r) = L*Y_ddot/(V_G^2*cos(arcsin(Y_dot/V_G))) = phi3, eq 17."""
    v_g = np.asarray(v_g)
    return wheelbase * np.asarray(y_ddot) / (v_g**2 * np.cos(flat_heading(y_dot, v_g)))


def steer_for_lateral_acceleration(v_y: float, v_g: float, x_dot: float,
                                   wheelbase: float) -> float:
    """d_f_des = arctan(L*v_Y/(V_G*X_dot)): eq 27 with d_r = 0 (docs/equations.md 2.7)."""
    return math.atan(wheelbase * v_y / (v_g * x_dot))


# --- the controller --------------------------------------------------------------------------


def _command_filter(wn: float, zeta: float, period: float) -> tuple[FloatArray, FloatArray]:
    """Exact ZOH discretisation of p_ddot = wn^2*(u - p) - 2*zeta*wn*p_dot, state [p, p_dot]."""
    a = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    b = np.array([0.0, wn * wn])
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2] = a * period, b * period
    e = scipy.linalg.expm(m)
    return e[:2, :2], e[:2, 2]


class FrontNominalController:
    """
    Flatness-based nominal front steering of docs/equations.md 2.7 (module docstring).

    Call :meth:`step` once per control period with the vehicle's pose and body velocities and
    either a Y_ref(X) function or the path projection of the current pose.
    """

    def __init__(self, params: FrontNominalParams = FrontNominalParams(),
                 wheelbase: float = 1.77, period: float = 0.01) -> None:
        for name, value in (('wheelbase', wheelbase), ('period', period)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        self.wheelbase = float(wheelbase)
        self.period = float(period)
        self.set_params(params)
        self.reset()

    @property
    def params(self) -> FrontNominalParams:
        """Current parameters."""
        return self._params

    def set_params(self, params: FrontNominalParams) -> None:
        """Replace the parameters (rebuilds the command filter, keeps its state)."""
        self._params = params
        self._ad, self._bd = _command_filter(params.filter_wn, params.filter_zeta, self.period)

    def reset(self) -> None:
        """Forget the command filter state, the last output and the invalid-input count."""
        self._filter: Optional[FloatArray] = None  # [p, p_dot] at the current sample
        self._u_prev = 0.0
        self._last: Optional[FrontNominalOutput] = None
        self.invalid_inputs = 0

    def step(self, x: float, y: float, heading: float, vx: float, vy: float, yaw_rate: float,
             reference: Reference, *, front_steer_angle: Optional[float] = None,
             front_steer_rate: Optional[float] = None) -> FrontNominalOutput:
        """
        Commands of one control period (eqs 18, 24-27 with d_r = 0; docs/equations.md 2.7).

        :param x, y: global position of the CG, X and Y [m]
        :param heading: vehicle heading [rad], CCW positive
        :param vx, vy: body-frame velocity [m/s] (vy = 0: course taken as the heading)
        :param yaw_rate: measured yaw rate [rad/s], CCW positive (model-matching loop)
        :param reference: Y_ref(X) -> (Y, dY/dX, d2Y/dX2) (spatial, 2.4), or the path
            Projection of (x, y) (Frenet form; only s-independent fields are used)
        :param front_steer_angle, front_steer_rate: measured d_f [rad], d_f_dot [rad/s];
            only for the torque form U_f
        :return: the commands; if an input is not finite, the previous output with held=True
            (a zero command before the first valid period) and ``invalid_inputs`` incremented
        """
        p = self._params
        values = (x, y, heading, vx, vy, yaw_rate)
        ref = None
        if all(math.isfinite(v) for v in values):
            ref = self._reference_terms(x, y, heading, vx, vy, reference)
        if ref is None:
            self.invalid_inputs += 1
            last = self._last or FrontNominalOutput(front_steer=0.0, v_y=0.0, e1=0.0, e1_dot=0.0)
            return replace(last, held=True)
        e1, e1_dot, y_ref_ddot, v_g, cos_term = ref
        v_y = p.k0 * e1 + p.k1 * e1_dot + y_ref_ddot
        v_g = max(v_g, p.min_speed)
        singular = abs(cos_term) < p.min_cos
        if singular:
            cos_term = math.copysign(p.min_cos, cos_term)
        d_f_des = math.atan(self.wheelbase * v_y / (v_g * v_g * cos_term))
        yaw_rate_des = v_g * math.tan(d_f_des) / self.wheelbase  # eq 4 row 3, d_r = 0
        delta = d_f_des + p.yaw_rate_gain * (yaw_rate_des - yaw_rate)
        steer = min(max(delta, -p.steer_limit), p.steer_limit)
        rate, torque, torque_clipped = self._filter_and_torque(steer, front_steer_angle,
                                                               front_steer_rate)
        out = FrontNominalOutput(front_steer=steer, v_y=v_y, e1=e1, e1_dot=e1_dot,
                                 front_steer_rate=rate, front_steer_torque=torque,
                                 saturated=steer != delta or torque_clipped, singular=singular)
        self._last = out
        return out

    def _reference_terms(self, x: float, y: float, heading: float, vx: float, vy: float,
                         reference: Reference
                         ) -> Optional[tuple[float, float, float, float, float]]:
        """(e1, e1_dot, Y_ref_ddot, V_G, denominator/V_G^2), or None if not finite."""
        p = self._params
        ch, sh = math.cos(heading), math.sin(heading)
        x_dot, y_dot = vx * ch - vy * sh, vx * sh + vy * ch  # global velocity
        v_g = math.hypot(x_dot, y_dot)                        # eq 25
        if isinstance(reference, Projection):
            e, rho, th = reference.lateral_offset, reference.curvature, reference.heading
            if not all(math.isfinite(v) for v in (e, rho, th)):
                return None
            ct, st = math.cos(th), math.sin(th)
            along, across = x_dot * ct + y_dot * st, -x_dot * st + y_dot * ct  # path frame
            psi = course_angle(along, across, p.heading_form)
            cos_psi = math.cos(psi)
            denom = max(1.0 - rho * e, MIN_FRENET_DENOM)
            y_ref_ddot = rho * (v_g * cos_psi) ** 2 / denom
            return -e, -across, y_ref_ddot, v_g, cos_psi
        y_ref, dy, ddy = (float(v) for v in reference(x))
        if not all(math.isfinite(v) for v in (y_ref, dy, ddy)):
            return None
        psi = course_angle(x_dot, y_dot, p.heading_form)
        cos_term = math.cos(psi)
        if p.spatial_form == 'exact':
            cos_term += dy * math.sin(psi)
        e1 = y_ref - y                     # eq 18
        e1_dot = dy * x_dot - y_dot        # eq 18, Y_ref_dot = Yp'(X)*X_dot (2.4)
        return e1, e1_dot, ddy * x_dot * x_dot, v_g, cos_term

    def _filter_and_torque(self, steer: float, angle: Optional[float],
                           rate: Optional[float]) -> tuple[float, float, bool]:
        """Command filter (value, rate, acceleration) and U_f of 2.7; (rate, U_f, clipped)."""
        p = self._params
        if self._filter is None:
            self._filter = np.array([steer, 0.0])  # bumpless start at the first command
        else:
            self._filter = self._ad @ self._filter + self._bd * self._u_prev
        self._u_prev = steer
        pos, vel = float(self._filter[0]), float(self._filter[1])
        acc = p.filter_wn**2 * (steer - pos) - 2.0 * p.filter_zeta * p.filter_wn * vel
        if angle is None or rate is None or not (math.isfinite(angle) and math.isfinite(rate)):
            return vel, math.nan, False
        u_f = p.B_f * rate + p.J_f * (acc - p.kf2 * (angle - pos) - p.kf3 * (rate - vel))
        clipped = min(max(u_f, -p.torque_limit), p.torque_limit)
        return vel, clipped, clipped != u_f


__all__ = ['FrontNominalController', 'FrontNominalOutput', 'FrontNominalParams',
           'HEADING_FORMS', 'MIN_FRENET_DENOM', 'Reference', 'SPATIAL_FORMS',
           'SpatialReference', 'course_angle', 'flat_heading', 'flat_virtual_input',
           'steer_for_lateral_acceleration']
