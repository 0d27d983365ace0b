"""The path tracker node on the middleware (issue 15 items 1 and 2): it waits for the latched
reference path, and in timed execution it runs on its own period of node time with the newest
odometry, records the stamps it used, and refuses an odometry that has grown too old."""
from __future__ import annotations

import math
import time

import pytest
from rclpy.parameter import Parameter

from ftc_common import topics

PERIOD = 0.01


class Harness:
    """Publishes the tracker's inputs (and /clock) and collects what it answers."""

    def __init__(self, context, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from ftc_msgs.msg import PathMeasurement, StageInputs
        from nav_msgs.msg import Odometry, Path
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock

        from ftc_common.ros_io import make_executor, qos_for

        self.node = node
        self.feeder = Node("feeder", context=context)
        self.outputs, self.statuses, self.records = [], [], []
        self.feeder.create_subscription(PathMeasurement, topics.PATH_MEASUREMENT, self.outputs.append,
                                        qos_for(topics.PATH_MEASUREMENT))
        self.feeder.create_subscription(StageInputs, topics.STAGE_INPUTS, self.records.append,
                                        qos_for(topics.STAGE_INPUTS))
        self.feeder.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                        lambda m: self.statuses.extend(s for s in m.status
                                                                       if s.hardware_id == node.get_name()),
                                        qos_for(topics.DIAGNOSTICS))
        self.pubs = {t: self.feeder.create_publisher(c, t, qos_for(t)) for t, c in (
            (topics.SENSED_ODOM, Odometry), (topics.REFERENCE_PATH, Path), (topics.CLOCK, Clock))}
        self.classes = Odometry, Path, Clock
        self.executor = make_executor(context)
        self.executor.add_node(node)
        self.executor.add_node(self.feeder)
        self.spin_until(lambda: self.pubs[topics.SENSED_ODOM].get_subscription_count() > 0
                        and self.pubs[topics.REFERENCE_PATH].get_subscription_count() > 0)

    def spin_until(self, done, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        assert done(), "timed out"

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def odom(self, k: int, x: float, y: float) -> None:
        from ftc_common.ros_io import time_from_seconds
        msg = self.classes[0]()
        msg.header.stamp = time_from_seconds(k * PERIOD)
        msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
        msg.pose.pose.orientation.w = 1.0
        msg.twist.twist.linear.x = 10.0
        self.pubs[topics.SENSED_ODOM].publish(msg)

    def path(self) -> None:
        """A straight 100 m road along +x (two poses, heading 0)."""
        from geometry_msgs.msg import PoseStamped
        msg = self.classes[1]()
        msg.header.frame_id = "map"
        for x in (0.0, 100.0):
            pose = PoseStamped()
            pose.pose.position.x, pose.pose.orientation.w = x, 1.0
            msg.poses.append(pose)
        self.pubs[topics.REFERENCE_PATH].publish(msg)

    def clock(self, k: int) -> None:
        from ftc_common.ros_io import time_from_seconds
        self.pubs[topics.CLOCK].publish(self.classes[2](clock=time_from_seconds(k * PERIOD)))

    def close(self) -> None:
        self.executor.shutdown()
        self.feeder.destroy_node()
        self.node.destroy_node()


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def tracker(context, **params):
    from ftc_controller.path_tracker_node import PathTrackerNode
    return PathTrackerNode(context=context, parameter_overrides=[
        Parameter("reference_speed", value=12.0), *(Parameter(k, value=v) for k, v in params.items())])


def test_a_period_waits_for_the_reference_path_and_is_computed_when_it_comes(ros_context):
    feed = Harness(ros_context, tracker(ros_context))
    try:
        feed.odom(0, 5.0, 0.25)
        feed.spin_until(lambda: any("waiting for /reference/path" in s.message for s in feed.statuses))
        assert feed.outputs == []            # nothing before the path
        feed.path()
        feed.spin_until(lambda: len(feed.outputs) == 1)
        m = feed.outputs[0]
        # 0.25 m left of the road at x = 5: e = +0.25, s = 5, the tracker's reference speed
        assert stamp_ns(m) == 0 and m.lateral_offset == pytest.approx(0.25)
        assert m.arc_length == pytest.approx(5.0) and m.reference_speed == 12.0
        assert m.longitudinal_speed == pytest.approx(10.0) and m.header.frame_id == "map"
        feed.odom(1, 5.1, 0.2)
        feed.spin_until(lambda: len(feed.outputs) == 2)
        assert stamp_ns(feed.outputs[1]) == 10_000_000 and feed.outputs[1].lateral_offset == pytest.approx(0.2)
    finally:
        feed.close()


def test_timed_execution_ticks_on_node_time_records_its_inputs_and_refuses_old_ones(ros_context):
    feed = Harness(ros_context, tracker(ros_context, use_sim_time=True, execution="timed",
                                        timed_period_s=PERIOD, max_input_age_s=0.05))
    try:
        feed.path()
        feed.clock(0)
        # odometry stamped off the tick grid (a vehicle's sensors keep their own time)
        feed.odom(0, 1.0, 0.1)
        feed.spin_for(0.3)
        for k in range(1, 6):
            feed.odom(k, 1.0 + 0.1 * k, 0.1)
            feed.spin_for(0.05)
            feed.clock(k)
            feed.spin_until(lambda k=k: any(stamp_ns(o) == k * 10_000_000 for o in feed.outputs))
        tick = {stamp_ns(o): o for o in feed.outputs}
        used = {stamp_ns(r): r for r in feed.records}
        for k in range(1, 6):
            # the output of tick k: stamped with the tick, computed from the newest odometry,
            # whose stamp the record names
            r = used[k * 10_000_000]
            assert list(r.keys) == ["odom"] and r.node == "path_tracker"
            assert stamp_ns(tick[k * 10_000_000]) == k * 10_000_000
            odom_k = round((r.stamps[0].sec * 1e9 + r.stamps[0].nanosec) / 1e7)
            assert tick[k * 10_000_000].arc_length == pytest.approx(1.0 + 0.1 * odom_k)
        # the odometry stops: 6 ticks later it is 0.06 s old > 0.05 s, refused and held
        before = len(feed.records)
        for k in range(6, 13):
            feed.clock(k)
            feed.spin_for(0.05)
        feed.spin_until(lambda: any("input too old" in s.message for s in feed.statuses))
        late = [o for o in feed.outputs if stamp_ns(o) >= 11 * 10_000_000]
        last = {stamp_ns(o): o for o in feed.outputs}[10 * 10_000_000]   # from the odometry of 0.05 s
        assert last.arc_length == pytest.approx(1.5, abs=1e-12)
        assert late and all(o.arc_length == last.arc_length and o.lateral_offset == last.lateral_offset
                            for o in late)
        assert all(stamp_ns(r) <= 10 * 10_000_000 for r in feed.records[before:])
        error = next(s for s in feed.statuses if "input too old" in s.message)
        assert error.level == b"\x02" and "odom 0.060 s" in error.message
        assert math.isfinite(late[-1].lateral_offset)
    finally:
        feed.close()
