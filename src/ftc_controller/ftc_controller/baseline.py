"""
Nominal (not fault-tolerant) path follower: gain-scheduled LQR plus curvature feed-forward.

This is the reference that every fault-tolerant strategy is compared against. It is one
well-known law, taken as is:

* Lateral control: linear-quadratic state feedback on the lateral error dynamics of a
  single-track vehicle with a steady-state curvature feed-forward, R. Rajamani, *Vehicle
  Dynamics and Control*, 2nd ed., Springer 2012, sec. 2.5 (error model) and sec. 3.2-3.3
  (state feedback, steady-state error and the feed-forward that removes it). The gain is the
  LQR solution of the continuous algebraic Riccati equation, recomputed per speed bin
  (gain scheduling on vx, Rajamani sec. 3.5 discusses the speed dependence).
* Longitudinal control: the speed-keeping law of docs/equations.md 1.8,
  F_tot = m*k_v*(v_ref - vx) + f_r*m*g, split to the four wheels in proportion to the static
  vertical loads (seed 000 eq 30), T_i = r*F_i.

Conventions (docs/equations.md section 0): ISO frames, e > 0 when the CG is left of the path,
psi = vehicle heading - path tangent (> 0 pointing left), rho > 0 for a left turn, steering
angle > 0 to the left. Wheel arrays are ordered as :data:`ftc_common.wheels.WHEELS`.

Rajamani writes 2*Cf, 2*Cr (two tyres per axle); here Cf and Cr are AXLE stiffnesses
(docs/equations.md 1.2, tyre_factor = 1), so his 2*Cf is our Cf throughout.

Pure Python (numpy/scipy); no ROS imports.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, Optional

from ftc_common.wheels import IS_FRONT, WHEELS
import numpy as np
from numpy.typing import NDArray
import scipy.linalg
from ftc_common.params import param

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BaselineParams:
    """
    Vehicle data, LQR weights and limits of the baseline follower (SI units).

    Defaults are seed 000 Table 1 (docs/equations.md 1.1) with AXLE cornering stiffnesses. The LQR
    state is x = [e, e_dot, psi, psi_dot] [m, m/s, rad, rad/s], the input the front road-wheel
    angle [rad]; J = integral(x'*Q*x + R(vx)*delta^2) dt (see input_weight).
    """

    m: float = 800.0                # [kg] vehicle mass
    Iz: float = 1000.0              # [kg m^2] yaw moment of inertia
    lf: float = 0.795               # [m] CG to front axle
    lr: float = 0.975               # [m] CG to rear axle
    Cf: float = 60000.0             # [N/rad] front AXLE cornering stiffness
    Cr: float = 40000.0             # [N/rad] rear AXLE cornering stiffness
    wheel_radius: float = 0.245     # [m] effective wheel radius (T_i = r*Fx_i)
    # Static vertical-load fractions in WHEELS order (sum 1). None: from lf, lr with the CG on
    # the centre line, i.e. front wheels lr/(2l), rear wheels lf/(2l) (seed 000 eq 29, ay=ax=0).
    load_fractions: Optional[tuple[float, float, float, float]] = None
    # LQR weights, J = integral(x'*Q*x + R(vx)*delta^2) dt, Q = diag(q_e, q_e_dot, q_psi,
    # q_psi_dot), R(vx) = r_delta*(vx/r_ref_speed)^r_speed_exponent. See BaselineController.
    # [1/m^2]      Bryson: 1 m
    q_e: float = param(1.0, "LQR weight on the lateral offset [1/m^2]", 1e-6, 1e6)
    q_e_dot: float = 0.0            # [s^2/m^2]    not weighted (e_dot is not measured)
    # [1/rad^2]    Bryson: 0.18 rad (10 deg)
    q_psi: float = param(
        30.0, "LQR weight on the heading error [1/rad^2]", 0.0, 1e6)
    # [s^2/rad^2]  Bryson: 1 rad/s
    q_psi_dot: float = param(1.0, "LQR weight on the heading-error rate [s^2/rad^2]", 0.0, 1e6)
    # [1/rad^2]    Bryson: 0.1 rad, at vx = r_ref_speed
    r_delta: float = param(
        100.0, "LQR weight on the steering angle at 20 m/s [1/rad^2]", 1e-6, 1e6)
    r_ref_speed: float = 20.0       # [m/s]
    r_speed_exponent: float = 2.0   # [-] R grows with vx^2 (yaw gain per steer angle ~ vx)
    # [rad] |delta_f| limit (docs/equations.md 1.9 step 6)
    steer_limit: float = param(
        0.5, "front steer command limit [rad]", 0.01, 1.0)
    # [1/s] speed-keeping gain (docs/equations.md 1.8)
    k_v: float = param(
        1.0, "speed-keeping gain [1/s]", 0.0, 20.0)
    f_r: float = 0.015              # [-] rolling-resistance coefficient (docs/equations.md 1.8)
    torque_limit: float = 400.0     # [N m] per in-wheel motor (docs/equations.md 1.8, T_max)
    g: float = 9.81                 # [m/s^2] gravity
    speed_bin: float = 0.5          # [m/s] gain-scheduling bin width
    v_min: float = 1.0              # [m/s] speeds below are designed at v_min (model ~ 1/vx)

    def __post_init__(self) -> None:
        positive = ('m', 'Iz', 'lf', 'lr', 'Cf', 'Cr', 'wheel_radius', 'r_delta', 'r_ref_speed',
                    'steer_limit', 'torque_limit', 'g', 'speed_bin', 'v_min')
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        for name in ('q_e', 'q_e_dot', 'q_psi', 'q_psi_dot', 'r_speed_exponent', 'k_v', 'f_r'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if self.q_e <= 0.0:
            raise ValueError('q_e must be > 0 (otherwise the lateral offset is not controlled)')
        if self.load_fractions is None:
            front = self.lr / (2.0 * self.wheelbase)
            rear = self.lf / (2.0 * self.wheelbase)
            fractions = tuple(front if is_front else rear for is_front in IS_FRONT)
            object.__setattr__(self, 'load_fractions', fractions)
        fractions = tuple(float(x) for x in self.load_fractions)
        if len(fractions) != len(WHEELS) or min(fractions) < 0.0 \
                or abs(sum(fractions) - 1.0) > 1e-9:
            raise ValueError(f'load_fractions must be {len(WHEELS)} values >= 0 summing to 1, '
                             f'got {self.load_fractions!r}')
        object.__setattr__(self, 'load_fractions', fractions)

    @property
    def wheelbase(self) -> float:
        """Return l = lf + lr [m]."""
        return self.lf + self.lr

    @classmethod
    def from_vehicle(cls, p: Any, **overrides: Any) -> 'BaselineParams':
        """
        Build from any object with vehicle attributes (duck-typed, e.g. ftc_common VehicleParams).

        Required attributes: m, Iz, lf, lr, Cf, Cr and the wheel radius (``r`` or
        ``wheel_radius``). Used when present:

        * ``tyre_factor`` (docs/equations.md 1.2): the axle stiffnesses are tyre_factor*Cf,
          tyre_factor*Cr (1 = Table 1 values are axle stiffnesses);
        * ``static_wheel_loads`` (4 loads in WHEELS order [N]) -> load_fractions;
        * ``f_r`` (rolling resistance) and ``motor_torque_max`` -> torque_limit.

        Keyword overrides (weights, limits, ...) are applied last.
        """
        radius = getattr(p, 'r', None)
        if radius is None:
            radius = p.wheel_radius
        factor = float(getattr(p, 'tyre_factor', 1.0))
        values: dict[str, Any] = dict(
            m=float(p.m), Iz=float(p.Iz), lf=float(p.lf), lr=float(p.lr),
            Cf=factor * float(p.Cf), Cr=factor * float(p.Cr), wheel_radius=float(radius))
        loads = getattr(p, 'static_wheel_loads', None)
        if loads is not None and not callable(loads):
            loads = np.asarray(loads, dtype=float)
            values['load_fractions'] = tuple(float(x) for x in loads / loads.sum())
        if getattr(p, 'f_r', None) is not None:
            values['f_r'] = float(p.f_r)
        if getattr(p, 'motor_torque_max', None) is not None:
            values['torque_limit'] = float(p.motor_torque_max)
        values.update(overrides)
        return cls(**values)


@dataclass(frozen=True)
class BaselineOutput:
    """
    One control period's commands.

    front_steer: front road-wheel angle command [rad], ISO (left positive), clipped.
    wheel_torque: in-wheel motor torques [N m] in WHEELS order (read-only array).
    total_force: total longitudinal force demanded by the speed law before torque clipping [N].
    saturated: the steering or a wheel torque was clipped this period.
    held: the inputs were not finite; this is the previous output repeated.
    """

    front_steer: float
    wheel_torque: FloatArray
    total_force: float
    saturated: bool
    held: bool = False


def error_model(p: BaselineParams, vx: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    Lateral error dynamics x_dot = A*x + B*delta + E*psi_des_dot (Rajamani sec. 2.5).

    x = [e, e_dot, psi, psi_dot]; psi_des_dot = vx*rho is the path-tangent rate. With axle
    stiffnesses (Rajamani's 2*C = our C), constant vx, and without the -psi_des_ddot term of
    psi_ddot (constant curvature, as in the design model); on clothoids that term
    (vx^2*d rho/ds) is what the static feed-forward misses. Returns (A [4x4], B [4], E [4]).
    """
    m, iz, lf, lr, cf, cr = p.m, p.Iz, p.lf, p.lr, p.Cf, p.Cr
    a = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [0.0, -(cf + cr) / (m * vx), (cf + cr) / m, (cr * lr - cf * lf) / (m * vx)],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, (cr * lr - cf * lf) / (iz * vx), (cf * lf - cr * lr) / iz,
         -(cf * lf**2 + cr * lr**2) / (iz * vx)],
    ])
    b = np.array([0.0, cf / m, 0.0, cf * lf / iz])
    e = np.array([0.0, (cr * lr - cf * lf) / (m * vx) - vx, 0.0,
                  -(cf * lf**2 + cr * lr**2) / (iz * vx)])
    return a, b, e


def lqr_gain(p: BaselineParams, vx: float) -> FloatArray:
    """
    State-feedback gain K (delta = -K*x) minimising the LQR cost of BaselineParams at vx.

    K = R^-1 * B' * P with P from the continuous algebraic Riccati equation, R = R(vx).
    """
    a, b, _ = error_model(p, vx)
    q = np.diag([p.q_e, p.q_e_dot, p.q_psi, p.q_psi_dot])
    r = input_weight(p, vx)
    bm = b.reshape(4, 1)
    pm = scipy.linalg.solve_continuous_are(a, bm, q, np.array([[r]]))
    return (bm.T @ pm / r).ravel()


def input_weight(p: BaselineParams, vx: float) -> float:
    """LQR steering weight R(vx) = r_delta*(vx/r_ref_speed)^r_speed_exponent [1/rad^2]."""
    return p.r_delta * (vx / p.r_ref_speed) ** p.r_speed_exponent


def implemented_gain(k: FloatArray, vx: float) -> FloatArray:
    """
    Gain row the controller really applies to the true state [e, e_dot, psi, psi_dot].

    The controller uses e_dot ~ vx*psi (sideslip neglected, see BaselineController.step), so
    the e_dot gain acts on psi: K_impl = [k1, 0, k3 + vx*k2, k4] in the linearisation.
    """
    return np.array([k[0], 0.0, k[2] + vx * k[1], k[3]])


def steady_state_cornering(p: BaselineParams, rho: float, vx: float) -> tuple[float, float]:
    """
    Steady-state steer angle and heading error on a constant curvature with e = 0.

    delta_ss = l*rho + (m*vx^2*rho/l)*(lr/Cf - lf/Cr)   (kinematic + understeer-gradient term)
    psi_ss = -lr*rho + lf*m*vx^2*rho/(Cr*l)               (= -beta_ss)
    Rajamani sec. 3.3-3.4 with axle stiffnesses. Returns (delta_ss [rad], psi_ss [rad]).
    """
    ell = p.wheelbase
    ay_term = p.m * vx**2 * rho / ell
    delta_ss = ell * rho + ay_term * (p.lr / p.Cf - p.lf / p.Cr)
    psi_ss = -p.lr * rho + p.lf * ay_term / p.Cr
    return delta_ss, psi_ss


def feedforward(p: BaselineParams, k: FloatArray, rho: float, vx: float) -> float:
    """
    Curvature feed-forward delta_ff that gives zero steady-state lateral offset.

    Rajamani's feed-forward (sec. 3.3) is delta_ss + k3*psi_ss: it cancels the feedback the
    nonzero steady heading error psi_ss would otherwise produce. Because this controller feeds
    back vx*psi instead of e_dot (implemented_gain), the heading gain is k3 + vx*k2, hence
    delta_ff = delta_ss + (k3 + vx*k2)*psi_ss. Reduces to Rajamani's form when k2 = 0.
    """
    delta_ss, psi_ss = steady_state_cornering(p, rho, vx)
    return delta_ss + (k[2] + vx * k[1]) * psi_ss


def speed_force(p: BaselineParams, v_ref: float, vx: float) -> float:
    """Total longitudinal force of the speed law F = m*k_v*(v_ref - vx) + f_r*m*g [N]."""
    return p.m * p.k_v * (v_ref - vx) + p.f_r * p.m * p.g


def speed_keeping_torques(p: BaselineParams, force: float) -> tuple[np.ndarray, np.ndarray]:
    """Split a total longitudinal force over the wheels by static load, T_i = r*F*share_i.

    Returns (unclipped, clipped to the motor limit, read-only) torques in WHEELS order [N m].
    """
    torque = p.wheel_radius * force * np.asarray(p.load_fractions)
    clipped = np.clip(torque, -p.torque_limit, p.torque_limit)
    clipped.flags.writeable = False
    return torque, clipped


class BaselineController:
    """
    Gain-scheduled LQR lateral follower with curvature feed-forward and speed keeping.

    Call :meth:`step` once per control period with the measurements:
    delta_f = clip(-K(vx)*x_m + delta_ff(rho, vx)), x_m = [e, vx*sin(psi), psi, gamma - vx*rho].
    Gains are cached per speed bin (width BaselineParams.speed_bin), designed at the bin centre.

    Tuning (defaults): Q = diag(1, 0, 30, 1), R = 100*(vx/20)^2. Bryson-style limits 1 m,
    10 deg, 1 rad/s, 0.1 rad at 20 m/s, giving K(20 m/s) = [0.100, 0.010, 1.115, 0.156].
    R grows with vx^2 because the yaw-rate response per steer angle grows ~vx: with a fixed R
    the heading-loop crossover rises with speed towards the steering-servo bandwidth. Checked
    on the error model with the plant's servo class (first-order 30 ms + 5 ms velocity loop +
    10 ms hold as a Pade delay): closed-loop damping >= 0.45 for vx = 5..35 m/s (0.34 with a
    fixed R); rigid steering: slowest pole <= -0.9 rad/s. Stiffer weights, e.g. Q = diag(25,
    0, 10, 0), R = 10, track a lane change better with ideal steering but are unstable with
    that servo.
    """

    def __init__(self, params: BaselineParams = BaselineParams()) -> None:
        self._params = params
        self._gains: dict[int, FloatArray] = {}
        self._last: Optional[BaselineOutput] = None
        self.invalid_inputs = 0  # count of periods with non-finite inputs since reset()

    @property
    def params(self) -> BaselineParams:
        """Current parameters."""
        return self._params

    def set_params(self, params: BaselineParams) -> None:
        """Replace the parameters (clears the gain cache, keeps the last output)."""
        self._params = params
        self._gains.clear()

    def reset(self) -> None:
        """Forget the last output and the invalid-input count (the gain cache is kept)."""
        self._last = None
        self.invalid_inputs = 0

    def gain(self, vx: float) -> FloatArray:
        """LQR gain K = [k_e, k_e_dot, k_psi, k_psi_dot] used at forward speed vx (copy)."""
        p = self._params
        index = round(max(vx, p.v_min) / p.speed_bin)
        k = self._gains.get(index)
        if k is None:
            k = lqr_gain(p, max(index * p.speed_bin, p.v_min))
            self._gains[index] = k
        return k.copy()

    def step(self, e: float, psi: float, rho: float, vx: float, yaw_rate: float,
             v_ref: float) -> BaselineOutput:
        """
        Compute the commands of one control period.

        :param e: lateral offset of the CG from the path [m], left positive
        :param psi: heading error = vehicle heading - path tangent [rad], left positive
        :param rho: path curvature at the closest point [1/m], left turn positive
        :param vx: measured forward speed [m/s] (designed for vx > 0)
        :param yaw_rate: measured yaw rate [rad/s], CCW positive
        :param v_ref: reference forward speed [m/s]
        :return: the commands; if any input is not finite, the previous output with held=True
            (zero commands before the first valid period) and ``invalid_inputs`` incremented
        """
        inputs = (e, psi, rho, vx, yaw_rate, v_ref)
        if not all(math.isfinite(x) for x in inputs):
            self.invalid_inputs += 1
            previous = self._last if self._last is not None else _zero_output()
            return replace(previous, held=True)
        p = self._params
        k = self.gain(vx)
        # Rates from measured quantities (docs/equations.md 1.3): psi_dot = gamma - vx*rho is exact
        # (eq 8). e_dot = vx*sin(psi) + vy (eq 9) needs vy, which a nominal follower without a
        # sideslip observer does not have; vy is neglected (|beta| ~ 1 deg below the friction
        # limit, vs psi of a few deg in transients). Its steady-state part is restored through
        # the feed-forward (feedforward()), and the closed-loop eigenvalues with this
        # approximation are checked in the tests (implemented_gain()).
        psi_dot = yaw_rate - vx * rho
        e_dot = vx * math.sin(psi)
        delta_fb = -(k[0] * e + k[1] * e_dot + k[2] * psi + k[3] * psi_dot)
        delta = delta_fb + feedforward(p, k, rho, vx)
        steer = float(np.clip(delta, -p.steer_limit, p.steer_limit))
        force = speed_force(p, v_ref, vx)
        torque, clipped = speed_keeping_torques(p, force)
        out = BaselineOutput(front_steer=steer, wheel_torque=clipped, total_force=float(force),
                             saturated=bool(steer != delta or np.any(clipped != torque)))
        self._last = out
        return out


def _zero_output() -> BaselineOutput:
    torque = np.zeros(len(WHEELS))
    torque.flags.writeable = False
    return BaselineOutput(front_steer=0.0, wheel_torque=torque, total_force=0.0, saturated=False)


__all__ = ['BaselineController', 'BaselineOutput', 'BaselineParams', 'error_model',
           'feedforward', 'implemented_gain', 'input_weight', 'lqr_gain', 'speed_force',
           'steady_state_cornering']
