"""Seed 001 (Haddad et al. 2014): issue 5's figures (scored headless, which equals the node
graph; the monitor node itself is tested on the middleware below).

Asserted as stated; a figure not reached yet is an ``xfail(strict=True)`` naming the measured
value (it turns red, to be promoted, once reached).
"""
from __future__ import annotations

import math
import time

import pytest

DLC = "haddad2014_double_lane_change"
FAULT_FREE = ["haddad2014_double_lane_change_nofault", "chen2019_case1_lane_change_nofault",
              "chen2019_case2_circle_nofault", "steady_state_circle"]


def test_active_ftc_keeps_the_double_lane_change_in_the_lane(scored_run):
    m = scored_run(DLC, "active_ftc")
    assert not m["left_lane"]
    # the lane margin of docs/equations.md 2.2: (3.5 - 1.7)/2 m
    assert m["max_abs_lateral_offset_m"] < 0.9


@pytest.mark.xfail(strict=True, reason=(
    "figure not reached with active_ftc as published: the lateral residual never exceeds r_th = 0.5 m "
    "(max 0.35 m): the nominal front controller's feedback doubles its command and so compensates "
    "the 50 % steering efficiency (the car never drifts; the paper's front controller lost the lane "
    "at 4.58 s). combined_ftc's ||g_hat|| residual trips 0.16 s after onset."))
def test_active_ftc_alarm_comes_within_0_3_s_of_the_fault(scored_run):
    m = scored_run(DLC, "active_ftc")
    assert m["detection_delay_s"] is not None and 0.0 <= m["detection_delay_s"] <= 0.3


def test_combined_ftc_alarm_comes_within_0_3_s_of_the_fault(scored_run):
    m = scored_run(DLC, "combined_ftc")
    assert m["detection_delay_s"] is not None and 0.0 <= m["detection_delay_s"] <= 0.3   # the paper: 0.56 s


@pytest.mark.parametrize("config", ["active_ftc", "combined_ftc"])
@pytest.mark.parametrize("scenario", FAULT_FREE)
def test_no_false_alarm_on_fault_free_scenarios(scored_run, scenario, config):
    m = scored_run(scenario, config)
    assert m["false_alarm"] is False
    assert m["first_alarm_time_s"] is None and m["rear_steer_active_time_s"] == 0.0
    assert m["max_abs_rear_steer_deg"] == pytest.approx(0.0, abs=1e-6)   # idle: held at 0


def test_combined_ftc_at_least_as_good_as_the_better_of_passive_and_active(scored_run):
    best = min(scored_run(DLC, c)["max_abs_lateral_offset_m"] for c in ("passive_ftc", "active_ftc"))
    m = scored_run(DLC, "combined_ftc")
    assert not m["left_lane"]
    assert m["max_abs_lateral_offset_m"] <= best + 1e-9


def test_rear_steering_after_activation_stays_in_travel_without_chatter(scored_run):
    m = scored_run(DLC, "combined_ftc")
    assert m["rear_steer_active_time_s"] > 1.0
    assert m["max_abs_rear_steer_deg"] <= 10.0 + 1e-6        # 0.1745 rad travel (docs/equations.md 2.4)
    # no chattering: a steady rate RMS well below the 0.5 rad/s rate scale of the actuator
    assert m["rear_steer_rate_rms_rad_s"] < 0.25


def _status_feed(context):
    """A MonitorNode with a feeder of path measurements; returns (node, feed, statuses, diags)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from ftc_msgs.msg import MonitorStatus, PathMeasurement
    from rclpy.node import Node

    from fault_monitor.monitor_node import MonitorNode
    from ftc_common import topics
    from ftc_common.ros_io import make_executor, qos_for, time_from_seconds

    from rclpy.parameter import Parameter

    # judged from the first sample (arm_s 0): the rule itself is under test, not the arming
    monitor = MonitorNode(context=context, parameter_overrides=[Parameter("arm_s", value=0.0)])
    feeder = Node("monitor_feeder", context=context)
    statuses, diags = [], []
    feeder.create_subscription(MonitorStatus, topics.MONITOR_STATUS, statuses.append, qos_for(topics.MONITOR_STATUS))
    feeder.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                               lambda m: diags.extend(s for s in m.status if s.hardware_id == "fault_monitor"),
                               qos_for(topics.DIAGNOSTICS))
    pub = feeder.create_publisher(PathMeasurement, topics.PATH_MEASUREMENT, qos_for(topics.PATH_MEASUREMENT))
    executor = make_executor(context)
    executor.add_node(monitor)
    executor.add_node(feeder)

    def spin_until(done, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        assert done()

    spin_until(lambda: pub.get_subscription_count() > 0)

    def send(k: int, e: float, stamp_k: int | None = None):
        msg = PathMeasurement(lateral_offset=e)
        msg.header.stamp = time_from_seconds(0.01 * (k if stamp_k is None else stamp_k))
        pub.publish(msg)

    return monitor, feeder, executor, send, spin_until, statuses, diags


def test_monitor_never_trips_or_clears_on_nan_or_stale_input_and_says_so(ros_context):
    monitor, feeder, executor, send, spin_until, statuses, diags = _status_feed(ros_context)
    try:
        for k, e in enumerate([0.0, math.nan, math.nan, math.nan, math.nan]):
            send(k, e)
            spin_until(lambda k=k: len(statuses) == k + 1)
        assert not any(s.alarm for s in statuses)          # NaN residuals never trip it
        spin_until(lambda: any("not used" in d.message for d in diags))
        for k in range(5, 8):                               # 3 samples 0.6 m off: trips (debounce 3)
            send(k, -0.6)
            spin_until(lambda k=k: len(statuses) == k + 1)
        assert statuses[-1].alarm and statuses[-1].mode == statuses[-1].REAR_STEER_ACTIVE
        spin_until(lambda: any(d.level == b"\x02" and "alarm" in d.message for d in diags))
        from ftc_common.stage_node import STALE_PERIODS
        last = 8 + STALE_PERIODS
        for k in range(8, last):                            # on the path again: the alarm stays
            send(k, 0.0)
            spin_until(lambda k=k: len(statuses) == k + 1)
        send(last, math.nan)
        send(last, 0.0, stamp_k=2)                          # stale: beyond STALE_PERIODS old
        spin_until(lambda: len(statuses) == last + 1)
        spin_until(lambda: any("stale" in d.message for d in diags))
        send(last + 1, 0.0)
        spin_until(lambda: len(statuses) == last + 2)
        assert all(s.alarm for s in statuses[7:])           # latched: never cleared
    finally:
        executor.shutdown()
        feeder.destroy_node()
        monitor.destroy_node()
