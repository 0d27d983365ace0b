"""Simulator node: closes the loop around :class:`vehicle_sim.simulation.Simulation`.

Lockstep mode (default): publish /clock and every sensor topic for sample t_k, wait until each
required command stamped t_k has arrived, then integrate [t_k, t_k+1] and publish t_k+1. Runs
are deterministic and as fast as the graph answers. A command that has not arrived within
``command_timeout_s`` of wall time is held at its last value and reported on /diagnostics, as
is a command with a NaN/inf (never integrated). Real-time mode advances on a wall timer
instead, with whatever commands arrived. Faults come from the scenario, from the
InjectFault service and from the /faults/inject topic; each transition is a FaultEvent.
"""
from __future__ import annotations

import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ftc_msgs.msg import (ActuatorState, FaultEvent, PathMeasurement, RearSteerCommand,
                          SteeringCommand, WheelTorques)
from ftc_msgs.srv import InjectFault
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Header

from ftc_common import topics
from ftc_common.ros_io import (ParamSpec, declare_from_config, nanoseconds_from_time, spin_until, qos_for, seconds_from_time, time_from_seconds,
                               wheel_array, wheel_values)
from vehicle_sim.faults import FaultSpec
from vehicle_sim.plant import PlantInputs
from vehicle_sim.scenario import ScenarioError, load_scenario
from vehicle_sim.simulation import Simulation, StepOutputs

COMMANDS = ("front_steer", "rear_steer", "wheel_torques")
DIAG_NAME = "vehicle_sim: simulator"


PARAMS = {
    "scenario": ParamSpec("scenario name (shipped in vehicle_sim/scenarios) or YAML path"),
    "mode": ParamSpec("lockstep: step when the period's commands are in; realtime: wall timer",
                      choices=("lockstep", "realtime")),
    "required_commands": ParamSpec(f"commands that must arrive each lockstep period; subset of {list(COMMANDS)}"),
    "command_timeout_s": ParamSpec("wall s to wait for a period's commands before holding the last ones",
                                   0.001, 600.0),
    "startup_subscribers": ParamSpec("start once this many subscribers match the path measurement", 0, 64),
    "startup_timeout_s": ParamSpec("wall s to wait for the graph at startup, then start anyway", 0.0, 600.0),
    "realtime_rate": ParamSpec("realtime mode: sim seconds per wall second", 0.01, 1000.0),
}


class SimulatorNode(Node):
    """The plant of a scenario as a ROS node (see module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("vehicle_sim", **kwargs)
        p = self._declare_parameters()
        self.scenario = load_scenario(p["scenario"])
        self.sim = Simulation(self.scenario)
        self.mode = p["mode"]
        self.required = tuple(p["required_commands"])
        self.command_timeout_s = p["command_timeout_s"]
        self.startup_subscribers = p["startup_subscribers"]
        self.startup_timeout_s = p["startup_timeout_s"]

        self.pub = {name: self.create_publisher(cls, name, qos_for(name)) for name, cls in (
            (topics.CLOCK, ClockMsg), (topics.IMU, Imu), (topics.PATH_MEASUREMENT, PathMeasurement),
            (topics.ACTUATOR_STATE, ActuatorState), (topics.SENSED_ODOM, Odometry),
            (topics.GROUND_TRUTH_ODOM, Odometry),
            (topics.GROUND_TRUTH_PATH_MEASUREMENT, PathMeasurement),
            (topics.REFERENCE_PATH, PathMsg), (topics.FAULT_EVENTS, FaultEvent),
            (topics.DIAGNOSTICS, DiagnosticArray), (topics.SIM_DONE, Header))}
        self.published = {name: 0 for name in self.pub}
        self.create_subscription(SteeringCommand, topics.FRONT_STEER_CMD, self._on_front_steer,
                                 qos_for(topics.FRONT_STEER_CMD))
        self.create_subscription(RearSteerCommand, topics.REAR_STEER_CMD, self._on_rear_steer,
                                 qos_for(topics.REAR_STEER_CMD))
        self.create_subscription(WheelTorques, topics.WHEEL_TORQUE_CMD, self._on_wheel_torques,
                                 qos_for(topics.WHEEL_TORQUE_CMD))
        self._cmd_subs = {s.topic_name: s for s in self.subscriptions}
        self.create_subscription(FaultEvent, topics.FAULT_INJECT, self._on_inject_topic,
                                 qos_for(topics.FAULT_INJECT))
        self.create_service(InjectFault, topics.FAULT_INJECT_SERVICE, self._on_inject_service)

        self.inputs = PlantInputs()
        self.received: set[str] = set()
        self.counters = {"timeouts": 0, "nan_commands": 0, "late_commands": 0}
        self.state = "starting"
        self.stepping_wall_s = 0.0
        self._ready_since: float | None = None
        self._last_message = ""
        self.wall_start = time.monotonic()
        self.waiting_since = self.wall_start
        self._last_diag_k = -1
        self._problem = ""
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._watchdog, clock=steady)
        if self.mode == "realtime":
            self.create_timer(self.sim.period / p["realtime_rate"], self._realtime_tick, clock=steady)
        self._make_messages()
        self._publish_reference_path()
        for spec in self.scenario.faults:
            self._publish_fault_event(spec, active=False)

    # ---- parameters --------------------------------------------------------------------
    def _declare_parameters(self) -> dict:
        p = declare_from_config(self, "vehicle_sim", "simulator.yaml", PARAMS)
        bad = [c for c in p["required_commands"] if c not in COMMANDS]
        if bad:
            raise ValueError(f"parameter required_commands has {bad}: allowed values are {list(COMMANDS)}")
        return p

    # ---- stepping ----------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.state == "done"

    @property
    def t_ns(self) -> int:
        return int(round(self.sim.t * 1e9))

    def _graph_ready(self) -> bool:
        if self.pub[topics.PATH_MEASUREMENT].get_subscription_count() < self.startup_subscribers:
            return False
        wanted = {"front_steer": topics.FRONT_STEER_CMD, "rear_steer": topics.REAR_STEER_CMD,
                  "wheel_torques": topics.WHEEL_TORQUE_CMD}
        return all(self._cmd_subs[wanted[c]].get_publisher_count() > 0 for c in self.required)

    def _start(self) -> None:
        self.state = "running"
        self.wall_start = time.monotonic()
        self._publish_outputs(self.sim.outputs())

    def _watchdog(self) -> None:
        now = time.monotonic()
        if self.state == "starting":
            if self._graph_ready():
                # Matched on the path measurement and the commands; give the other topics of
                # the same nodes a moment to match too before the first sample goes out.
                if self._ready_since is None:
                    self._ready_since = now
                elif now - self._ready_since >= 0.2:
                    self._start()
            elif now - self.wall_start > self.startup_timeout_s:
                self._diagnose(DiagnosticStatus.WARN, "graph incomplete at startup; starting anyway")
                self._start()
        elif self.state == "running" and self.mode == "lockstep":
            if now - self.waiting_since > self.command_timeout_s:
                missing = sorted(set(self.required) - self.received)
                self.counters["timeouts"] += 1
                self._diagnose(DiagnosticStatus.WARN,
                               f"no {', '.join(missing)} command for t={self.sim.t:.3f} s within "
                               f"{self.command_timeout_s} s; holding the last one")
                self._advance()

    def _realtime_tick(self) -> None:
        if self.state == "running":
            self._advance()

    def _advance(self) -> None:
        for transition in self.sim.step(self.inputs):
            self._publish_fault_event(transition.spec, transition.active)
        self.received.clear()
        self._publish_outputs(self.sim.outputs())
        if self.sim.finished:
            self.state = "done"
            self.stepping_wall_s = time.monotonic() - self.wall_start
            self._diagnose(DiagnosticStatus.OK,
                           f"run complete: {self.sim.k} steps in {self.stepping_wall_s:.2f} s wall "
                           f"({self.sim.t / max(self.stepping_wall_s, 1e-9):.1f}x real time)")
            self.get_logger().info(self._last_message)
            self._publish(topics.SIM_DONE, Header(stamp=time_from_seconds(self.sim.t), frame_id="map"))

    # ---- commands ----------------------------------------------------------------------
    def _accept(self, name: str, stamp, values: list[float]) -> bool:
        """Bookkeeping shared by the command callbacks; True if ``values`` may be applied."""
        if self.state != "running":
            return False
        stamp_ns = nanoseconds_from_time(stamp)
        if name in self.required and self.mode == "lockstep" and stamp_ns != self.t_ns:
            self.counters["late_commands"] += 1
            return False
        finite = all(math.isfinite(v) for v in values)
        if not finite:
            self.counters["nan_commands"] += 1
            self._diagnose(DiagnosticStatus.WARN,
                           f"non-finite {name} command at t={seconds_from_time(stamp):.3f} s ignored; "
                           "holding the last valid one")
        self.received.add(name)
        return finite

    def _maybe_advance(self) -> None:
        if self.mode == "lockstep" and self.state == "running" and self.received.issuperset(self.required):
            self._advance()

    def _on_front_steer(self, msg: SteeringCommand) -> None:
        if self._accept("front_steer", msg.header.stamp, [msg.angle]):
            self.inputs.front_steer = float(msg.angle)
        self._maybe_advance()

    def _on_rear_steer(self, msg: RearSteerCommand) -> None:
        values = [msg.reference_angle, msg.actuator_torque]
        if self._accept("rear_steer", msg.header.stamp, values):
            torque_mode = msg.active and msg.control_mode == RearSteerCommand.TORQUE
            self.inputs.rear_torque_mode = bool(torque_mode)
            self.inputs.rear_steer = float(msg.reference_angle) if msg.active else 0.0
            self.inputs.rear_steer_torque = float(msg.actuator_torque) if torque_mode else 0.0
        self._maybe_advance()

    def _on_wheel_torques(self, msg: WheelTorques) -> None:
        torque = wheel_array(msg.torque)
        if self._accept("wheel_torques", msg.header.stamp, torque.tolist()):
            self.inputs.wheel_torque = torque
        self._maybe_advance()

    # ---- faults ------------------------------------------------------------------------
    def _inject(self, kind: str, target: str, magnitude: float, frequency: float,
                onset: float, end: float | None) -> FaultSpec:
        spec = FaultSpec(kind=kind, target=target, magnitude=magnitude, onset_s=onset, end_s=end,
                         frequency_hz=frequency)
        self.sim.inject(spec)
        self._publish_fault_event(spec, active=False)
        return spec

    def _on_inject_service(self, request, response):
        onset = self.sim.t + max(0.0, request.delay)
        end = onset + request.duration if request.duration > 0.0 else None
        try:
            spec = self._inject(request.kind, request.target, request.magnitude, request.frequency, onset, end)
        except ValueError as err:
            response.accepted, response.message = False, str(err)
        else:
            response.accepted, response.message = True, f"{spec.kind} on {spec.target} from t={onset:.3f} s"
        return response

    def _on_inject_topic(self, msg: FaultEvent) -> None:
        end = seconds_from_time(msg.end)
        try:
            self._inject(msg.kind, msg.target, msg.magnitude, msg.frequency,
                         max(seconds_from_time(msg.onset), self.sim.t), end if end > 0.0 else None)
        except ValueError as err:
            self._diagnose(DiagnosticStatus.WARN, f"fault injection refused: {err}")

    # ---- publishing --------------------------------------------------------------------
    def _publish(self, topic: str, msg) -> None:
        self.pub[topic].publish(msg)
        self.published[topic] += 1

    def _publish_outputs(self, out: StepOutputs) -> None:
        # Message objects are reused (rclpy serialises on publish), and the controllers' inputs
        # go out first (path measurement, IMU) so they can compute while the rest is published.
        stamp = time_from_seconds(out.t)
        meas, truth = out.measurement, out.truth
        self._fill_path_measurement(self._msg_path, stamp, out.sensed, meas.speed, out.reference_speed)
        self._publish(topics.PATH_MEASUREMENT, self._msg_path)
        imu = self._msg_imu
        imu.header.stamp = stamp
        imu.orientation.z, imu.orientation.w = math.sin(meas.heading / 2), math.cos(meas.heading / 2)
        imu.angular_velocity.z = meas.yaw_rate
        imu.linear_acceleration.x, imu.linear_acceleration.y = meas.ax, meas.ay
        self._publish(topics.IMU, imu)
        sensed = self._msg_sensed_odom
        sensed.header.stamp = stamp
        sensed.pose.pose.position.x, sensed.pose.pose.position.y = meas.x, meas.y
        sensed.pose.pose.orientation.z = math.sin(meas.heading / 2)
        sensed.pose.pose.orientation.w = math.cos(meas.heading / 2)
        slip = meas.course - meas.heading       # velocity direction in the body frame
        sensed.twist.twist.linear.x = meas.speed * math.cos(slip)
        sensed.twist.twist.linear.y = meas.speed * math.sin(slip)
        sensed.twist.twist.angular.z = meas.yaw_rate
        self._publish(topics.SENSED_ODOM, sensed)
        self._msg_clock.clock = stamp
        self._publish(topics.CLOCK, self._msg_clock)
        act = self._msg_act
        act.header.stamp = stamp
        act.front_steer_angle, act.front_steer_rate = meas.front_steer_angle, meas.front_steer_rate
        act.rear_steer_angle, act.rear_steer_rate = meas.rear_steer_angle, meas.rear_steer_rate
        act.wheel_speed = wheel_values(meas.wheel_speed)
        act.applied_torque = wheel_values(truth.applied_torque)
        self._publish(topics.ACTUATOR_STATE, act)
        self._fill_path_measurement(self._msg_true_path, stamp, out.true, truth.vx, out.reference_speed)
        self._publish(topics.GROUND_TRUTH_PATH_MEASUREMENT, self._msg_true_path)
        odom = self._msg_odom
        odom.header.stamp = stamp
        odom.pose.pose.position.x, odom.pose.pose.position.y = truth.x, truth.y
        odom.pose.pose.orientation.z = math.sin(truth.heading / 2)
        odom.pose.pose.orientation.w = math.cos(truth.heading / 2)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = truth.vx, truth.vy
        odom.twist.twist.angular.z = truth.yaw_rate
        self._publish(topics.GROUND_TRUTH_ODOM, odom)
        self.waiting_since = time.monotonic()
        if out.k - self._last_diag_k >= 100:  # once a simulated second at 10 ms
            self._diagnose(DiagnosticStatus.OK if not self._problem else DiagnosticStatus.WARN,
                           self._problem or f"{self.state}, {self.mode}")

    def _make_messages(self) -> None:
        self._msg_clock = ClockMsg()
        self._msg_path, self._msg_true_path = PathMeasurement(), PathMeasurement()
        self._msg_path.header.frame_id = self._msg_true_path.header.frame_id = "map"
        self._msg_imu = Imu()
        self._msg_imu.header.frame_id = "base_link"
        self._msg_imu.linear_acceleration.z = 9.81
        self._msg_act = ActuatorState()
        self._msg_act.header.frame_id = "base_link"
        self._msg_sensed_odom = Odometry()
        self._msg_sensed_odom.header.frame_id, self._msg_sensed_odom.child_frame_id = "map", "base_link"
        self._msg_odom = Odometry()
        self._msg_odom.header.frame_id, self._msg_odom.child_frame_id = "map", "base_link"

    @staticmethod
    def _fill_path_measurement(m: PathMeasurement, stamp, proj, speed: float, reference_speed: float) -> None:
        m.header.stamp = stamp
        m.lateral_offset, m.heading_error = proj.lateral_offset, proj.heading_error
        m.curvature, m.arc_length = proj.curvature, proj.s
        m.longitudinal_speed, m.reference_speed = float(speed), float(reference_speed)
        m.reference_x, m.reference_y, m.reference_heading = proj.x_ref, proj.y_ref, proj.heading

    def _publish_reference_path(self) -> None:
        msg = PathMsg()
        msg.header.frame_id = "map"
        samples = self.sim.path.sample(0.5)
        for xi, yi, hi in zip(samples.x, samples.y, samples.heading):
            pose = PoseStamped()
            pose.header.frame_id = "map"
            pose.pose.position.x, pose.pose.position.y = float(xi), float(yi)
            pose.pose.orientation.z, pose.pose.orientation.w = math.sin(hi / 2), math.cos(hi / 2)
            msg.poses.append(pose)
        self._publish(topics.REFERENCE_PATH, msg)

    def _publish_fault_event(self, spec: FaultSpec, active: bool) -> None:
        msg = FaultEvent(kind=spec.kind, target=spec.target, magnitude=float(spec.magnitude),
                         frequency=float(spec.frequency_hz), active=active)
        msg.header.stamp = time_from_seconds(self.sim.t)
        msg.onset = time_from_seconds(spec.onset_s)
        msg.end = time_from_seconds(spec.end_s) if spec.end_s is not None else time_from_seconds(0.0)
        self._publish(topics.FAULT_EVENTS, msg)

    def _diagnose(self, level: bytes, message: str) -> None:
        if level != DiagnosticStatus.OK:
            self._problem = message
            self.get_logger().warning(message)
        self._last_message = message
        status = DiagnosticStatus(level=level, name=DIAG_NAME, message=message, hardware_id="vehicle_sim")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("t", f"{self.sim.t:.3f}"), ("step", self.sim.k), ("mode", self.mode),
            ("active_faults", ",".join(f.kind for f in self.sim.plant.active_faults()) or "none"),
            ("stepping_wall_s", f"{self.stepping_wall_s:.4f}"), *self.counters.items())]
        array = DiagnosticArray(status=[status])
        array.header.stamp = time_from_seconds(self.sim.t)
        self._publish(topics.DIAGNOSTICS, array)
        self._last_diag_k = self.sim.k


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    try:
        node = SimulatorNode()
        spin_until(node, lambda: node.done, linger_s=0.5)
        return 0
    except (ScenarioError, ValueError) as err:
        print(f"vehicle_sim: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
