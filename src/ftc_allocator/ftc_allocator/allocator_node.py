"""Torque-allocator node: :mod:`ftc_allocator.allocation` (seed 000 eqs 23-32) on the graph.

Per period k: DeltaMz_k of the upper-layer command, the measured front and rear road-wheel
angles, ax and ay (IMU), vx and the reference speed (path measurement), beta_hat_k and
||g1_hat_k|| (for the adaptive kf of eq 32'). Publishes one torque per named wheel, stamped t_k.
"""
from __future__ import annotations

from ftc_msgs.msg import (ActuatorState, FaultEstimate, PathMeasurement, StateEstimate,
                          UpperLayerCommand, WheelTorques)
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec, wheel_values
from ftc_common.stage_node import StageNode, run_stage
from ftc_allocator.stages import allocator_from_params, allocator_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "mu_road": ParamSpec("road friction for the tyre-force limit [-]", 0.05, 2.0),
    "kf_mode": ParamSpec("kf law", choices=("adaptive", "fixed")),
    "kf0": ParamSpec("eq 32' numerator", 1e-9, 10.0),
    "kf_min": ParamSpec("eq 32' lower clamp", 1e-4, 0.9999),
    "kf_max": ParamSpec("eq 32' upper clamp", 1e-4, 0.9999),
    "kf_fixed": ParamSpec("kf of kf_mode fixed", 1e-4, 0.9999),
    "bx_convention": ParamSpec("yaw-moment row", choices=("physical", "paper_literal")),
    "speed_keeping": ParamSpec("longitudinal force", choices=("augmented", "none", "load_proportional")),
    "k_v": ParamSpec("speed P gain [1/s]", 0.0, 20.0),
    "k_i": ParamSpec("speed I gain [1/s^2]", 0.0, 20.0),
    "integral_force_max": ParamSpec("clamp of the speed integral force [N]", 0.0, 1e5),
    "f_r": ParamSpec("rolling-resistance feed-forward [-]", 0.0, 0.2),
    "force_row_weight": ParamSpec("weight of the total-force row [-]", 1e-6, 1e6),
    "moment_row_weight": ParamSpec("weight q_M of the demand term [1/m^2]; 1 = eq 23 as printed", 1e-6, 1e6),
    "torque_limit": ParamSpec("motor torque limit [N m]", 1.0, 5000.0),
    "fz_min_fraction": ParamSpec("wheel-lift clamp of the vertical loads [-]", 0.0, 1.0),
    "passes": ParamSpec("saturate / re-solve passes", 1, 10),
}


class AllocatorNode(StageNode):
    package, config_file, params = "ftc_allocator", "torque_allocator.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("torque_allocator", **kwargs)
        self.allocator = allocator_from_params(self.p)
        self.add_output(WheelTorques, topics.WHEEL_TORQUE_CMD)
        self.add_input("cmd", UpperLayerCommand, topics.UPPER_COMMAND)
        self.add_input("state", StateEstimate, topics.STATE_ESTIMATE)
        self.add_input("fault", FaultEstimate, topics.FAULT_ESTIMATE)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        self.add_input("imu", Imu, topics.IMU)
        self.add_input("actuators", ActuatorState, topics.ACTUATOR_STATE)
        self._last = WheelTorques()

    def compute(self, stamp, current, previous) -> None:
        fields = allocator_step(self.allocator, current["cmd"], current["state"], current["fault"],
                                current["path"], current["imu"], current["actuators"])
        for key in ("torque", "longitudinal_force", "vertical_load"):
            fields[key] = wheel_values(fields[key])
        self._last = WheelTorques(**fields)
        self.hold(stamp)

    def hold(self, stamp) -> None:
        self._last.header.stamp, self._last.header.frame_id = stamp, "base_link"
        self.publish(topics.WHEEL_TORQUE_CMD, self._last)


def main(args=None) -> int:
    return run_stage(AllocatorNode, "torque_allocator", args)


if __name__ == "__main__":
    raise SystemExit(main())
