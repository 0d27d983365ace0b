"""Command gate node: :mod:`ftc_controller.command_gate` between the controllers and the vehicle.

Reads the controllers' commands (/cmd/front_steer, /cmd/rear_steer, /cmd/wheel_torques) and
passes each on, unchanged and at once, to the vehicle's command topics (/vehicle/cmd/...,
what the simulator or a real vehicle's interface reads). The vehicle's odometry
(/sensors/odom) is its tick and gives the speed the safe command needs. When a required
command is missing for ``missing_periods`` periods the gate answers every sample itself with
the safe command (steering held, torques ramped to a braking torque) and reports ERROR on
/diagnostics naming the command and the silent nodes (``heartbeats``: one output topic per
node); once the commands are back on time for ``recover_periods`` it passes them on again
(OK). It is part of every graph ``scripts/ftc run`` starts, grouped with the controllers.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from ftc_common import topics
from ftc_common.params import PERIOD, VEHICLE, ParamSpec, param_specs
from ftc_common.ros_io import declare_from_config, message_class, nanoseconds_from_time, qos_for
from ftc_controller.command_gate import CommandGate, GateParams

#: the controllers' command topic -> the command's name (the simulator's required_commands)
NAMES = {topics.FRONT_STEER_CMD: "front_steer", topics.REAR_STEER_CMD: "rear_steer",
         topics.WHEEL_TORQUE_CMD: "wheel_torques"}
PARAMS = {
    "vehicle": VEHICLE,
    "period": PERIOD,
    "required_commands": ParamSpec(f"commands that must come every period; subset of {sorted(NAMES.values())}"),
    "heartbeats": ParamSpec("comma-separated node=topic: the node is silent while its topic is"),
    **param_specs(GateParams),
}


def parse_heartbeats(text: str) -> dict[str, str]:
    """``"observer=/ftc/state_estimate,smc=/ftc/upper_command"`` -> {node: topic}."""
    out = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        node, sep, topic = item.partition("=")
        if not sep or not node or not topic.startswith("/"):
            raise ValueError(f"heartbeats entry {item!r} is not node=/topic")
        out[node] = topic
    return out


class CommandGateNode(Node):
    """The command gate on ROS (see module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("command_gate", **kwargs)
        p = declare_from_config(self, "ftc_controller", "command_gate.yaml", PARAMS,
                                {"vehicle", "period"})
        from ftc_common.vehicle import load_vehicle_params

        required = tuple(p["required_commands"])
        bad = [c for c in required if c not in NAMES.values()]
        if bad:
            raise ValueError(f"parameter required_commands has {bad}: allowed values are {sorted(NAMES.values())}")
        beats = parse_heartbeats(p["heartbeats"])
        vehicle = load_vehicle_params(p["vehicle"])
        gate_params = GateParams(**{k: p[k] for k in param_specs(GateParams)})
        self.gate = CommandGate(gate_params, required, p["period"], tuple(beats),
                                float(vehicle.motor_torque_max))
        self.published = {}
        self._pubs = {}
        for topic in (*topics.GATED.values(), topics.DIAGNOSTICS):
            self._pubs[topic] = self.create_publisher(message_class(topics.TOPIC_TYPES[topic]), topic,
                                                      qos_for(topic))
            self.published[topic] = 0
        for topic in NAMES:
            self.create_subscription(message_class(topics.TOPIC_TYPES[topic]), topic,
                                     lambda msg, t=topic: self._on_command(t, msg), qos_for(topic))
        self.create_subscription(message_class(topics.TOPIC_TYPES[topics.SENSED_ODOM]), topics.SENSED_ODOM,
                                 self._on_tick, qos_for(topics.SENSED_ODOM))
        for node, topic in beats.items():
            if topic not in topics.TOPIC_TYPES:
                raise ValueError(f"heartbeats: {node}={topic} is not a topic of the graph")
            self.create_subscription(message_class(topics.TOPIC_TYPES[topic]), topic,
                                     lambda msg, n=node: self.gate.heartbeat(
                                         n, nanoseconds_from_time(msg.header.stamp)),
                                     qos_for(topic))
        self._safe_msgs = {name: message_class(topics.TOPIC_TYPES[topic])() for topic, name in NAMES.items()}
        self._ticks = 0
        from ftc_common.ros_io import MatchReporter
        self._matches = MatchReporter(self)     # the start-up handshake, until the first tick

    def _publish(self, topic: str, msg) -> None:
        self._pubs[topic].publish(msg)
        self.published[topic] += 1

    def _on_command(self, topic: str, msg) -> None:
        name = NAMES[topic]
        values = tuple(getattr(msg.torque, w) for w in ("front_left", "front_right", "rear_left",
                                                         "rear_right")) if name == "wheel_torques" else msg
        if self.gate.command(name, nanoseconds_from_time(msg.header.stamp), values):
            self._publish(topics.GATED[topic], msg)      # unchanged: the same numbers

    def _on_tick(self, odom) -> None:
        stamp = odom.header.stamp
        if self._matches is not None:
            self._matches.stop()
            self._matches = None
        speed = math.hypot(odom.twist.twist.linear.x, odom.twist.twist.linear.y)
        decision = self.gate.tick(nanoseconds_from_time(stamp), speed)
        if decision.event:
            level = DiagnosticStatus.ERROR if decision.entered_safe else DiagnosticStatus.OK
            self._diagnose(level, decision.event, stamp)
            if decision.entered_safe:
                self.get_logger().error(decision.event)
            else:
                self.get_logger().info(decision.event)
        for topic, name in NAMES.items():
            if name in decision.safe:
                self._publish(topics.GATED[topic], self._safe_message(name, decision.safe[name], stamp))
        self._ticks += 1
        if self._ticks % 100 == 0:
            self._diagnose(DiagnosticStatus.ERROR if self.gate.safe else DiagnosticStatus.OK,
                           "safe command" if self.gate.safe else "passing on", stamp)

    def _safe_message(self, name: str, values, stamp):
        if name == "wheel_torques":
            msg = self._safe_msgs[name]
            (msg.torque.front_left, msg.torque.front_right,
             msg.torque.rear_left, msg.torque.rear_right) = (float(v) for v in values)
            msg.header.frame_id = "base_link"
        else:                  # held as it came; straight ahead if none came yet
            msg = values if values is not None else self._safe_msgs[name]
            if values is None:
                msg.header.frame_id = "base_link"
        msg.header.stamp = stamp
        return msg

    def _diagnose(self, level: bytes, message: str, stamp) -> None:
        status = DiagnosticStatus(level=level, name="ftc_controller: command_gate", message=message,
                                  hardware_id="command_gate")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("safe", self.gate.safe), ("safe_periods", self.gate.safe_periods))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp
        self._publish(topics.DIAGNOSTICS, array)


def main(args=None) -> int:
    from ftc_common.stage_node import run_stage
    return run_stage(CommandGateNode, "command_gate", args)


if __name__ == "__main__":
    raise SystemExit(main())
