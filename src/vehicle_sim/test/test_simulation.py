"""Tests of vehicle_sim.simulation beyond the plant: the path projections it publishes."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vehicle_sim.plant import PlantInputs
from vehicle_sim.scenario import FrozenDict, load_scenario
from vehicle_sim.simulation import Simulation


def test_projections_start_at_s0_on_a_closed_circle():
    # steady_state_circle is one full turn: its end (s = 2 pi R = 314 m) is its start. With
    # GNSS noise the first sensed fix can lie just behind the start; a global first search
    # then tracked s from 314 m and ran onto the path's straight extension, and the car drove
    # straight on (campaign runs, |e| 194 m). Both projections must start on the s = 0 branch
    # and stay on the circle: |s_sensed - s_true| within a few noise sigmas (0.02 m).
    base = load_scenario('steady_state_circle')
    for seed in range(20):
        sc = dataclasses.replace(base, sensor_overrides=FrozenDict({'position_noise_std': 0.02}),
                                 seed=seed, duration_s=1.0)
        sim = Simulation(sc)
        inputs = PlantInputs()
        for _ in range(50):
            out = sim.outputs()
            assert abs(out.sensed.s - out.true.s) < 0.2, (seed, out.sensed.s, out.true.s)
            assert abs(out.true.s) < 20.0
            sim.step(inputs)


def test_per_period_values_are_complete_dataclass_instances():
    # Plant.truth, Sensors.measure and Simulation.outputs build their frozen dataclasses
    # without __init__ (plant.frozen_instance): every field set, equal to a normal build
    sc = dataclasses.replace(load_scenario('chen2019_case1_lane_change'),
                             sensor_overrides=FrozenDict({'position_noise_std': 0.02,
                                                          'heading_noise_std': 0.002}), seed=1)
    sim = Simulation(sc)
    for _ in range(20):
        sim.step(PlantInputs(front_steer=0.02, wheel_torque=np.full(4, 20.0)))
    out = sim.outputs()
    for value in (out, out.truth, out.measurement, out.sensed, out.true):
        names = {f.name for f in dataclasses.fields(value)}
        assert set(vars(value)) == names
        copy = dataclasses.replace(value)       # through __init__: raises if a field is missing
        assert all(getattr(copy, n) is getattr(value, n) for n in names)
        with pytest.raises(dataclasses.FrozenInstanceError):
            value.t = 0.0
    truth, meas = out.truth, out.measurement
    assert out.t == sim.k * sc.control_period_s and truth.t == out.t
    assert isinstance(truth.x, float) and isinstance(meas.x, float)
    assert truth.sideslip == math.atan2(truth.vy, truth.vx)
    # the truth's arrays are independent of the plant's state
    ws = truth.wheel_speed.copy()
    sim.step(PlantInputs(wheel_torque=np.full(4, 50.0)))
    assert np.array_equal(truth.wheel_speed, ws)
