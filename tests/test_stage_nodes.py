"""The seed-000 stage nodes on the middleware: bad input is held, reported and recovered from.

Each test feeds a node hand-made messages of one lockstep period at a time and reads its
output and its /diagnostics, as the graph would.
"""
from __future__ import annotations

import math
import time

import pytest
from rclpy.parameter import Parameter

from ftc_common import topics

PERIOD = 0.01


class Feeder:
    """Publishes a node's inputs for period k and collects what the node answers."""

    def __init__(self, context, node, output_topic: str, output_cls) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from ftc_msgs.msg import ActuatorState, PathMeasurement, UpperLayerCommand
        from rclpy.node import Node
        from sensor_msgs.msg import Imu

        from ftc_common.ros_io import make_executor, qos_for

        self.node = node
        self.feeder = Node("feeder", context=context)
        self.outputs, self.statuses = [], []
        self.feeder.create_subscription(output_cls, output_topic, self.outputs.append, qos_for(output_topic))
        self.feeder.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                        lambda m: self.statuses.extend(s for s in m.status
                                                                       if s.hardware_id == node.get_name()),
                                        qos_for(topics.DIAGNOSTICS))
        self.pubs = {t: self.feeder.create_publisher(c, t, qos_for(t)) for t, c in (
            (topics.PATH_MEASUREMENT, PathMeasurement), (topics.IMU, Imu),
            (topics.UPPER_COMMAND, UpperLayerCommand), (topics.ACTUATOR_STATE, ActuatorState))}
        self.classes = PathMeasurement, Imu, UpperLayerCommand, ActuatorState
        self.executor = make_executor(context)
        self.executor.add_node(node)
        self.executor.add_node(self.feeder)
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()))

    def spin_until(self, done, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        assert done(), "timed out"

    def period(self, k: int, e: float = 0.1, yaw_rate: float = 0.01, stamp_k: int | None = None,
               command: bool = True) -> None:
        """Publish path measurement + IMU of period k (stamped ``stamp_k`` if given) and the
        command of period k-1 (unless ``command`` is False: the controllers' answer lost)."""
        from ftc_common.ros_io import time_from_seconds

        path_cls, imu_cls, cmd_cls, act_cls = self.classes
        stamp = time_from_seconds((k if stamp_k is None else stamp_k) * PERIOD)
        path = path_cls(lateral_offset=e, heading_error=0.0, curvature=0.0, longitudinal_speed=20.0,
                        reference_speed=20.0)
        path.header.stamp = stamp
        imu = imu_cls()
        imu.header.stamp = stamp
        imu.angular_velocity.z = yaw_rate
        if k > 0 and stamp_k is None and command:
            self.command(k - 1)
        act = act_cls()
        act.header.stamp = stamp
        self.pubs[topics.ACTUATOR_STATE].publish(act)
        self.pubs[topics.PATH_MEASUREMENT].publish(path)
        self.pubs[topics.IMU].publish(imu)

    def command(self, k: int) -> None:
        """The controllers' answer to period k."""
        from ftc_common.ros_io import time_from_seconds

        cmd = self.classes[2](front_steer=0.0, yaw_moment=0.0)
        cmd.header.stamp = time_from_seconds(k * PERIOD)
        self.pubs[topics.UPPER_COMMAND].publish(cmd)

    def close(self) -> None:
        self.executor.shutdown()
        self.feeder.destroy_node()
        self.node.destroy_node()


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_observer_holds_its_last_estimate_on_non_finite_input_and_recovers(ros_context, bad):
    from ftc_msgs.msg import StateEstimate

    from ftc_observer.observer_node import ObserverNode

    feed = Feeder(ros_context, ObserverNode(context=ros_context), topics.STATE_ESTIMATE, StateEstimate)
    try:
        for k in range(3):
            feed.period(k)
            feed.spin_until(lambda k=k: len(feed.outputs) == k + 1)
        feed.period(3, yaw_rate=bad)
        feed.spin_until(lambda: len(feed.outputs) == 4)
        held = feed.outputs[3]
        # the held output is the last valid estimate, restamped for the bad period
        assert stamp_s(held) == pytest.approx(3 * PERIOD)
        assert held.sideslip == feed.outputs[2].sideslip and held.yaw_rate == feed.outputs[2].yaw_rate
        assert all(math.isfinite(v) for v in (held.sideslip, held.yaw_rate, held.lateral_offset))
        feed.spin_until(lambda: any(s.level == b"\x02" for s in feed.statuses))   # ERROR
        feed.period(4)
        feed.spin_until(lambda: len(feed.outputs) == 5)
        assert feed.outputs[4].yaw_rate != feed.outputs[2].yaw_rate   # computing again
        feed.spin_until(lambda: feed.statuses[-1].level == b"\x00")   # OK: recovered
        assert "valid input again" in feed.statuses[-1].message
    finally:
        feed.close()


def test_stale_input_is_not_used(ros_context):
    from ftc_msgs.msg import StateEstimate

    from ftc_observer.observer_node import ObserverNode

    feed = Feeder(ros_context, ObserverNode(context=ros_context), topics.STATE_ESTIMATE, StateEstimate)
    try:
        from ftc_common.stage_node import STALE_PERIODS

        n = STALE_PERIODS + 3
        for k in range(n):
            feed.period(k)
            feed.spin_until(lambda k=k: len(feed.outputs) == k + 1)
        feed.period(n, e=5.0, stamp_k=1)     # n - 1 periods old: beyond the limit
        feed.spin_until(lambda: any("stale" in s.message for s in feed.statuses))
        time.sleep(0.1)
        feed.executor.spin_once(timeout_sec=0.05)
        assert len(feed.outputs) == n        # nothing was computed from it
        assert feed.node.counters["stale"] >= 1
    finally:
        feed.close()


def test_a_chain_that_lost_an_answer_resyncs_instead_of_waiting_for_ever(ros_context):
    """The observer needs the command of t_k-1. When that never comes (downstream dropped the
    period as stale: the no-sim stall of 2026-12-25), the observer waits only until the command
    would itself be stale, then computes the newest complete period with the newest earlier
    command, and is in lockstep again from the next answered period on."""
    from ftc_msgs.msg import StateEstimate

    from ftc_common.stage_node import STALE_PERIODS
    from ftc_observer.observer_node import ObserverNode

    feed = Feeder(ros_context, ObserverNode(context=ros_context), topics.STATE_ESTIMATE, StateEstimate)
    try:
        for k in range(4):
            feed.period(k)
            feed.spin_until(lambda k=k: len(feed.outputs) == k + 1)
        # the commands of t_3 onwards are lost: t_4 waits for the one of t_3 until it would
        # be stale: the first input of period 3 + STALE_PERIODS + 1 makes it so, and the newest
        # complete period then (3 + STALE_PERIODS: the later one has one input so far) is
        # computed with the newest earlier command
        resync = 3 + STALE_PERIODS
        for k in range(4, resync + 1):
            feed.period(k, command=False)
        # every one of them in: periods 4..resync complete, each waiting for its command
        node = feed.node
        feed.spin_until(lambda: node._newest_ns == round(resync * PERIOD * 1e9) and
                        sum(len(slot) == len(node._current) for slot in node._slots.values()) == resync - 3)
        assert len(feed.outputs) == 4                       # still waiting, in lockstep
        feed.period(resync + 1, command=False)
        feed.spin_until(lambda: len(feed.outputs) == 5)
        assert round(stamp_s(feed.outputs[4]) / PERIOD) == resync
        assert feed.node.counters["previous_missed"] == 1
        feed.command(resync)                                # the chain answers it: lockstep again
        feed.spin_until(lambda: len(feed.outputs) == 6)
        feed.period(resync + 2)
        feed.spin_until(lambda: len(feed.outputs) == 7)
        assert [round(stamp_s(m) / PERIOD) for m in feed.outputs] == [0, 1, 2, 3, resync, resync + 1,
                                                                     resync + 2]
        assert feed.node.counters["previous_missed"] == 1 and not feed.node._slots
    finally:
        feed.close()


@pytest.mark.parametrize("name, value, words", [
    ("wn", 100.0, ["wn", "20.0"]),                  # outside the descriptor range
    ("switching", "bogus", ["switching", "vector_norm"]),
    ("epsilon_componentwise", [0.1, -1.0], ["epsilon_componentwise"]),   # refused by SmcParams
])
def test_parameter_outside_its_range_is_refused_with_the_reason(ros_context, name, value, words):
    from ftc_controller.smc_node import SmcNode

    with pytest.raises(ValueError) as err:
        SmcNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])
    for word in words:
        assert word in str(err.value)


def test_a_run_time_parameter_change_is_applied_from_the_next_period_and_reported(ros_context):
    """set_parameters on a live node: accepted, the algorithm rebuilt with the new value from
    the next computed period, and /diagnostics says so with that period's stamp."""
    from ftc_msgs.msg import StateEstimate
    from ftc_observer.observer_node import ObserverNode

    node = ObserverNode(context=ros_context)
    feed = Feeder(ros_context, node, topics.STATE_ESTIMATE, StateEstimate)
    try:
        for k in range(3):
            feed.period(k)
            feed.spin_until(lambda k=k: len(feed.outputs) == k + 1)
        before = node.algorithm
        result = node.set_parameters([Parameter("max_substep", value=0.005)])[0]
        assert result.successful, result.reason
        assert node.get_parameter("max_substep").value == 0.005
        assert node.algorithm is before          # not before the next period
        feed.period(3)
        feed.spin_until(lambda: len(feed.outputs) == 4 and any(
            "parameters changed" in s.message for s in feed.statuses))
        assert node.algorithm is not before and node.algorithm.params.max_substep == 0.005
        status = next(s for s in feed.statuses if "parameters changed" in s.message)
        values = {kv.key: kv.value for kv in status.values}
        assert values["applied_from_ns"] == str(3 * 10_000_000)
        assert '"max_substep": 0.005' in values["parameters_changed"]
    finally:
        feed.close()


@pytest.mark.parametrize("name, value, words", [
    ("max_substep", 5.0, ["max_substep", "0.1"]),        # outside the descriptor range
    ("period", 0.02, ["read-only", "period"]),           # what the run is built on
    ("vehicle", "other", ["read-only", "vehicle"]),
    ("switching", "bogus", ["switching", "componentwise"]),
    ("xi0", [1.0, 1.0, 1.0], ["xi0"]),                   # refused by SmoParams (xi0 <= xi1)
])
def test_a_bad_run_time_parameter_change_is_refused_with_the_reason(ros_context, name, value, words):
    from ftc_observer.observer_node import ObserverNode

    node = ObserverNode(context=ros_context)
    try:
        before = (node.get_parameter(name).value, node.algorithm)
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful
        for word in words:
            assert word in result.reason
        assert node._pending is None and (node.get_parameter(name).value, node.algorithm) == before
    finally:
        node.destroy_node()
