"""Sensor noise and bias (vehicle_sim.sensors): exact truth without noise, seeded noise."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ftc_common.vehicle import load_vehicle_params
from vehicle_sim.plant import Plant, PlantInputs, PlantTruth
from vehicle_sim.sensors import Measurement, SensorConfig, Sensors

#: Field names the scenario loader passes to SensorConfig(**mapping); they must not change.
CONTRACT_FIELDS = {f"{ch}_{kind}" for ch in ("yaw_rate", "accel", "wheel_speed", "steer_angle",
                                             "position", "heading", "speed")
                   for kind in ("noise_std", "bias")}

NOISY = SensorConfig(yaw_rate_noise_std=0.01, accel_noise_std=0.1, wheel_speed_noise_std=0.2,
                     steer_angle_noise_std=0.002, steer_rate_noise_std=0.01,
                     position_noise_std=0.05, heading_noise_std=0.005, speed_noise_std=0.1)


def _truth() -> PlantTruth:
    plant = Plant(load_vehicle_params(), mu=1.0, speed0=15.0)
    plant.advance(700, PlantInputs(front_steer=0.03, rear_steer=0.01,
                                   wheel_torque=np.full(4, 40.0)))
    return plant.truth()


TRUTH = _truth()
# fields reported as-is from a PlantTruth field of the same name (course is derived)
MEASURED_FIELDS = [f.name for f in dataclasses.fields(Measurement) if f.name != "course"]


def _as_vector(m: Measurement) -> np.ndarray:
    return np.concatenate([np.atleast_1d(getattr(m, name)) for name in MEASURED_FIELDS])


def test_config_field_names_are_the_contract():
    names = {f.name for f in dataclasses.fields(SensorConfig)}
    assert CONTRACT_FIELDS <= names
    SensorConfig(**{name: 0.0 for name in CONTRACT_FIELDS})  # what the loader will do


def test_zero_noise_is_exactly_the_truth():
    m = Sensors(SensorConfig(), seed=1).measure(TRUTH)
    for name in MEASURED_FIELDS:
        assert np.array_equal(getattr(m, name), getattr(TRUTH, name)), name
    assert TRUTH.front_steer_rate != 0.0 or TRUTH.front_steer_angle != 0.0  # non-trivial truth
    # GNSS course over ground = direction of the ground velocity
    assert m.course == pytest.approx(math.atan2(TRUTH.vy, TRUTH.vx) + TRUTH.heading, abs=1e-12)


def test_noise_is_reproducible_from_the_seed():
    a, b, c = Sensors(NOISY, seed=7), Sensors(NOISY, seed=7), Sensors(NOISY, seed=8)
    for _ in range(5):
        va, vb, vc = (_as_vector(s.measure(TRUTH)) for s in (a, b, c))
        assert np.array_equal(va, vb)
        assert not np.array_equal(va, vc)


def test_one_channel_does_not_change_another_channels_noise():
    only_gyro = Sensors(SensorConfig(yaw_rate_noise_std=0.01), seed=3).measure(TRUTH)
    all_noisy = Sensors(NOISY, seed=3).measure(TRUTH)
    assert only_gyro.yaw_rate == all_noisy.yaw_rate and only_gyro.yaw_rate != TRUTH.yaw_rate


def test_noise_statistics_and_bias():
    # N = 20000 samples: the sample std has a relative standard error 1/sqrt(2N) = 0.5 %, so
    # 3 % is a 6-sigma bound; the mean's standard error is std/sqrt(N) = 0.7 % of std, so
    # 5 % of std is a 7-sigma bound.
    config = dataclasses.replace(NOISY, yaw_rate_bias=0.02, accel_bias=-0.3, position_bias=1.0)
    sensors = Sensors(config, seed=11)
    samples = [sensors.measure(TRUTH) for _ in range(20000)]
    checks = [("yaw_rate", 0.01, 0.02), ("ax", 0.1, -0.3), ("ay", 0.1, -0.3), ("x", 0.05, 1.0),
              ("speed", 0.1, 0.0), ("front_steer_angle", 0.002, 0.0),
              ("rear_steer_rate", 0.01, 0.0)]
    for name, std, bias in checks:
        err = np.array([getattr(m, name) for m in samples]) - getattr(TRUTH, name)
        assert err.std() == pytest.approx(std, rel=0.03), name
        assert err.mean() == pytest.approx(bias, abs=0.05 * std), name
    wheel_err = np.array([m.wheel_speed for m in samples]) - TRUTH.wheel_speed
    np.testing.assert_allclose(wheel_err.std(axis=0), 0.2, rtol=0.03)
    # The four wheel channels are independent draws.
    assert abs(np.corrcoef(wheel_err.T)[0, 1]) < 0.05  # 7 sigma for N = 20000


def test_heading_stays_wrapped():
    truth = dataclasses.replace(TRUTH, heading=math.pi - 1e-4)
    sensors = Sensors(SensorConfig(heading_noise_std=0.01), seed=5)
    headings = [sensors.measure(truth).heading for _ in range(200)]
    assert all(-math.pi <= h < math.pi for h in headings)
    assert min(headings) < -3.0 and max(headings) > 3.0  # noise crosses the wrap both ways


@pytest.mark.parametrize("bad", [{"accel_noise_std": -0.1}, {"heading_bias": math.nan},
                                 {"speed_noise_std": math.inf}, {"position_bias": "1"}])
def test_invalid_config_is_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SensorConfig(**bad)
