"""4WS4WD two-track vehicle plant with four in-wheel motors, steering servos and faults.

Pure Python + numba (no rclpy): :class:`Plant` owns the state and the fault list and calls the
compiled kernel :mod:`vehicle_sim._kernel`, which holds the model equations, the state layout
(``S_*``), the flat parameter layout (``P_*``) and the input layout (``U_*``).

Conventions (docs/equations.md section 0): ISO 8855 body frame (x forward, y left, z up), yaw and
steering angles positive CCW / to the left, SI units, per-wheel arrays in
``ftc_common.wheels.WHEELS`` order (front_left, front_right, rear_left, rear_right).

Model summary (details in :mod:`vehicle_sim._kernel`):

* planar rigid body (vx, vy, r) + global pose (X, Y, psi), four wheel-spin states;
* combined-slip brush (Fiala) tyres with friction circle scaled by road friction mu; each
  tyre's small-slip cornering stiffness at static load is tyre_factor*Cf/2 (front) and
  tyre_factor*Cr/2 (rear), so each axle has Table 1's stiffness (docs/equations.md 1.1, 1.2,
  eqs 4-5): the controllers' linear model (eqs 6, 7, 11) is right at small slip and wrong
  near the limit;
* vertical loads from eq 29 (longitudinal + lateral transfer) driven by the body accelerations
  through a first-order lag, clamped to stay positive, summing to m*g;
* in-wheel motors: first-order torque lag, +-motor_torque_max;
* front steering: angle servo (rate-limited first-order lag + velocity loop, angle limit,
  hard stop); rear steering: the same servo (angle mode) or the torque-driven axle of seed 001
  eq 4 row 7, J_r*d_r_ddot = U_r - B_r*d_r_dot - M_Tr (torque mode, docs/equations.md 2.1),
  selected per call by ``PlantInputs.rear_torque_mode``;
* faults (:mod:`vehicle_sim.faults`, docs/equations.md 1.10, 2.8, 4.3 item 5), see :class:`Plant`.

Integration: classical RK4 with a fixed step dt (1 ms default); the inputs given to
:meth:`Plant.advance` are held over all its steps (zero-order hold). Splitting a run into
chunks does not change the result (bit for bit): the time of step k is k*dt.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftc_common.vehicle import G_ACC, VehicleParams, static_wheel_loads, wheel_positions
from ftc_common.wheels import IS_FRONT, WHEELS, index as wheel_index
from vehicle_sim import _kernel as K
from vehicle_sim.faults import FAULT_KINDS, STEER_TARGETS, FaultSpec, fault_problem

FloatArray = NDArray[np.float64]

#: Kernel code of each fault kind (vehicle_sim.faults.FAULT_KINDS).
KIND_CODE: dict[str, int] = {
    "front_steer_gain": K.K_FRONT_STEER_GAIN,
    "front_steer_efficiency": K.K_FRONT_STEER_EFFICIENCY,
    "steer_stuck": K.K_STEER_STUCK,
    "steer_offset": K.K_STEER_OFFSET,
    "motor_loss": K.K_MOTOR_LOSS,
    "motor_dead": K.K_MOTOR_DEAD,
    "dynamic_input": K.K_DYNAMIC_INPUT,
}
if set(KIND_CODE) != set(FAULT_KINDS):
    raise ImportError("vehicle_sim.faults and vehicle_sim.plant disagree on the fault kinds")

#: Smoothing speed of the rolling-resistance sign around omega = 0 [m/s] (numerical only).
ROLLING_SIGN_SPEED = 0.1
#: Lower clamp of a wheel load as a fraction of the static mean load m*g/4 (wheel lift).
FZ_MIN_FRACTION = 0.01

_FLOAT64 = np.dtype(np.float64)
_SHAPE_4 = (4,)
#: Plant.truth's arrays: 4-slices of its buffer (layout vehicle_sim._kernel.A_*, T_OMEGA)
(_FX, _FY, _FZ, _ALPHA, _KAPPA, _TDEL, _OMEGA) = (
    slice(i, i + 4) for i in (K.A_FX, K.A_FY, K.A_FZ, K.A_ALPHA, K.A_KAPPA, K.A_TDEL, K.T_OMEGA))


@dataclass
class PlantInputs:
    """Actuator commands, held constant over one :meth:`Plant.advance` call (ZOH)."""

    front_steer: float = 0.0        # [rad] commanded front road-wheel angle, ISO left positive
    rear_steer: float = 0.0         # [rad] commanded rear road-wheel angle (angle mode)
    rear_steer_torque: float = 0.0  # [N m] rear steering torque U_r (torque mode)
    rear_torque_mode: bool = False  # False: rear angle servo; True: torque-driven rear axle
    wheel_torque: FloatArray = field(default_factory=lambda: np.zeros(4))  # [N m], WHEELS order


def inputs_finite(inputs: PlantInputs) -> bool:
    """True if every command is a finite number and wheel_torque has exactly 4 entries."""
    try:
        torque = np.asarray(inputs.wheel_torque, dtype=np.float64)
        values = [float(inputs.front_steer), float(inputs.rear_steer),
                  float(inputs.rear_steer_torque)]
    except (TypeError, ValueError):
        return False
    if torque.shape != (4,):
        return False
    values.extend(torque.tolist())
    return all(map(math.isfinite, values))


@dataclass(frozen=True)
class PlantTruth:
    """Ground truth at time t. Per-wheel arrays are in WHEELS order; forces in the wheel frame.

    ``ax``, ``ay`` are body-frame accelerations including the centripetal terms
    (ax = vx_dot - r*vy, ay = vy_dot + r*vx), i.e. what an IMU at the CG measures on a flat
    road. ``heading`` is wrapped to [-pi, pi); ``Plant.state`` keeps it continuous.
    """

    t: float                    # [s]
    x: float                    # [m] global X of the CG
    y: float                    # [m] global Y of the CG
    heading: float              # [rad] psi_h, wrapped to [-pi, pi)
    vx: float                   # [m/s] body longitudinal velocity
    vy: float                   # [m/s] body lateral velocity
    yaw_rate: float             # [rad/s]
    sideslip: float             # [rad] atan2(vy, vx)
    speed: float                # [m/s] ground speed sqrt(vx^2 + vy^2) (V_G of seed 001 eq 25)
    ax: float                   # [m/s^2]
    ay: float                   # [m/s^2]
    wheel_speed: FloatArray     # [rad/s] wheel spin speeds
    front_steer_angle: float    # [rad] front road-wheel angle
    front_steer_rate: float     # [rad/s]
    rear_steer_angle: float     # [rad] rear road-wheel angle (as seen by the tyres)
    rear_steer_rate: float      # [rad/s]
    applied_torque: FloatArray  # [N m] motor torques delivered to the wheels (after faults)
    Fx: FloatArray              # [N] tyre longitudinal forces, wheel frame
    Fy: FloatArray              # [N] tyre lateral forces, wheel frame
    Fz: FloatArray              # [N] vertical loads
    slip_angle: FloatArray      # [rad] tyre slip angles (eq 5 sign: alpha > 0 gives Fy > 0)
    slip_ratio: FloatArray      # [-] longitudinal slip (omega*r - v)/max(|v|, eps)
    front_steer_applied: float  # [rad] angle command the front servo tracks (after faults)
    rear_steer_applied: float   # [rad] same for the rear servo; NaN in torque mode
    rear_steer_torque_applied: float  # [N m] U_r after its limit in torque mode, else 0
    rear_torque_mode: bool      # mode of the last advance call
    yaw_moment_disturbance: float     # [N m] additive yaw moment of dynamic_input faults
    lateral_force_disturbance: float  # [N] additive lateral force of dynamic_input faults


def pack_params(params: VehicleParams, mu: float) -> FloatArray:
    """Flat kernel parameter vector (layout ``vehicle_sim._kernel.P_*``) for road friction mu.

    Per-tyre cornering stiffness at static load = tyre_factor*C/2 (docs/equations.md 1.2); the
    per-wheel geometry comes from ``ftc_common.vehicle.wheel_positions`` in WHEELS order.
    """
    if not (math.isfinite(mu) and 0.05 <= mu <= 2.0):
        raise ValueError(f"road friction mu = {mu!r} is out of range [0.05, 2.0]")
    p = np.zeros(K.N_PARAM)
    p[K.P_M] = params.m
    p[K.P_IZ] = params.Iz
    p[K.P_LF] = params.lf
    p[K.P_LR] = params.lr
    p[K.P_BF] = params.bf
    p[K.P_BR] = params.br
    p[K.P_RW] = params.r
    p[K.P_CK] = params.long_slip_stiffness
    p[K.P_NLOAD] = params.cornering_load_exponent
    p[K.P_H] = params.h
    p[K.P_JW] = params.J_w
    p[K.P_FW] = params.f_i
    p[K.P_FRR] = params.f_r
    p[K.P_JR] = params.J_r
    p[K.P_BRD] = params.B_r
    p[K.P_KSA_R] = params.rear_aligning_stiffness
    p[K.P_UMAX] = params.steer_torque_max
    p[K.P_TMAX] = params.motor_torque_max
    p[K.P_TAU_M] = params.motor_tau
    p[K.P_TAU_SF] = params.front_steer_tau
    p[K.P_RATE_F] = params.front_steer_rate_max
    p[K.P_MAX_F] = params.front_steer_max
    p[K.P_TAU_SR] = params.rear_steer_tau
    p[K.P_RATE_R] = params.rear_steer_rate_max
    p[K.P_MAX_R] = params.rear_steer_max
    p[K.P_TAU_V] = params.steer_velocity_tau
    p[K.P_TAU_LT] = params.load_transfer_tau
    p[K.P_VEPS] = params.slip_speed_eps
    p[K.P_MU] = mu
    p[K.P_G] = G_ACC
    p[K.P_FZMIN] = FZ_MIN_FRACTION * params.m * G_ACC / 4.0
    p[K.P_VRR] = ROLLING_SIGN_SPEED
    wx, wy = wheel_positions(params)
    p[K.P_WX:K.P_WX + 4] = wx
    p[K.P_WY:K.P_WY + 4] = wy
    p[K.P_WFRONT:K.P_WFRONT + 4] = [1.0 if front else 0.0 for front in IS_FRONT]
    p[K.P_CA0:K.P_CA0 + 4] = [0.5 * (params.Cf_axle if front else params.Cr_axle)
                              for front in IS_FRONT]
    p[K.P_FZ0:K.P_FZ0 + 4] = static_wheel_loads(params)
    return p


def fault_row(spec: FaultSpec) -> FloatArray:
    """Kernel fault-table row (layout ``vehicle_sim._kernel.F_*``) of a validated FaultSpec."""
    problem = fault_problem(spec)
    if problem:
        raise ValueError(problem)
    row = np.zeros(K.N_FAULT_COL)
    row[K.F_KIND] = KIND_CODE[spec.kind]
    if spec.target in STEER_TARGETS:
        row[K.F_TARGET] = STEER_TARGETS.index(spec.target)
    elif spec.target in WHEELS:
        row[K.F_TARGET] = wheel_index(spec.target)
    row[K.F_MAG] = spec.magnitude
    row[K.F_ONSET] = spec.onset_s
    row[K.F_END] = math.inf if spec.end_s is None else spec.end_s
    row[K.F_FREQ] = spec.frequency_hz
    row[K.F_LAT] = spec.lateral_force_n
    return row




def frozen_instance(cls: type, values: dict) -> Any:
    """An instance of the frozen dataclass ``cls`` with ``values`` (every field, by name),
    built without the generated ``__init__`` (which sets each field through
    ``object.__setattr__``): for the value types built every control period (PlantTruth,
    Measurement, StepOutputs). ``values`` becomes the instance's ``__dict__``, so it must hold
    exactly the fields (checked by the tests with ``dataclasses.replace``)."""
    obj = object.__new__(cls)
    object.__setattr__(obj, '__dict__', values)
    return obj


class Plant:
    """The simulated vehicle: state, fault list, fixed-step RK4 integration.

    Faults (:class:`vehicle_sim.faults.FaultSpec`) act on step k (from t_k = k*dt to t_(k+1))
    when ``spec.active(t_k)``, i.e. from the first step whose start time is >= onset_s until
    the first step whose start time is >= end_s; :meth:`truth` at time t reports the faults
    active at t. A fault added after its onset acts from the next step. Effects:

    * ``front_steer_gain`` k: the front servo's angle command becomes k*command (seed 000
      case 1, k = 2);
    * ``front_steer_efficiency`` eta: the front servo tracks eta*command (seed 001, 0.5).
      With a position servo both map to the same command scaling (they multiply if both
      are active);
    * ``steer_stuck`` (front or rear): the angle is frozen at its value at the start of the
      first faulty step and its rate set to 0, whatever the command or torque (both modes);
    * ``steer_offset`` o: angle mode: the servo tracks command + o; rear torque mode (no
      angle command exists): the road-wheel angle is the actuator angle + o (a slipped
      linkage), reported in ``truth().rear_steer_angle``;
    * ``motor_loss`` k on one wheel: delivered torque = k * the healthy motor's torque (the
      lag state), from the onset step on (no extra lag);
    * ``motor_dead``: delivered torque 0;
    * ``dynamic_input``: additive yaw moment magnitude*sin(2*pi*f*(t - onset)) [N m] and
      lateral force lateral_force_n*sin(...) [N] at the CG, evaluated at every RK4 stage.
    """

    def __init__(self, params: VehicleParams, mu: float, dt: float = 1e-3, x0: float = 0.0,
                 y0: float = 0.0, heading0: float = 0.0, speed0: float = 0.0,
                 faults: Sequence[FaultSpec] = ()) -> None:
        """Vehicle at rest on its static loads, or rolling straight at ``speed0`` [m/s].

        ``mu``: road friction coefficient [0.05, 2]; ``dt``: RK4 step [s], (0, 0.01];
        (x0, y0) [m], heading0 [rad]: initial pose; wheels start free-rolling
        (omega = speed0/r), steering centred, motor torques 0.
        """
        if not (math.isfinite(dt) and 0.0 < dt <= 0.01):
            raise ValueError(f"dt = {dt!r} s is out of range (0, 0.01]")
        for name, value in (("x0", x0), ("y0", y0), ("heading0", heading0), ("speed0", speed0)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        self.params = params
        self.dt = float(dt)
        self._mu = float(mu)
        self._p = pack_params(params, mu)
        self._k = 0
        x = np.zeros(K.N_STATE)
        x[K.S_X] = x0
        x[K.S_Y] = y0
        x[K.S_PSI] = heading0
        x[K.S_VX] = speed0
        x[K.S_OMEGA:K.S_OMEGA + 4] = speed0 / params.r
        self._x = x
        self._faults: list[FaultSpec] = []
        self._table = np.zeros((0, K.N_FAULT_COL))
        self._u = np.zeros(K.N_INPUT)
        for spec in faults:
            self.add_fault(spec)

    # --- time and state ------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Current time [s] = steps taken * dt."""
        return self._k * self.dt

    @property
    def step_count(self) -> int:
        """Number of RK4 steps taken since construction."""
        return self._k

    @property
    def state(self) -> FloatArray:
        """Copy of the state vector (layout ``vehicle_sim._kernel.S_*``)."""
        return self._x.copy()

    @property
    def mu(self) -> float:
        """Road friction coefficient."""
        return self._mu

    @property
    def faults(self) -> list[FaultSpec]:
        """Every fault added so far, active or not, in the order added."""
        return list(self._faults)

    # --- faults ----------------------------------------------------------------------------
    def add_fault(self, spec: FaultSpec) -> None:
        """Inject a fault; it acts from the first step whose start time is >= spec.onset_s."""
        row = fault_row(spec)
        self._faults.append(spec)
        self._table = np.ascontiguousarray(np.vstack([self._table, row]))

    def active_faults(self, t: float | None = None) -> list[FaultSpec]:
        """Faults acting at time t (default: now), i.e. those with ``spec.active(t)``."""
        when = self.t if t is None else t
        return [spec for spec in self._faults if spec.active(when)]

    # --- integration ---------------------------------------------------------------------------
    def advance(self, n_steps: int, inputs: PlantInputs) -> None:
        """Integrate ``n_steps`` RK4 steps of dt with ``inputs`` held (zero-order hold).

        Raises ValueError (state unchanged) if a command is NaN/inf or malformed, and
        FloatingPointError if the state stops being finite.
        """
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        front, rear, rear_torque = inputs.front_steer, inputs.rear_steer, inputs.rear_steer_torque
        torque = inputs.wheel_torque
        # The commands as the nodes build them (floats, 4 float64 torques) are checked,
        # stored and integrated in one compiled call; any other form (ints, numpy scalars,
        # lists, ...) takes the general path below, which converts them as numpy does.
        if (type(n_steps) is int and type(front) is float and type(rear) is float
                and type(rear_torque) is float and type(torque) is np.ndarray
                and torque.dtype is _FLOAT64 and torque.shape == _SHAPE_4):
            code = K.advance_held(self._x, self._k, n_steps, self.dt, self._p, self._u,
                                  self._table, front, rear, rear_torque,
                                  1.0 if inputs.rear_torque_mode else 0.0, torque)
            if code == K.INPUTS_NOT_FINITE:
                raise ValueError(f"non-finite or malformed plant inputs refused: {inputs!r}")
            self._k += n_steps
            if code == K.STATE_NOT_FINITE:
                raise FloatingPointError(
                    f"plant state is not finite at t = {self.t:.4f} s: {self._x}")
            return
        if not inputs_finite(inputs):
            raise ValueError(f"non-finite or malformed plant inputs refused: {inputs!r}")
        u = self._u
        u[K.U_DF] = inputs.front_steer
        u[K.U_DR] = inputs.rear_steer
        u[K.U_UR] = inputs.rear_steer_torque
        u[K.U_MODE] = 1.0 if inputs.rear_torque_mode else 0.0
        u[K.U_T:K.U_T + 4] = inputs.wheel_torque
        if n_steps == 0:
            return
        finite = K.advance(self._x, self._k, int(n_steps), self.dt, self._p, u, self._table)
        self._k += int(n_steps)
        if not finite:
            raise FloatingPointError(f"plant state is not finite at t = {self.t:.4f} s: {self._x}")

    # --- outputs -------------------------------------------------------------------------------
    def truth(self) -> PlantTruth:
        """Ground truth now, evaluated with the inputs of the last advance call."""
        buf = np.empty(K.N_TRUTH)
        (t, x, y, heading, vx, vy, yaw_rate, sideslip, ax, ay, front_angle, front_rate,
         rear_angle, rear_rate, front_applied, rear_applied, rear_torque, yaw_moment,
         lateral_force, torque_mode) = K.truth_outputs(self._x, self._k, self.dt, self._p,
                                                       self._u, self._table, buf)
        return frozen_instance(PlantTruth, {
            't': t,
            'x': x,
            'y': y,
            'heading': heading,
            'vx': vx,
            'vy': vy,
            'yaw_rate': yaw_rate,
            'sideslip': sideslip,
            # CPython's own hypot (not the C library's, which numba calls)
            'speed': math.hypot(vx, vy),
            'ax': ax,
            'ay': ay,
            # disjoint slices of this call's own buffer (nothing else holds or writes it)
            'wheel_speed': buf[_OMEGA],
            'front_steer_angle': front_angle,
            'front_steer_rate': front_rate,
            'rear_steer_angle': rear_angle,
            'rear_steer_rate': rear_rate,
            'applied_torque': buf[_TDEL],
            'Fx': buf[_FX],
            'Fy': buf[_FY],
            'Fz': buf[_FZ],
            'slip_angle': buf[_ALPHA],
            'slip_ratio': buf[_KAPPA],
            'front_steer_applied': front_applied,
            'rear_steer_applied': rear_applied,
            'rear_steer_torque_applied': rear_torque,
            'rear_torque_mode': torque_mode,
            'yaw_moment_disturbance': yaw_moment,
            'lateral_force_disturbance': lateral_force,
        })
