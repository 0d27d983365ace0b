"""
The vehicle's actuators as a healthy model: the front angle servo and the four motor lags,
pure numpy + numba (no rclpy). One source of truth for both users:

* the plant (:mod:`vehicle_sim._kernel`) integrates :func:`servo_accel` inside its state;
* the fault detectors (:mod:`fault_monitor.features`) and the campaigns' observability rule
  (docs/equations.md 3.7) run :class:`ActuatorModel`, a twin fed with the commands the
  actuators were given, and compare what the actuators report (or truly deliver) with it:
  the classic actuator-level residual of fault diagnosis.

Model (docs/equations.md 1.2 actuators): the front road-wheel angle follows a rate-limited
first-order lag (``front_steer_tau``, ``front_steer_rate_max``) tracked by an inner velocity
loop (``steer_velocity_tau``), stopped at +-``front_steer_max``; each motor's torque follows a
first-order lag ``motor_tau`` of its command clamped to +-``motor_torque_max``. Commands are
held over a control period of ``substeps`` classical RK4 steps of ``dt`` (the plant's step),
from the plant's initial state (centred, at rest, 0 N m). These states are decoupled from the
rest of the plant's, so on a fault-free run the model equals the plant's actuators bit for bit
(tested): the RK4 arithmetic below is the plant's, component by component.

numba's disk cache checks only a kernel's own file: after editing :func:`servo_accel`, clear
the cache (``find src -name '*.nb[ic]' -delete``) or the plant keeps the old one compiled in.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from ftc_common.vehicle import VehicleParams

#: model parameter vector layout (:func:`model_params`)
(M_TAU, M_RATE, M_TAU_V, M_LIMIT, M_TAU_M, M_TMAX) = range(6)
#: model state layout: front angle [rad], its rate [rad/s], four motor torques [N m]
(X_ANGLE, X_RATE, X_TQ) = (0, 1, 2)
N_MODEL_STATE = 6


@njit(cache=True)
def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True)
def servo_accel(angle: float, rate: float, target: float, tau: float, rate_max: float,
                tau_v: float) -> float:
    """Angle servo: rate-limited first-order lag tracked by a velocity loop; returns d_ddot."""
    v_des = clamp((target - angle) / tau, -rate_max, rate_max)
    return (v_des - rate) / tau_v


@njit(cache=True)
def model_period(q: np.ndarray, m: np.ndarray, front_cmd: float, torque_cmd: np.ndarray,
                 substeps: int, dt: float) -> None:
    """Advance the model state ``q`` (layout ``X_*``) over one period of ``substeps`` RK4
    steps of dt with the commands held (``m``: :func:`model_params`)."""
    half = 0.5 * dt
    sixth = dt / 6.0
    tau, rate_max, tau_v, limit = m[M_TAU], m[M_RATE], m[M_TAU_V], m[M_LIMIT]
    tau_m, t_max = m[M_TAU_M], m[M_TMAX]
    tgt = clamp(front_cmd, -limit, limit)
    df = q[X_ANGLE]
    dfd = q[X_RATE]
    for _ in range(substeps):
        a1 = dfd
        b1 = servo_accel(df, dfd, tgt, tau, rate_max, tau_v)
        a2 = dfd + half * b1
        b2 = servo_accel(df + half * a1, a2, tgt, tau, rate_max, tau_v)
        a3 = dfd + half * b2
        b3 = servo_accel(df + half * a2, a3, tgt, tau, rate_max, tau_v)
        a4 = dfd + dt * b3
        b4 = servo_accel(df + dt * a3, a4, tgt, tau, rate_max, tau_v)
        df += sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        dfd += sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        if df > limit:              # the plant's inelastic end stop
            df = limit
            if dfd > 0.0:
                dfd = 0.0
        elif df < -limit:
            df = -limit
            if dfd < 0.0:
                dfd = 0.0
    q[X_ANGLE] = df
    q[X_RATE] = dfd
    for i in range(4):
        c = clamp(torque_cmd[i], -t_max, t_max)
        y = q[X_TQ + i]
        for _ in range(substeps):
            c1 = (c - y) / tau_m
            c2 = (c - (y + half * c1)) / tau_m
            c3 = (c - (y + half * c2)) / tau_m
            c4 = (c - (y + dt * c3)) / tau_m
            y = y + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        q[X_TQ + i] = y


@njit(cache=True)
def model_response(m: np.ndarray, front_cmd: np.ndarray, torque_cmd: np.ndarray,
                   substeps: int, dt: float, out: np.ndarray) -> None:
    """The model state at each period boundary (``out[k]``, k = 0..n) of commands
    ``front_cmd[k]``, ``torque_cmd[k, :]`` held over period k, from the initial state."""
    q = np.zeros(N_MODEL_STATE)
    out[0, :] = q
    for k in range(front_cmd.shape[0]):
        model_period(q, m, front_cmd[k], torque_cmd[k], substeps, dt)
        out[k + 1, :] = q


def model_params(vehicle: VehicleParams) -> NDArray[np.float64]:
    """The model's parameter vector (layout ``M_*``) from a vehicle's parameters."""
    m = np.empty(6)
    m[M_TAU], m[M_RATE] = vehicle.front_steer_tau, vehicle.front_steer_rate_max
    m[M_TAU_V], m[M_LIMIT] = vehicle.steer_velocity_tau, vehicle.front_steer_max
    m[M_TAU_M], m[M_TMAX] = vehicle.motor_tau, vehicle.motor_torque_max
    return m


class ActuatorModel:
    """
    The healthy actuators of ``vehicle`` stepped period by period: :meth:`step` takes the
    commands held over the coming period and returns the model's front angle [rad] and motor
    torques [N m] at its end; :meth:`response` runs a whole command series at once.
    """

    def __init__(self, vehicle: VehicleParams, dt: float, substeps: int) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        if not (dt > 0.0):
            raise ValueError(f'dt must be > 0 s, got {dt!r}')
        self.dt = float(dt)
        self.substeps = substeps
        self._m = model_params(vehicle)
        self._cmd = np.zeros(4)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (centred, at rest, 0 N m)."""
        self.state = np.zeros(N_MODEL_STATE)

    @property
    def front_angle(self) -> float:
        return float(self.state[X_ANGLE])

    @property
    def torques(self) -> NDArray[np.float64]:
        return self.state[X_TQ:X_TQ + 4]

    def step(self, front_cmd: float, torque_cmd: ArrayLike) -> None:
        """Hold the commands over one period (the state then is the period's end)."""
        cmd = self._cmd
        cmd[:] = torque_cmd
        model_period(self.state, self._m, float(front_cmd), cmd, self.substeps, self.dt)

    def response(self, front_cmd: ArrayLike, torque_cmd: ArrayLike
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The front angle (n+1,) and the torques (n+1, 4) at the period boundaries of the
        commands ``front_cmd`` (n,) and ``torque_cmd`` (n, 4), from the initial state."""
        front = np.ascontiguousarray(front_cmd, dtype=np.float64)
        torque = np.ascontiguousarray(torque_cmd, dtype=np.float64)
        if front.ndim != 1 or torque.shape != (front.shape[0], 4):
            raise ValueError(f'commands must be (n,) and (n, 4); got {front.shape} and {torque.shape}')
        out = np.empty((front.shape[0] + 1, N_MODEL_STATE))
        model_response(self._m, front, torque, self.substeps, self.dt, out)
        return out[:, X_ANGLE].copy(), out[:, X_TQ:X_TQ + 4].copy()

    def warm(self) -> None:
        """Compile (or load from numba's disk cache) the kernels on a scratch state."""
        saved = self.state.copy()
        self.step(0.0, self._cmd)
        self.state = saved


__all__ = ['ActuatorModel', 'model_params', 'model_period', 'model_response', 'servo_accel']
