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
from vehicle_sim import sensors_kernel as SK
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


#: Normal variates per sample of ``default_rng(seed)`` (vehicle_sim.sensors_kernel.Z_*): yaw 1,
#: accel 2, wheels 4, steer angles 2, steer rates 2, position 2, heading 1, speed 1, course 1.
_N_DRAWS = SK.N_MAIN_DRAWS
_FLOAT64 = np.dtype(np.float64)
_SHAPE_4 = (4,)
_WHEEL, _TORQUE = slice(SK.O_WHEEL, SK.O_WHEEL + 4), slice(SK.O_TORQUE, SK.O_TORQUE + 4)


def _all_float(values: tuple[object, ...]) -> bool:
    """True if every value is exactly a python float."""
    for value in values:
        if type(value) is not float:
            return False
    return True


def measure_reference(consts: FloatArray, z: FloatArray, truth: PlantTruth) -> Measurement:
    """The readable form of one sample: truth + bias + std * z, with ``consts`` of
    ``sensors_kernel.pack_constants`` and the sample's draws ``z`` (``sensors_kernel.Z_*``:
    the 16 of ``default_rng(seed)``, then the 4 motor-torque ones). Any truth (numpy scalars,
    ...): the values and types of numpy and python arithmetic."""
    std, bias = consts[SK.C_STD:SK.C_STD + SK.N_DRAWS], consts[SK.C_BIAS:SK.C_BIAS + SK.N_DRAWS]
    main, tq = slice(0, _N_DRAWS), slice(SK.Z_TORQUE, SK.N_DRAWS)
    noise = bias[main] + std[main] * z[main]
    # python floats of the same values (float + float64 rounds as float + float; float()
    # keeps a truth given as numpy scalars a float)
    e = noise.tolist()
    # A zero-noise channel adds exactly 0.0 (or -0.0), so it reports the truth unchanged.
    heading = truth.heading
    torque = truth.applied_torque + (bias[tq] + std[tq] * z[tq])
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


class Sensors:
    """Noisy measurements of :class:`vehicle_sim.plant.PlantTruth` from ``default_rng(seed)``."""

    def __init__(self, config: SensorConfig, seed: int) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed)
        self._torque_rng = np.random.default_rng([seed, 1])
        self._consts = SK.pack_constants(config)
        # the sample's draws (sensors_kernel.Z_*), drawn in place by the two generators
        self._z = np.empty(SK.N_DRAWS)
        self._z_main = self._z[:_N_DRAWS]
        self._z_torque = self._z[SK.Z_TORQUE:]

    def measure(self, truth: PlantTruth) -> Measurement:
        """One sample of every channel: truth + bias + std * N(0, 1)."""
        # the same variates as standard_normal(16) and standard_normal(4), in that order
        self._rng.standard_normal(out=self._z_main)
        self._torque_rng.standard_normal(out=self._z_torque)
        t = truth
        scalars = (t.yaw_rate, t.ax, t.ay, t.front_steer_angle, t.front_steer_rate,
                   t.rear_steer_angle, t.rear_steer_rate, t.x, t.y, t.heading, t.speed,
                   t.sideslip)
        wheel, torque = t.wheel_speed, t.applied_torque
        # A truth of python floats and 4 float64 (Plant.truth's) runs compiled; any other
        # (numpy or int scalars, ...) the readable form, whose numpy arithmetic and result
        # types the kernel would not reproduce (e.g. float32 sums, numpy-scalar headings).
        if not (_all_float(scalars) and type(wheel) is np.ndarray and wheel.dtype is _FLOAT64
                and wheel.shape == _SHAPE_4 and type(torque) is np.ndarray
                and torque.dtype is _FLOAT64 and torque.shape == _SHAPE_4):
            return measure_reference(self._consts, self._z, truth)
        out = np.empty(SK.N_OUT)
        (yaw_rate, ax, ay, front_angle, front_rate, rear_angle, rear_rate, x, y, heading,
         heading_noisy, speed, course) = SK.measure_kernel(self._consts, self._z, *scalars,
                                                           wheel, torque, out)
        return frozen_instance(Measurement, {
            't': t.t,
            'yaw_rate': yaw_rate,
            'ax': ax,
            'ay': ay,
            'wheel_speed': out[_WHEEL],
            'front_steer_angle': front_angle,
            'front_steer_rate': front_rate,
            'rear_steer_angle': rear_angle,
            'rear_steer_rate': rear_rate,
            'x': x,
            'y': y,
            # a noise-free heading is the truth's own value
            'heading': heading if heading_noisy else t.heading,
            'speed': speed,
            'course': course,
            'applied_torque': out[_TORQUE],
        })
