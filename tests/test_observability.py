"""
The campaigns' observability rule (docs/equations.md 3.7) on real headless runs: a fault is
observable from the third frame on which its actuator's true output differs from the healthy
actuator model's (fed with the run's commands) by more than 3 noise sigma; a fault-free run
and a rear-steer fault are not assessed (NaN); the summary reports the delays after it.
"""
from __future__ import annotations

import dataclasses
import math

from fault_monitor import detection
from ftc_tools import campaign
from vehicle_sim.faults import FaultSpec
import pytest

SENSORS = {'steer_angle_noise_std': 0.0005, 'motor_torque_noise_std': 4.0,
           'yaw_rate_noise_std': 0.002}


def _observable(fault, scenario='chen2019_case1_lane_change_nofault', duration=8.0):
    config = dataclasses.replace(campaign.load_campaign('detector'), sensors=SENSORS,
                                 sensor_draws=campaign.SensorDraws())
    spec = campaign.RunSpec(index=0, scenario=scenario, duration_s=duration, seed=3, fault=fault,
                            split='test')
    return campaign.run_spec(spec, config)['observable_s']


def test_a_dead_motor_is_observable_within_three_frames_of_its_onset():
    # the car drives at 20 m/s: every motor delivers tens of N m, far over 3 x 4 N m, so the
    # frames from the first one at or after the onset count; the third is the observable one
    onset = 4.02
    t = _observable(FaultSpec('motor_dead', 'rear_left', 0.0, onset))
    assert t == pytest.approx(onset + 0.03 + 2 * 0.05, abs=1e-9)


def test_a_small_gain_on_a_straight_is_not_observable_until_the_car_steers():
    # chen2019 case 1 drives straight up to its lane change: a steer gain x1.3 from 1.5 s
    # changes nothing while the command is ~0 and shows once the car steers (the command first
    # exceeds 5 mrad at 4.71 s: 0.3 x 5 mrad = 3 sigma of the 0.5 mrad angle noise)
    t = _observable(FaultSpec('front_steer_gain', 'front_steer', 1.3, 1.5))
    assert t is not None and 4.6 < t < 5.2
    # and a gain that only acts for the straight part never is
    never = _observable(FaultSpec('front_steer_gain', 'front_steer', 1.3, 1.5), duration=3.0)
    assert never is None


def test_dynamic_input_against_the_yaw_rate_noise_and_unassessed_faults():
    # sigma_r * Iz / T = 0.002 * 1000 / 0.01 = 200 N m: 3 sigma = 600 N m, which a 2000 N m
    # sine at 0.5 Hz passes 0.1 s after its onset (2000 sin(pi t) > 600 from t = 0.097 s),
    # the third frame over it is two frames later
    onset = 3.0
    t = _observable(FaultSpec('dynamic_input', 'body', 2000.0, onset, frequency_hz=0.5))
    assert t == pytest.approx(onset + 0.1 + 2 * 0.05, abs=1e-9)
    assert math.isnan(_observable(None, duration=3.0))
    assert math.isnan(_observable(FaultSpec('steer_offset', 'rear_steer', 0.02, 2.0), duration=3.0))


def test_summary_reports_delays_after_observability():
    outcomes = [detection.RunOutcome(5.2, 5.0), detection.RunOutcome(None, 4.0),
                detection.RunOutcome(None, 3.0), detection.RunOutcome(None, None)]
    s = detection.summarise([detection.frame_counts([False] * 4, [False] * 4)] * 4, outcomes,
                            [5.1, 4.5, None, None])
    # 3 faulty runs, 2 observable (the third never), 1 of them detected, 0.1 s after it
    assert s.observable_runs == 2 and s.observable_pct == pytest.approx(200 / 3)
    assert s.observable_detection_rate_pct == pytest.approx(50.0)
    assert s.observable_median_delay_s == pytest.approx(0.1)
    assert s.detection_rate_pct == pytest.approx(100 / 3)
