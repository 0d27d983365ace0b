"""Sensor models: truth + constant bias + white Gaussian noise, reproducible from a seed.

One :class:`SensorConfig` field pair per channel, ``<channel>_noise_std`` (standard deviation)
and ``<channel>_bias`` (constant offset), in the channel's unit; zeros (the defaults) give the
exact truth. Channels: ``yaw_rate`` [rad/s], ``accel`` [m/s^2] (ax and ay), ``wheel_speed``
[rad/s] (all four), ``steer_angle`` [rad] (front and rear), ``steer_rate`` [rad/s] (front and
rear), ``position`` [m] (x and y), ``heading`` [rad], ``speed`` [m/s], ``course`` [rad],
``motor_torque`` [N m] (all four: the inverters' torque estimate from phase currents, not the
torque the motors truly deliver). docs/equations.md 1.11 sizes the seed-000 boundary layers at
~3x typical noise (gyro, heading, RTK position).

Every :meth:`Sensors.measure` call draws the same number of normal variates in a fixed order,
whatever the configuration, so one channel's noise realisation does not change when another
channel's standard deviation does. The motor torques come from a stream of their own
(``default_rng([seed, 1])``), added after the others existed: every other channel's
realisation of a seed is what it was before the torque channel.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.plant import PlantTruth, frozen_instance
from ftc_common.angles import wrap_angle

FloatArray = NDArray[np.float64]

CHANNELS = ("yaw_rate", "accel", "wheel_speed", "steer_angle", "steer_rate", "position",
            "heading", "speed", "course", "motor_torque")


@dataclass(frozen=True)
class SensorConfig:
    """Noise standard deviation (>= 0) and constant bias of each channel; defaults are ideal."""

    yaw_rate_noise_std: float = 0.0     # [rad/s]
    yaw_rate_bias: float = 0.0          # [rad/s]
    accel_noise_std: float = 0.0        # [m/s^2] ax and ay
    accel_bias: float = 0.0             # [m/s^2] ax and ay
    wheel_speed_noise_std: float = 0.0  # [rad/s] each wheel
    wheel_speed_bias: float = 0.0       # [rad/s] each wheel
    steer_angle_noise_std: float = 0.0  # [rad] front and rear
    steer_angle_bias: float = 0.0       # [rad] front and rear
    steer_rate_noise_std: float = 0.0   # [rad/s] front and rear
    steer_rate_bias: float = 0.0        # [rad/s] front and rear
    position_noise_std: float = 0.0     # [m] x and y
    position_bias: float = 0.0          # [m] x and y
    heading_noise_std: float = 0.0      # [rad]
    heading_bias: float = 0.0           # [rad]
    course_noise_std: float = 0.0   # [rad] GNSS course over ground (velocity direction)
    course_bias: float = 0.0
    speed_noise_std: float = 0.0        # [m/s]
    speed_bias: float = 0.0             # [m/s]
    motor_torque_noise_std: float = 0.0  # [N m] each wheel motor's torque estimate
    motor_torque_bias: float = 0.0       # [N m]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"sensor {f.name} must be a finite number, got {value!r}")
            if f.name.endswith("_noise_std") and value < 0.0:
                raise ValueError(f"sensor {f.name} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class Measurement:
    """What the sensors report at time t (wheel arrays in WHEELS order)."""

    t: float                   # [s] time of the underlying truth
    yaw_rate: float            # [rad/s] gyro z
    ax: float                  # [m/s^2] body-frame accelerometer x (incl. centripetal)
    ay: float                  # [m/s^2] body-frame accelerometer y (incl. centripetal)
    wheel_speed: FloatArray    # [rad/s]
    front_steer_angle: float   # [rad] front road-wheel angle
    front_steer_rate: float    # [rad/s]
    rear_steer_angle: float    # [rad] rear road-wheel angle
    rear_steer_rate: float     # [rad/s]
    x: float                   # [m] global position of the CG
    y: float                   # [m]
    heading: float             # [rad] wrapped to [-pi, pi)
    speed: float               # [m/s] ground speed (PlantTruth.speed)
    course: float = 0.0        # [rad] direction of the ground velocity (heading + sideslip), GNSS
    #: [N m] the motors' torque estimates (WHEELS order; the true applied torque + noise)
    applied_torque: FloatArray | None = None


#: Normal variates per sample: yaw 1, accel 2, wheels 4, steer angles 2, steer rates 2,
#: position 2, heading 1, speed 1, course 1.
_N_DRAWS = 16




class Sensors:
    """Noisy measurements of :class:`vehicle_sim.plant.PlantTruth` from ``default_rng(seed)``."""

    def __init__(self, config: SensorConfig, seed: int) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed)
        c = config
        self._torque_rng = np.random.default_rng([seed, 1])
        self._torque_std, self._torque_bias = c.motor_torque_noise_std, c.motor_torque_bias
        self._std = np.array(
            [c.yaw_rate_noise_std] + [c.accel_noise_std] * 2 + [c.wheel_speed_noise_std] * 4
            + [c.steer_angle_noise_std] * 2 + [c.steer_rate_noise_std] * 2
            + [c.position_noise_std] * 2 + [c.heading_noise_std, c.speed_noise_std, c.course_noise_std])
        self._bias = np.array(
            [c.yaw_rate_bias] + [c.accel_bias] * 2 + [c.wheel_speed_bias] * 4
            + [c.steer_angle_bias] * 2 + [c.steer_rate_bias] * 2
            + [c.position_bias] * 2 + [c.heading_bias, c.speed_bias, c.course_bias])
        assert self._std.shape == (_N_DRAWS,)

    def measure(self, truth: PlantTruth) -> Measurement:
        """One sample of every channel: truth + bias + std * N(0, 1)."""
        noise = self._bias + self._std * self._rng.standard_normal(_N_DRAWS)
        # python floats of the same values (float + float64 rounds as float + float; float()
        # keeps a truth given as numpy scalars a float)
        e = noise.tolist()
        # A zero-noise channel adds exactly 0.0 (or -0.0), so it reports the truth unchanged.
        heading = truth.heading
        torque = truth.applied_torque + (self._torque_bias + self._torque_std
                                         * self._torque_rng.standard_normal(4))
        return frozen_instance(Measurement, {
            't': truth.t,
            'yaw_rate': float(truth.yaw_rate + e[0]),
            'ax': float(truth.ax + e[1]),
            'ay': float(truth.ay + e[2]),
            'wheel_speed': truth.wheel_speed + noise[3:7],
            'front_steer_angle': float(truth.front_steer_angle + e[7]),
            'front_steer_rate': float(truth.front_steer_rate + e[9]),
            'rear_steer_angle': float(truth.rear_steer_angle + e[8]),
            'rear_steer_rate': float(truth.rear_steer_rate + e[10]),
            'x': float(truth.x + e[11]),
            'y': float(truth.y + e[12]),
            'heading': wrap_angle(heading + e[13]) if e[13] != 0.0 else heading,
            'speed': float(truth.speed + e[14]),
            'course': wrap_angle(heading + truth.sideslip + e[15]),
            'applied_torque': torque,
        })
