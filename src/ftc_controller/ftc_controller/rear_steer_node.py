"""Rear-steer controller node of seed 001: idle until the monitor trips, then active FTC.

Per period k: the monitor status, the GNSS pose and velocity (/sensors/odom), the gyro yaw
rate and the measured front and rear road-wheel angles -> RearSteerCommand stamped t_k. Until
the status says REAR_STEER_ACTIVE the rear angle is held at 0 (angle mode); at the alarm the
flatness-based reference (EQUATIONS.md 2.4, 2.5) starts bumplessly from the measured rear angle
and the backstepping law (2.6) drives the actuator torque U_r.
"""
from __future__ import annotations

from ftc_msgs.msg import ActuatorState, MonitorStatus, RearSteerCommand
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec
from ftc_common.stage_node import StageNode, run_stage
from ftc_controller.stages import rear_steer_from_params, rear_steer_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "scenario": ParamSpec("scenario whose reference path the car follows (name or YAML path)"),
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "K0": ParamSpec("outer-loop gain K0 [1/s^2]", 0.01, 1000.0),
    "K1": ParamSpec("outer-loop gain K1 [1/s]", 0.01, 1000.0),
    "rear_law": ParamSpec("inner backstepping law", choices=("corrected", "paper")),
    "c1": ParamSpec("corrected law z1 gain [1/s]", 0.01, 1000.0),
    "K2": ParamSpec("corrected law weight of z1", 1e-3, 1e7),
    "K3": ParamSpec("z2 gain [1/s]", 0.01, 1000.0),
    "K4": ParamSpec("corrected law weight of z2", 1e-3, 1e7),
    "filter_wn": ParamSpec("command filter natural frequency [rad/s]", 0.1, 1000.0),
    "reference_rate_limit": ParamSpec("rate limit of the reference at activation [rad/s]", 0.01, 100.0),
    "actuation": ParamSpec("active output", choices=("torque", "angle")),
    "reference_acceleration": ParamSpec("reference acceleration", choices=("exact", "approx")),
    "frame_swap": ParamSpec("swap X and Y near +-90 deg course (EQUATIONS.md 2.5)"),
    "yaw_rate_gain": ParamSpec("yaw-rate model-matching term [s]; 0 = eq 27 as printed", 0.0, 10.0),
}


class RearSteerNode(StageNode):
    package, config_file, params = "ftc_controller", "rear_steer_controller.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("rear_steer_controller", **kwargs)
        self.controller, self.path = rear_steer_from_params(self.p)
        self.add_output(RearSteerCommand, topics.REAR_STEER_CMD)
        self.add_input("status", MonitorStatus, topics.MONITOR_STATUS)
        self.add_input("imu", Imu, topics.IMU)
        self.add_input("odom", Odometry, topics.SENSED_ODOM)
        self.add_input("actuators", ActuatorState, topics.ACTUATOR_STATE)
        self._last = RearSteerCommand(control_mode=RearSteerCommand.ANGLE, active=False)

    def compute(self, stamp, current, previous) -> None:
        fields = rear_steer_step(self.controller, self.path, current["status"], current["imu"],
                                 current["odom"], current["actuators"])
        self._last = RearSteerCommand(**fields)
        self.hold(stamp)

    def hold(self, stamp) -> None:
        self._last.header.stamp, self._last.header.frame_id = stamp, "base_link"
        self.publish(topics.REAR_STEER_CMD, self._last)


def main(args=None) -> int:
    return run_stage(RearSteerNode, "rear_steer_controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
