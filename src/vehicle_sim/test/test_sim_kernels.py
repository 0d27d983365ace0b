"""The compiled per-sample paths of the simulator equal their readable forms, bit for bit.

Plant.truth (``_kernel.truth_outputs``), Plant.advance (``_kernel.advance_held``) and
Sensors.measure (``sensors_kernel.measure_kernel``) do the same IEEE operations in the same
order as the python they replace (no fastmath; atan2 and fmod are the C library's, as in
CPython; hypot stays in python), so every comparison here is exact (``==`` on the bits), not
a tolerance.
"""
from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest
from numba import njit

from ftc_common.angles import wrap_angle
from ftc_common.vehicle import load_vehicle_params
from vehicle_sim import _kernel as K, sensors_kernel as SK
from vehicle_sim.faults import FaultSpec
from vehicle_sim.plant import Plant, PlantInputs, PlantTruth
from vehicle_sim.sensors import Measurement, SensorConfig, Sensors, measure_reference

PARAMS = load_vehicle_params()
SPECIAL = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, math.pi / 2,
           1e-300, 5e-324, -5e-324, 1e6, -1e7, 1e300, -1e300, math.inf, -math.inf, math.nan,
           -math.nan, 1.0, -1.0]
FAULTS = (
    FaultSpec('front_steer_gain', 'front_steer', 1.6, 0.05, 0.25),
    FaultSpec('front_steer_efficiency', 'front_steer', 0.6, 0.3),
    FaultSpec('steer_stuck', 'front_steer', 0.0, 0.45, 0.5),
    FaultSpec('steer_stuck', 'rear_steer', 0.0, 0.55, 0.6),
    FaultSpec('steer_offset', 'front_steer', 0.02, 0.1),
    FaultSpec('steer_offset', 'rear_steer', -0.01, 0.15),
    FaultSpec('motor_loss', 'front_right', 0.5, 0.2),
    FaultSpec('motor_dead', 'rear_left', 0.0, 0.35, 0.5),
    FaultSpec('dynamic_input', 'body', 1500.0, 0.1, frequency_hz=2.0, lateral_force_n=400.0),
)
NOISY = SensorConfig(yaw_rate_noise_std=0.01, yaw_rate_bias=0.002, accel_noise_std=0.1,
                     accel_bias=-0.2, wheel_speed_noise_std=0.2, wheel_speed_bias=0.1,
                     steer_angle_noise_std=0.002, steer_angle_bias=0.001,
                     steer_rate_noise_std=0.01, steer_rate_bias=-0.003, position_noise_std=0.05,
                     position_bias=0.4, heading_noise_std=0.3, heading_bias=0.01,
                     course_noise_std=0.2, course_bias=-0.02, speed_noise_std=0.1,
                     speed_bias=0.05, motor_torque_noise_std=4.0, motor_torque_bias=2.0)


def _bits(value: object) -> object:
    """A value in a form whose == is bit equality (floats by their bytes, NaNs included)."""
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, float):
        return (type(value), struct.pack('<d', value))
    return (type(value), value)


def _same(a: object, b: object) -> bool:
    """Same dataclass, same fields in the same order, each bit for bit of the same type."""
    return type(a) is type(b) and list(vars(a)) == list(vars(b)) and all(
        _bits(x) == _bits(y) for x, y in zip(vars(a).values(), vars(b).values()))


def _truth_reference(plant: Plant) -> PlantTruth:
    """Plant.truth's readable form: the kernel's aux outputs and the state, read in python."""
    aux = np.empty(K.N_AUX)
    K.outputs(plant._x, plant._k, plant.dt, plant._p, plant._u, plant._table, aux)
    x = plant._x.tolist()
    a = aux.tolist()
    vx, vy = x[K.S_VX], x[K.S_VY]
    return PlantTruth(
        t=plant._k * plant.dt, x=x[K.S_X], y=x[K.S_Y], heading=wrap_angle(x[K.S_PSI]), vx=vx,
        vy=vy, yaw_rate=x[K.S_R], sideslip=math.atan2(vy, vx), speed=math.hypot(vx, vy),
        ax=a[K.A_AX], ay=a[K.A_AY], wheel_speed=plant._x[K.S_OMEGA:K.S_OMEGA + 4].copy(),
        front_steer_angle=x[K.S_DF], front_steer_rate=a[K.A_DF_RATE],
        rear_steer_angle=a[K.A_DR_WHEEL], rear_steer_rate=a[K.A_DR_RATE],
        applied_torque=aux[K.A_TDEL:K.A_TDEL + 4], Fx=aux[K.A_FX:K.A_FX + 4],
        Fy=aux[K.A_FY:K.A_FY + 4], Fz=aux[K.A_FZ:K.A_FZ + 4],
        slip_angle=aux[K.A_ALPHA:K.A_ALPHA + 4], slip_ratio=aux[K.A_KAPPA:K.A_KAPPA + 4],
        front_steer_applied=a[K.A_DF_CMD], rear_steer_applied=a[K.A_DR_CMD],
        rear_steer_torque_applied=a[K.A_UR], rear_torque_mode=bool(plant._u[K.U_MODE] > 0.5),
        yaw_moment_disturbance=a[K.A_MDIST], lateral_force_disturbance=a[K.A_FDIST])


def _commands(k: int) -> PlantInputs:
    """Varied commands of period k: steering sines, both rear modes, differential torques."""
    t = 0.01 * k
    return PlantInputs(front_steer=0.04 * math.sin(7.0 * t), rear_steer=0.02 * math.cos(5.0 * t),
                       rear_steer_torque=30.0 * math.sin(9.0 * t), rear_torque_mode=k % 40 >= 20,
                       wheel_torque=np.array([50.0, -20.0, 80.0, 10.0]) * math.cos(3.0 * t))


def test_wrap_angle_and_atan2_kernels_are_pythons():
    rng = np.random.default_rng(0)
    values = SPECIAL + list(rng.normal(0.0, 10.0, 2000)) + list(rng.normal(0.0, 1e5, 500)) \
        + [k * math.pi + d for k in range(-8, 9) for d in (0.0, 1e-15, -1e-15)]
    for v in map(float, values):
        assert _bits(K.wrap_angle(v)) == _bits(wrap_angle(v)), v
    for y in map(float, values[:300]):
        for x in map(float, SPECIAL + list(rng.normal(0.0, 3.0, 20))):
            assert _bits(K.py_atan2(y, x)) == _bits(math.atan2(y, x)), (y, x)


@pytest.mark.parametrize("speed0", [0.0, 18.0])
def test_truth_and_advance_equal_the_readable_forms(speed0):
    fast = Plant(PARAMS, mu=0.8, speed0=speed0, faults=FAULTS)
    slow = Plant(PARAMS, mu=0.8, speed0=speed0, faults=FAULTS)
    for k in range(80):
        assert _same(fast.truth(), _truth_reference(fast)), k
        inputs = _commands(k)
        fast.advance(10, inputs)
        # the general path: the same commands as numpy scalars and a list take inputs_finite
        slow.advance(np.int64(10), dataclasses.replace(
            inputs, front_steer=np.float64(inputs.front_steer),
            wheel_torque=list(inputs.wheel_torque)))
        assert np.array_equal(fast._u, slow._u) and fast.step_count == slow.step_count
        assert fast.state.tobytes() == slow.state.tobytes(), k
    assert _same(fast.truth(), slow.truth())


def test_advance_held_refuses_non_finite_commands_unchanged():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    plant.advance(5, _commands(3))
    x, u = plant.state, plant._u.copy()
    for bad in ({'front_steer': math.nan}, {'rear_steer': math.inf},
                {'rear_steer_torque': -math.inf},
                {'wheel_torque': np.array([0.0, math.nan, 0.0, 0.0])}):
        with pytest.raises(ValueError, match="non-finite"):
            plant.advance(0, dataclasses.replace(_commands(3), **bad))
        assert np.array_equal(plant.state, x) and np.array_equal(plant._u, u)
    assert plant.step_count == 5


def test_measure_kernel_equals_the_readable_form_and_numpys_draws():
    plant = Plant(PARAMS, mu=1.0, speed0=15.0, heading0=3.1)
    sensors = Sensors(NOISY, seed=4)
    main, torque = np.random.default_rng(4), np.random.default_rng([4, 1])
    consts = SK.pack_constants(NOISY)
    for k in range(150):
        truth = plant.truth()
        # the draws of the original code: standard_normal(16), then standard_normal(4)
        z = np.concatenate([main.standard_normal(16), torque.standard_normal(4)])
        meas = sensors.measure(truth)
        assert np.array_equal(sensors._z, z)
        assert _same(meas, measure_reference(consts, z, truth)), k
        plant.advance(10, _commands(k))


def test_measure_noise_free_heading_is_the_truths_and_odd_truths_take_the_readable_form():
    truth = Plant(PARAMS, mu=1.0, speed0=5.0).truth()
    quiet = Sensors(SensorConfig(position_noise_std=0.1), seed=2)
    for heading in SPECIAL:
        meas = quiet.measure(dataclasses.replace(truth, heading=heading))
        assert _bits(meas.heading) == _bits(heading)
    # numpy scalars keep their numpy types and arithmetic (the readable form's)
    odd = dataclasses.replace(truth, heading=np.float64(3.0), ay=np.float32(0.5))
    a, b = Sensors(NOISY, seed=9), Sensors(NOISY, seed=9)
    meas = a.measure(odd)
    assert type(meas.heading) is np.float64
    b._rng.standard_normal(out=b._z_main)
    b._torque_rng.standard_normal(out=b._z_torque)
    assert _same(meas, measure_reference(b._consts, b._z, odd))
    assert isinstance(meas, Measurement)


@njit(cache=False)
def _compiled_period(x, k, n, dt, p, u, faults, buf, consts, z, out):
    """A fused-loop caller: the three kernels from compiled code."""
    code = K.advance_held(x, k, n, dt, p, u, faults, 0.01, 0.0, 0.0, 0.0, np.full(4, 20.0))
    truth = K.truth_outputs(x, k + n, dt, p, u, faults, buf)
    meas = SK.measure_kernel(consts, z, truth[6], truth[8], truth[9], truth[10], truth[11],
                             truth[12], truth[13], truth[1], truth[2], truth[3], 0.0, truth[7],
                             buf[K.T_OMEGA:K.T_OMEGA + 4], buf[K.A_TDEL:K.A_TDEL + 4], out)
    return code, truth[3], meas[9]


def test_kernels_are_callable_from_compiled_code():
    plant = Plant(PARAMS, mu=1.0, speed0=10.0)
    ref = Plant(PARAMS, mu=1.0, speed0=10.0)
    z = np.random.default_rng(1).standard_normal(SK.N_DRAWS)
    buf, out = np.empty(K.N_TRUTH), np.empty(SK.N_OUT)
    code, heading, _ = _compiled_period(plant._x, 0, 10, plant.dt, plant._p, plant._u,
                                        plant._table, buf, SK.pack_constants(NOISY), z, out)
    ref.advance(10, PlantInputs(front_steer=0.01, wheel_torque=np.full(4, 20.0)))
    assert code == K.ADVANCED and plant._x.tobytes() == ref._x.tobytes()
    assert heading == ref.truth().heading
