"""Nominal front-steer node of seed 001 (EQUATIONS.md 2.7) with speed-keeping wheel torques.

Per period k: the GNSS pose and velocity (/sensors/odom), the gyro yaw rate and the path
measurement (its projection is the reference, Frenet form of front_nominal.py) -> the front
road-wheel angle command and load-proportional speed-keeping torques, stamped t_k. This is the
front controller of ``active_ftc`` (Haddad et al.'s "previously designed" one).
"""
from __future__ import annotations

from ftc_msgs.msg import PathMeasurement, SteeringCommand, WheelTorques
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec, wheel_values
from ftc_common.stage_node import StageNode, run_stage
from ftc_controller.stages import front_nominal_from_params, front_nominal_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "k0": ParamSpec("K0 of eq 24 [1/s^2]", 0.01, 1000.0),
    "k1": ParamSpec("K1 of eq 24 [1/s]", 0.01, 1000.0),
    "yaw_rate_gain": ParamSpec("model-matching yaw-rate loop gain [s]; 0 = bare 2.7 law", 0.0, 10.0),
    "heading_form": ParamSpec("course angle form", choices=("atan2", "arctan")),
    "steer_limit": ParamSpec("|front steer command| limit [rad]", 0.01, 1.0),
    "k_v": ParamSpec("speed-keeping gain [1/s]", 0.0, 20.0),
}


class FrontNominalNode(StageNode):
    package, config_file, params = "ftc_controller", "front_nominal_controller.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("front_nominal_controller", **kwargs)
        self.controller, self.speed = front_nominal_from_params(self.p)
        self.add_output(SteeringCommand, topics.FRONT_STEER_CMD)
        self.add_output(WheelTorques, topics.WHEEL_TORQUE_CMD)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        self.add_input("imu", Imu, topics.IMU)
        self.add_input("odom", Odometry, topics.SENSED_ODOM)
        self._last = (SteeringCommand(), WheelTorques())

    def compute(self, stamp, current, previous) -> None:
        steer, torques = front_nominal_step(self.controller, self.speed, current["path"],
                                            current["imu"], current["odom"])
        torques["torque"] = wheel_values(torques["torque"])
        self._last = (SteeringCommand(**steer), WheelTorques(**torques))
        self.hold(stamp)

    def hold(self, stamp) -> None:
        for msg, topic in zip(self._last, (topics.FRONT_STEER_CMD, topics.WHEEL_TORQUE_CMD)):
            msg.header.stamp, msg.header.frame_id = stamp, "base_link"
            self.publish(topic, msg)


def main(args=None) -> int:
    return run_stage(FrontNominalNode, "front_nominal_controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
