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
    # decided on the 5th frame counting the alarm's (the model's isolation frames): 0.2 s
    # after the alarm, then latched
    assert t_iso == pytest.approx(run.alarm_time_s + 0.2, abs=1e-9)
    assert all(s.failed_actuator == 'rear_right' for t, s in named)
    i = WHEELS.index('rear_right')
    after = run.t > t_iso + 1e-9               # the allocator reads the previous period's status
    assert np.all(run.wheel_torque_cmd[after, i] == 0.0)
    assert np.any(np.abs(run.wheel_torque_cmd[run.t < onset, i]) > 1.0)
    others = [j for j in range(4) if j != i]
    assert np.any(np.abs(run.wheel_torque_cmd[after][:, others]) > 1.0)
    assert not run.metrics['left_lane']


def test_the_node_decides_what_the_campaigns_score():
    """The node's alarm and isolation equal the offline ones on the run's frames
    (ftc_tools.campaign.run_frame_features, the model's rule, isolate_run): the campaigns
    score what the node does."""
    from fault_monitor.detection import first_alarm_index
    from fault_monitor.features import FEATURES
    from fault_monitor.isolation import isolate_run
    from fault_monitor.stages import shipped_model_path
    from fault_monitor.tree_model import TreeModel
    from ftc_tools.campaign import run_frame_features

    run = _run(FaultSpec('motor_loss', 'front_left', 0.2, 4.0))
    model = TreeModel.load(shipped_model_path())
    frames = run_frame_features(run, run.params)
    frame_t = run.t[::5]
    p = model.probabilities(frames[:, [FEATURES.index(f) for f in model.features]])
    flags = (p > model.probability_threshold) & (frame_t >= model.arm_s - 1e-9)
    j = first_alarm_index(flags.astype(float), 0.5, model.debounce_frames)
    assert j is not None and run.alarm_time_s == pytest.approx(frame_t[j], abs=1e-12)
    offline = isolate_run(model.isolation, frames, j)
    t_iso, status = next((t, s) for t, s in _statuses(run) if s.failed_actuator)
    assert (status.failed_actuator, status.fault_kind) == (offline.actuator, offline.kind)
    assert status.isolation_confidence == pytest.approx(offline.confidence, abs=1e-12)


def test_a_steering_fault_is_isolated_to_the_steering_and_caps_no_wheel():
    run = _run(FaultSpec('steer_offset', 'front_steer', 0.03, 4.0))
    named = [s for _, s in _statuses(run) if s.failed_actuator]
    assert named and named[0].failed_actuator == 'front_steer'
    assert named[0].fault_kind == 'steer_offset'
    late = run.t > run.alarm_time_s + 0.5
    assert np.all(np.any(np.abs(run.wheel_torque_cmd[late]) > 0.0, axis=0))
