"""Baseline path-follower node: :class:`ftc_controller.baseline.BaselineController` on the graph.

Per lockstep period it waits for the path measurement and the IMU sample of one stamp, then
publishes the front-steer and wheel-torque commands with that same stamp (the simulator's key
for "this period's commands are in").
"""
from __future__ import annotations

import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ftc_msgs.msg import PathMeasurement, SteeringCommand, WheelTorques
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec, StampSync, declare_from_config, qos_for, spin_until, wheel_values
from ftc_common.vehicle import load_vehicle_params
from ftc_controller.baseline import BaselineController, BaselineParams
from ftc_controller.stages import baseline_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "q_e": ParamSpec("LQR weight on the lateral offset [1/m^2]", 1e-6, 1e6),
    "q_psi": ParamSpec("LQR weight on the heading error [1/rad^2]", 0.0, 1e6),
    "q_psi_dot": ParamSpec("LQR weight on the heading-error rate [s^2/rad^2]", 0.0, 1e6),
    "r_delta": ParamSpec("LQR weight on the steering angle at 20 m/s [1/rad^2]", 1e-6, 1e6),
    "steer_limit": ParamSpec("front steer command limit [rad]", 0.01, 1.0),
    "k_v": ParamSpec("speed-keeping gain [1/s]", 0.0, 20.0),
}


class BaselineControllerNode(Node):
    """Nominal (no fault tolerance) front-steer + speed controller."""

    def __init__(self, **kwargs) -> None:
        super().__init__("baseline_controller", **kwargs)
        p = declare_from_config(self, "ftc_controller", "baseline_controller.yaml", PARAMS)
        vehicle = load_vehicle_params(p.pop("vehicle"))
        self.controller = BaselineController(BaselineParams.from_vehicle(vehicle, **p))
        self.steer_pub = self.create_publisher(SteeringCommand, topics.FRONT_STEER_CMD,
                                               qos_for(topics.FRONT_STEER_CMD))
        self.torque_pub = self.create_publisher(WheelTorques, topics.WHEEL_TORQUE_CMD,
                                                qos_for(topics.WHEEL_TORQUE_CMD))
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS))
        self.published = {topics.FRONT_STEER_CMD: 0, topics.WHEEL_TORQUE_CMD: 0, topics.DIAGNOSTICS: 0}
        self.sync = StampSync(("path", "imu"), self._on_sample)
        self.create_subscription(PathMeasurement, topics.PATH_MEASUREMENT,
                                 lambda m: self.sync.add("path", m), qos_for(topics.PATH_MEASUREMENT))
        self.create_subscription(Imu, topics.IMU, lambda m: self.sync.add("imu", m), qos_for(topics.IMU))
        self.held = 0

    def _on_sample(self, stamp_ns: int, msgs: dict) -> None:
        path, imu = msgs["path"], msgs["imu"]
        out = baseline_step(self.controller, path, imu)
        steer = SteeringCommand(angle=out.front_steer)
        steer.header = path.header
        torques = WheelTorques(torque=wheel_values(out.wheel_torque), total_force_demand=out.total_force,
                               saturated=out.saturated)
        torques.header = path.header
        self.steer_pub.publish(steer)
        self.torque_pub.publish(torques)
        self.published[topics.FRONT_STEER_CMD] += 1
        self.published[topics.WHEEL_TORQUE_CMD] += 1
        if out.held:
            self.held += 1
            status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="ftc_controller: baseline",
                                      message="non-finite measurement; holding the last command",
                                      hardware_id="baseline_controller",
                                      values=[KeyValue(key="held", value=str(self.held))])
            array = DiagnosticArray(status=[status])
            array.header = path.header
            self.diag_pub.publish(array)
            self.published[topics.DIAGNOSTICS] += 1


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    try:
        node = BaselineControllerNode()
        spin_until(node)
        return 0
    except ValueError as err:
        print(f"baseline_controller: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
