"""Baseline path-follower node: :class:`ftc_controller.baseline.BaselineController` on the graph.

Per lockstep period it takes the path measurement and the IMU sample of one stamp and
publishes the front-steer and wheel-torque commands with that same stamp (the simulator's key
for "this period's commands are in").
"""
from __future__ import annotations

from ftc_msgs.msg import PathMeasurement, SteeringCommand, WheelTorques
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec, wheel_values
from ftc_common.stage_node import InvalidInput, StageNode, run_stage
from ftc_controller.stages import baseline_from_params, baseline_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "q_e": ParamSpec("LQR weight on the lateral offset [1/m^2]", 1e-6, 1e6),
    "q_psi": ParamSpec("LQR weight on the heading error [1/rad^2]", 0.0, 1e6),
    "q_psi_dot": ParamSpec("LQR weight on the heading-error rate [s^2/rad^2]", 0.0, 1e6),
    "r_delta": ParamSpec("LQR weight on the steering angle at 20 m/s [1/rad^2]", 1e-6, 1e6),
    "steer_limit": ParamSpec("front steer command limit [rad]", 0.01, 1.0),
    "k_v": ParamSpec("speed-keeping gain [1/s]", 0.0, 20.0),
}


class BaselineControllerNode(StageNode):
    """Nominal (no fault tolerance) front-steer + speed controller."""

    package, config_file, params = "ftc_controller", "baseline_controller.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("baseline_controller", **kwargs)
        self.controller = baseline_from_params(self.p)
        self.add_output(SteeringCommand, topics.FRONT_STEER_CMD)
        self.add_output(WheelTorques, topics.WHEEL_TORQUE_CMD)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        self.add_input("imu", Imu, topics.IMU)
        self._last = (SteeringCommand(), WheelTorques())

    def compute(self, stamp, current, previous) -> None:
        out = baseline_step(self.controller, current["path"], current["imu"])
        if out.held:   # the controller saw a non-finite input and repeated its last output
            raise InvalidInput("non-finite path measurement or yaw rate")
        self._last = (SteeringCommand(angle=out.front_steer),
                      WheelTorques(torque=wheel_values(out.wheel_torque), total_force_demand=out.total_force,
                                   saturated=out.saturated))
        self.hold(stamp)

    def hold(self, stamp) -> None:
        for msg, topic in zip(self._last, (topics.FRONT_STEER_CMD, topics.WHEEL_TORQUE_CMD)):
            msg.header.stamp, msg.header.frame_id = stamp, "base_link"
            self.publish(topic, msg)


def main(args: list[str] | None = None) -> int:
    return run_stage(BaselineControllerNode, "baseline_controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
