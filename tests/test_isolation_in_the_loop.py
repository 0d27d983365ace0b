"""
learned_ftc isolates the failed actuator and hands a failed motor to the allocator (issue 14
item 4, docs/equations.md 3.7), on headless runs of the graph's own stages: a motor that
dies on the lane change is named in MonitorStatus (failed_actuator, fault_kind) a few frames
after the alarm, and from the next period on the allocator asks that wheel for 0 N m while
the other three carry the yaw moment; a steering fault is named as such and caps no wheel.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ftc_common import topics
from ftc_common.wheels import WHEELS
from ftc_tools.headless import run_headless
from vehicle_sim.faults import FaultSpec
from vehicle_sim.scenario import load_scenario


def _run(fault: FaultSpec):
    scenario = dataclasses.replace(load_scenario('chen2019_case1_lane_change_nofault'),
                                   faults=(fault,), duration_s=9.0)
    return run_headless(scenario, 'learned_ftc')


def _statuses(run):
    rows = run.recorded.rows[topics.MONITOR_STATUS]
    return [(t, rows[t]) for t in sorted(rows)]


def test_a_dead_motor_is_isolated_and_gets_no_more_torque():
    onset = 4.0
    run = _run(FaultSpec('motor_dead', 'rear_right', 0.0, onset))
    assert run.alarm_time_s is not None and onset <= run.alarm_time_s <= onset + 0.5
    named = [(t, s) for t, s in _statuses(run) if s.failed_actuator]
    assert named, 'no isolation published'
    t_iso, status = named[0]
    # the kind is a motor fault; dead or a loss to nearly 0 look alike (both get no torque)
    assert status.failed_actuator == 'rear_right'
    assert status.fault_kind in ('motor_dead', 'motor_loss')
    assert 0.0 < status.isolation_confidence <= 1.0
    # decided 5 frames (0.25 s, the model's isolation frames) after the alarm, then latched
    assert t_iso == pytest.approx(run.alarm_time_s + 0.2, abs=1e-9)
    assert all(s.failed_actuator == 'rear_right' for t, s in named)
    i = WHEELS.index('rear_right')
    after = run.t > t_iso + 1e-9               # the allocator reads the previous period's status
    assert np.all(run.wheel_torque_cmd[after, i] == 0.0)
    assert np.any(np.abs(run.wheel_torque_cmd[run.t < onset, i]) > 1.0)
    others = [j for j in range(4) if j != i]
    assert np.any(np.abs(run.wheel_torque_cmd[after][:, others]) > 1.0)
    assert not run.metrics['left_lane']


def test_a_steering_fault_is_isolated_to_the_steering_and_caps_no_wheel():
    run = _run(FaultSpec('steer_offset', 'front_steer', 0.03, 4.0))
    named = [s for _, s in _statuses(run) if s.failed_actuator]
    assert named and named[0].failed_actuator == 'front_steer'
    assert named[0].fault_kind == 'steer_offset'
    late = run.t > run.alarm_time_s + 0.5
    assert np.all(np.any(np.abs(run.wheel_torque_cmd[late]) > 0.0, axis=0))
