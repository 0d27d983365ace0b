"""learned_ftc (issue 14 items 5 and 6): the shipped learned detector in the loop.

* No false alarm under noise: every fault-free shipped scenario, 10 sensor-noise seeds with 3x
  the campaign's noise on every channel and a 0.5 deg/s yaw-rate gyro bias (either sign),
  headless (the graph's own stages; graph == headless is tested in test_headless).
* The seed-001 double lane change (front steering at half efficiency from 3.6 s): the alarm
  within 0.3 s of the onset, the car in its lane, the rear angle within its travel and
  without chatter.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftc_tools.campaign import load_campaign
from ftc_tools.headless import run_headless
from vehicle_sim.scenario import FrozenDict, list_scenarios, load_scenario

#: 0.5 deg/s [rad/s]
GYRO_BIAS = np.deg2rad(0.5)
SEEDS = range(10)


def _fault_free() -> list[str]:
    return [n for n in list_scenarios() if not load_scenario(n).faults]


def _noisy(name: str, seed: int):
    sensors = {k: 3.0 * v if k.endswith('_std') else v for k, v in load_campaign().sensors.items()}
    sensors['yaw_rate_bias'] = GYRO_BIAS if seed % 2 else -GYRO_BIAS
    return dataclasses.replace(load_scenario(name), sensor_overrides=FrozenDict(sensors),
                               seed=1000 + seed)


@pytest.mark.parametrize('name', _fault_free())
def test_no_false_alarm_under_3x_noise_and_gyro_bias(name):
    alarms = {}
    for seed in SEEDS:
        run = run_headless(_noisy(name, seed), 'learned_ftc', record=False)
        if run.alarm_time_s is not None:
            alarms[seed] = run.alarm_time_s
    assert not alarms, f'{name}: false alarms (seed: time) {alarms}'


def test_double_lane_change_alarm_in_time_in_lane_without_chatter():
    run = run_headless('haddad2014_double_lane_change', 'learned_ftc')
    m = run.metrics
    onset = run.fault_onset_s
    # seed 001's own detection took 0.56 s (docs/equations.md 2.8); issue 14 item 6: <= 0.3 s
    assert run.alarm_time_s is not None and 0.0 <= run.alarm_time_s - onset <= 0.3
    assert not m['left_lane']
    # the rear axle's travel is +-10 deg (vehicle file rear_steer_max)
    rear = np.rad2deg(run.rear_steer_angle)
    assert np.max(np.abs(rear)) <= 10.0
    # no chatter: the rear angle changes direction only with the manoeuvre (two lane changes:
    # a handful of swings), not period by period; a reversal counts when the angle has moved
    # 0.05 deg the other way since the last extreme
    reversals, extreme, direction = 0, rear[0], 0
    for a in rear:
        if direction >= 0 and a < extreme - 0.05:
            reversals += direction > 0
            direction, extreme = -1, a
        elif direction <= 0 and a > extreme + 0.05:
            reversals += direction < 0
            direction, extreme = 1, a
        elif (direction > 0 and a > extreme) or (direction < 0 and a < extreme):
            extreme = a
    assert reversals <= 8, reversals
