"""Compiled sample of :class:`vehicle_sim.sensors.Sensors` (truth + bias + std * N(0, 1), docs/
equations.md 1.11): ``Sensors.measure`` calls :func:`measure_kernel`, and so can other numba code
(a fused period loop).

The readable form is ``vehicle_sim.sensors.measure_reference``; this module writes the same
scalar operations, in the same order (IEEE results, no fastmath), on

* ``consts``: each normal draw's standard deviation and bias, packed once by
  :func:`pack_constants` (indices ``C_*``, draws in the ``vehicle_sim.sensors`` order);
* ``z``: the sample's standard normal variates, drawn in Python by the Sensors' generators
  (indices ``Z_*``): the kernel draws nothing, so the noise sequence is numpy's.

Pure numba and numpy; no ROS imports.
"""
from __future__ import annotations

from typing import Final, TYPE_CHECKING

from numba import njit
import numpy as np
from numpy.typing import NDArray

from vehicle_sim._kernel import wrap_angle

if TYPE_CHECKING:
    from vehicle_sim.sensors import SensorConfig

FloatArray = NDArray[np.float64]

#: Normal draws of ``default_rng(seed)`` per sample, in order: yaw 1, accel 2 (ax, ay), wheels
#: 4, steer angles 2 (front, rear), steer rates 2 (front, rear), position 2 (x, y), heading 1,
#: speed 1, course 1; then the 4 of the motor-torque stream ``default_rng([seed, 1])``.
(Z_YAW_RATE, Z_AX, Z_AY, Z_WHEEL, Z_FRONT_ANGLE, Z_REAR_ANGLE, Z_FRONT_RATE, Z_REAR_RATE, Z_X,
 Z_Y, Z_HEADING, Z_SPEED, Z_COURSE, Z_TORQUE) = (0, 1, 2, 3, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16)
N_MAIN_DRAWS: Final[int] = 16
N_DRAWS: Final[int] = 20

# consts: the std of draw i at C_STD + i, its bias at C_BIAS + i (i < N_DRAWS)
C_STD: Final[int] = 0
C_BIAS: Final[int] = N_DRAWS
N_CONSTANTS: Final[int] = 2 * N_DRAWS

# out: the measured wheel speeds, then the motor torque estimates (4 each)
O_WHEEL: Final[int] = 0
O_TORQUE: Final[int] = 4
N_OUT: Final[int] = 8


def pack_constants(config: SensorConfig) -> FloatArray:
    """Standard deviation and bias of every draw (``Z_*`` order) of ``config``."""
    c = config
    std = ([c.yaw_rate_noise_std] + [c.accel_noise_std] * 2 + [c.wheel_speed_noise_std] * 4
           + [c.steer_angle_noise_std] * 2 + [c.steer_rate_noise_std] * 2
           + [c.position_noise_std] * 2
           + [c.heading_noise_std, c.speed_noise_std, c.course_noise_std]
           + [c.motor_torque_noise_std] * 4)
    bias = ([c.yaw_rate_bias] + [c.accel_bias] * 2 + [c.wheel_speed_bias] * 4
            + [c.steer_angle_bias] * 2 + [c.steer_rate_bias] * 2 + [c.position_bias] * 2
            + [c.heading_bias, c.speed_bias, c.course_bias] + [c.motor_torque_bias] * 4)
    consts = np.array(std + bias, dtype=np.float64)
    assert consts.shape == (N_CONSTANTS,)
    return consts


@njit(cache=True)
def measure_kernel(consts: np.ndarray, z: np.ndarray, yaw_rate: float, ax: float, ay: float,
                   front_steer_angle: float, front_steer_rate: float, rear_steer_angle: float,
                   rear_steer_rate: float, x: float, y: float, heading: float, speed: float,
                   sideslip: float, wheel_speed: np.ndarray, applied_torque: np.ndarray,
                   out: np.ndarray
                   ) -> tuple[float, float, float, float, float, float, float, float, float,
                              float, bool, float, float]:
    """One sample of every channel from the truth's values and the draws ``z``.

    Fills ``out`` (``O_*``: wheel speeds, motor torques) and returns (yaw rate, ax, ay, front
    angle, front rate, rear angle, rear rate, x, y, heading, heading noisy, speed, course).
    A zero-noise channel adds exactly 0.0, so it reports the truth; the heading is wrapped
    only when its error is not 0 (heading noisy False: the caller reports the truth's own
    heading). Course over ground = wrap(heading + sideslip + error)."""
    e = np.empty(N_DRAWS)  # every draw's error: bias + std * N(0, 1)
    for i in range(N_DRAWS):
        e[i] = consts[C_BIAS + i] + consts[C_STD + i] * z[i]
    for i in range(4):
        out[O_WHEEL + i] = wheel_speed[i] + e[Z_WHEEL + i]
        out[O_TORQUE + i] = applied_torque[i] + e[Z_TORQUE + i]
    noisy = e[Z_HEADING] != 0.0
    return (yaw_rate + e[Z_YAW_RATE], ax + e[Z_AX], ay + e[Z_AY],
            front_steer_angle + e[Z_FRONT_ANGLE], front_steer_rate + e[Z_FRONT_RATE],
            rear_steer_angle + e[Z_REAR_ANGLE], rear_steer_rate + e[Z_REAR_RATE],
            x + e[Z_X], y + e[Z_Y],
            wrap_angle(heading + e[Z_HEADING]) if noisy else heading, noisy,
            speed + e[Z_SPEED], wrap_angle(heading + sideslip + e[Z_COURSE]))
