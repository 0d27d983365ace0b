"""Tests of vehicle_sim.simulation beyond the plant: the path projections it publishes."""
from __future__ import annotations

import dataclasses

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
