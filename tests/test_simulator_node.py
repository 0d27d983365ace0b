"""The simulator node on the real middleware: lockstep, held commands, faults at run time."""
from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
import yaml

from ftc_common import topics

SCENARIOS = Path(__file__).resolve().parents[1] / "src" / "vehicle_sim" / "scenarios"


def short_scenario(tmp_path: Path, duration_s: float = 0.3, **changes) -> Path:
    """The fault-free lane change cut to ``duration_s``, written to a temporary file."""
    data = yaml.safe_load((SCENARIOS / "chen2019_case1_lane_change_nofault.yaml").read_text())
    data.update(duration_s=duration_s, **changes)
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


class Answerer:
    """A stand-in controller: answers each sample (its odometry, what a vehicle gives) with a
    front steer from ``steer(k)``."""

    def __init__(self, node, steer, send_torques: bool = True) -> None:
        from ftc_msgs.msg import SteeringCommand, WheelTorques
        from nav_msgs.msg import Odometry

        from ftc_common.ros_io import qos_for

        self.k = 0
        self.steer = steer
        self.send_torques = send_torques
        self.steer_pub = node.create_publisher(SteeringCommand, topics.VEHICLE_FRONT_STEER_CMD,
                                               qos_for(topics.VEHICLE_FRONT_STEER_CMD))
        self.torque_pub = node.create_publisher(WheelTorques, topics.VEHICLE_WHEEL_TORQUE_CMD,
                                                qos_for(topics.VEHICLE_WHEEL_TORQUE_CMD))
        node.create_subscription(Odometry, topics.SENSED_ODOM, self.on_measurement,
                                 qos_for(topics.SENSED_ODOM))
        self._classes = SteeringCommand, WheelTorques

    def on_measurement(self, msg) -> None:
        steering_cls, torques_cls = self._classes
        cmd = steering_cls(angle=self.steer(self.k))
        cmd.header = msg.header
        self.steer_pub.publish(cmd)
        if self.send_torques:
            torques = torques_cls()
            torques.header = msg.header
            self.torque_pub.publish(torques)
        self.k += 1


def spin_graph(context, nodes, until, timeout_s: float = 30.0) -> None:
    from ftc_common.ros_io import make_executor

    executor = make_executor(context)
    for node in nodes:
        executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout_s
        while not until() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
    assert until(), "the graph did not finish in time"


def make_sim(context, scenario: Path, **params):
    from rclpy.parameter import Parameter

    from vehicle_sim.simulator_node import SimulatorNode

    overrides = [Parameter("scenario", value=str(scenario)), Parameter("startup_subscribers", value=1)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return SimulatorNode(context=context, parameter_overrides=overrides)


def diagnostics_collector(node, messages: list):
    from diagnostic_msgs.msg import DiagnosticArray

    from ftc_common.ros_io import qos_for

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                             lambda m: messages.extend(m.status), qos_for(topics.DIAGNOSTICS))


def test_nan_command_is_not_integrated(ros_context, tmp_path):
    from rclpy.node import Node

    sim = make_sim(ros_context, short_scenario(tmp_path))
    helper = Node("answerer", context=ros_context)
    # 0.02 rad for 5 periods, then NaN for the rest: the plant must keep 0.02 rad.
    Answerer(helper, lambda k: 0.02 if k < 5 else math.nan)
    statuses: list = []
    diagnostics_collector(helper, statuses)
    spin_graph(ros_context, [sim, helper], lambda: sim.done and any("non-finite" in s.message for s in statuses))
    assert sim.inputs.front_steer == 0.02
    assert sim.counters["nan_commands"] == sim.sim.k - 5
    assert sim.counters["timeouts"] == 0          # a NaN command still completes the period
    truth = sim.sim.plant.truth()
    # the servo (30 ms lag) has settled near the held 0.02 rad after 0.25 s, never at NaN
    assert math.isfinite(truth.front_steer_angle) and abs(truth.front_steer_angle - 0.02) < 0.005
    assert any(s.level == b"\x01" and "non-finite" in s.message for s in statuses)  # WARN
    sim.destroy_node()
    helper.destroy_node()


def test_missing_command_is_held_after_the_timeout(ros_context, tmp_path):
    from rclpy.node import Node

    sim = make_sim(ros_context, short_scenario(tmp_path, duration_s=0.05), command_timeout_s=0.05)
    helper = Node("answerer", context=ros_context)
    Answerer(helper, lambda k: 0.01, send_torques=False)   # wheel torques never arrive
    statuses: list = []
    diagnostics_collector(helper, statuses)
    # the simulator starts once its required command topics have publishers: give it one
    from ftc_msgs.msg import WheelTorques

    from ftc_common.ros_io import qos_for
    helper.create_publisher(WheelTorques, topics.VEHICLE_WHEEL_TORQUE_CMD,
                            qos_for(topics.VEHICLE_WHEEL_TORQUE_CMD))
    spin_graph(ros_context, [sim, helper], lambda: sim.done)
    assert sim.counters["timeouts"] == sim.sim.k == 5
    assert any("no wheel_torques command" in s.message for s in statuses)
    sim.destroy_node()
    helper.destroy_node()


def test_fault_injected_at_run_time_changes_the_plant_and_is_announced(ros_context, tmp_path):
    from ftc_msgs.msg import FaultEvent
    from ftc_msgs.srv import InjectFault
    from rclpy.node import Node

    from ftc_common.ros_io import qos_for

    sim = make_sim(ros_context, short_scenario(tmp_path, duration_s=0.5))
    helper = Node("answerer", context=ros_context)
    Answerer(helper, lambda k: 0.01)
    events: list = []
    helper.create_subscription(FaultEvent, topics.FAULT_EVENTS, events.append, qos_for(topics.FAULT_EVENTS))
    client = helper.create_client(InjectFault, topics.FAULT_INJECT_SERVICE)
    replies = []

    def until():
        if client.service_is_ready() and not replies:
            replies.append(client.call_async(InjectFault.Request(
                kind="front_steer_gain", target="front_steer", magnitude=2.0, delay=0.1)))
            bad = InjectFault.Request(kind="front_steer_gain", target="rear_left", magnitude=2.0)
            replies.append(client.call_async(bad))
        return sim.done and len(replies) == 2 and all(r.done() for r in replies)

    spin_graph(ros_context, [sim, helper], until)
    assert replies[0].result().accepted
    assert not replies[1].result().accepted and "target" in replies[1].result().message
    kinds = [(e.kind, e.active) for e in events]
    assert ("front_steer_gain", False) in kinds and ("front_steer_gain", True) in kinds
    # the applied angle doubles the command once the fault acts
    assert sim.sim.plant.truth().front_steer_applied == pytest.approx(0.02)
    sim.destroy_node()
    helper.destroy_node()


def test_realtime_mode_advances_on_the_wall_clock(ros_context, tmp_path):
    from rclpy.node import Node

    sim = make_sim(ros_context, short_scenario(tmp_path, duration_s=0.5), mode="realtime",
                   realtime_rate=5.0, required_commands=["front_steer"])
    helper = Node("answerer", context=ros_context)
    Answerer(helper, lambda k: 0.0)
    start = time.monotonic()
    spin_graph(ros_context, [sim, helper], lambda: sim.done)
    wall = time.monotonic() - start
    # 0.5 s of sim time at 5x real time is 0.1 s of stepping; a lockstep run would take
    # ~0.05 s, so a wall time of at least 0.09 s shows the timer paced it.
    assert sim.sim.k == 50 and wall >= 0.09
    sim.destroy_node()
    helper.destroy_node()


def test_injection_with_nan_inf_or_negative_timing_is_refused(ros_context, tmp_path):
    """A NaN delay read as "now" and a NaN or negative duration as "for ever": each is refused,
    naming the field; a NaN magnitude or frequency too (FaultSpec)."""
    from ftc_msgs.srv import InjectFault
    from rclpy.node import Node

    sim = make_sim(ros_context, short_scenario(tmp_path, duration_s=0.5))
    helper = Node("answerer", context=ros_context)
    Answerer(helper, lambda k: 0.01)
    client = helper.create_client(InjectFault, topics.FAULT_INJECT_SERVICE)
    good = dict(kind="front_steer_gain", target="front_steer", magnitude=2.0)
    requests = [
        (dict(good, delay=math.nan), "delay nan"), (dict(good, delay=math.inf), "delay inf"),
        (dict(good, delay=-1.0), "delay -1.0"), (dict(good, duration=math.nan), "duration nan"),
        (dict(good, duration=math.inf), "duration inf"), (dict(good, duration=-0.5), "duration -0.5"),
        (dict(good, magnitude=math.nan), "magnitude must be a finite number"),
        (dict(kind="dynamic_input", target="body", magnitude=100.0, frequency=math.inf),
         "frequency_hz must be a finite number"),
    ]
    replies = []

    def until():
        if client.service_is_ready() and not replies:
            replies.extend(client.call_async(InjectFault.Request(**r)) for r, _ in requests)
        return sim.done and len(replies) == len(requests) and all(r.done() for r in replies)

    spin_graph(ros_context, [sim, helper], until)
    for reply, (_, words) in zip(replies, requests):
        result = reply.result()
        assert not result.accepted and words in result.message and "\n" not in result.message
    assert not sim.sim.plant.faults          # nothing was scheduled
    sim.destroy_node()
    helper.destroy_node()


def test_refused_topic_injection_is_one_warn_then_the_status_is_ok_again(ros_context, tmp_path):
    """A refusal is reported once; the periodic status (once a simulated second) goes back to
    OK, while a held command (a persisting problem) stays in it (test above)."""
    from builtin_interfaces.msg import Time
    from ftc_msgs.msg import FaultEvent
    from rclpy.node import Node

    from ftc_common.ros_io import qos_for

    sim = make_sim(ros_context, short_scenario(tmp_path, duration_s=3.0))
    helper = Node("answerer", context=ros_context)
    Answerer(helper, lambda k: 0.01)
    statuses: list = []
    diagnostics_collector(helper, statuses)
    inject = helper.create_publisher(FaultEvent, topics.FAULT_INJECT, qos_for(topics.FAULT_INJECT))
    bad = [FaultEvent(kind="front_steer_gain", target="front_steer", magnitude=math.nan),
           FaultEvent(kind="front_steer_gain", target="front_steer", magnitude=2.0,
                      onset=Time(sec=-5))]
    sent = []

    def until():
        if not sent and sim.state == "running" and inject.get_subscription_count() > 0:
            for msg in bad:
                inject.publish(msg)
            sent.append(True)
        return sim.done and any("run complete" in s.message for s in statuses)

    spin_graph(ros_context, [sim, helper], until, timeout_s=60.0)
    refused = [s for s in statuses if "fault injection refused" in s.message]
    assert len(refused) == 2 and all(s.level == b"\x01" for s in refused)        # WARN, once each
    assert "magnitude must be a finite number" in refused[0].message
    assert "onset -5.0 s is not allowed" in refused[1].message
    after = statuses[statuses.index(refused[-1]) + 1:]
    periodic = [s for s in after if "run complete" not in s.message]
    assert len(periodic) >= 2, [s.message for s in statuses]                   # 3 s of sim time
    assert all(s.level == b"\x00" and s.message == "running, lockstep" for s in periodic)
    assert not sim.sim.plant.faults
    sim.destroy_node()
    helper.destroy_node()


class LateAnswerer(Answerer):
    """Answers every sample at once, except sample ``late_k``, whose commands it sends with
    the next sample's (one period late)."""

    def __init__(self, node, late_k: int) -> None:
        super().__init__(node, lambda k: 0.01)
        self.late_k, self._held = late_k, None

    def on_measurement(self, msg) -> None:
        if self.k == self.late_k:
            self._held = msg.header
            self.k += 1
            return
        super().on_measurement(msg)
        if self._held is not None:
            steering_cls, torques_cls = self._classes
            cmd, torques = steering_cls(angle=0.01), torques_cls()
            cmd.header = torques.header = self._held
            self.steer_pub.publish(cmd)
            self.torque_pub.publish(torques)
            self._held = None


def test_realtime_counts_a_missed_period_and_its_late_commands(ros_context, tmp_path):
    """Realtime: the period whose commands come one period late is missed (counted and
    reported), its commands are late (counted, with their lateness), the others are on time;
    every command's latency is kept. At rate 0.25 a period is 40 ms of wall time, so an
    answer straight from the callback (well under 1 ms) is on time even on a loaded machine."""
    from rclpy.node import Node

    sim = make_sim(ros_context, short_scenario(tmp_path, duration_s=0.5), mode="realtime",
                   realtime_rate=0.25, realtime_warmup_periods=5)
    helper = Node("answerer", context=ros_context)
    LateAnswerer(helper, late_k=20)
    statuses: list = []
    diagnostics_collector(helper, statuses)
    spin_graph(ros_context, [sim, helper], lambda: sim.done, timeout_s=60.0)
    assert sim.counters["missed_periods"] == 1
    assert sim.counters["late_commands"] == 2          # its front steer and its wheel torques
    assert sim.counters["timeouts"] == 0               # no lockstep waits in real time
    missed = [s for s in statuses if s.message.startswith("missed period")]
    assert len(missed) == 1 and "t=0.200 s" in missed[0].message
    late = [s for s in statuses if s.message.startswith("late ")]
    assert {s.message.split()[1] for s in late} == {"front_steer", "wheel_torques"}
    for s in late:
        assert "for t=0.200 s" in s.message
        lateness = float({kv.key: kv.value for kv in s.values}["lateness_ms"])
        assert 0.0 <= lateness < 40.0                  # within the next period: one period late
    # a latency per command of every sample but the last one's (never answered: the run ends)
    assert len(sim.latencies["front_steer"]) == len(sim.latencies["wheel_torques"]) == sim.sim.k
    final = dict(sim.latency_values())          # what the last diagnostic of the run carries
    median, p99, peak, count = final["latency_ms_front_steer"].split()
    assert int(count) == sim.sim.k and float(peak) >= 40.0     # the late one: over a period
    sim.destroy_node()
    helper.destroy_node()
