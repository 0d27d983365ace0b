"""Fault-estimator node: :mod:`ftc_observer.fault_estimator` (eq 16) on the lockstep graph.

Per period k it takes the state estimate x_hat_k, the path curvature rho_k and the
upper-layer command u_k-1 of the previous period, and publishes g_hat_k stamped t_k.
"""
from __future__ import annotations

import numpy as np
from ftc_msgs.msg import ActuatorState, FaultEstimate, PathMeasurement, StateEstimate, UpperLayerCommand

from ftc_common import topics
from ftc_common.ros_io import ParamSpec
from ftc_common.stage_node import StageNode, run_stage
from ftc_observer.stages import estimator_from_params, fault_estimate_fields, fault_estimator_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "form": ParamSpec("estimate form", choices=("paper", "injection")),
    "lowpass_tau": ParamSpec("low-pass time constant on g_hat [s], 0 = off", 0.0, 10.0),
}


class FaultEstimatorNode(StageNode):
    package, config_file, params = "ftc_observer", "fault_estimator.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("fault_estimator", **kwargs)
        self.estimator = estimator_from_params(self.p)
        self.add_output(FaultEstimate, topics.FAULT_ESTIMATE)
        self.add_input("state", StateEstimate, topics.STATE_ESTIMATE)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        self.add_input("actuators", ActuatorState, topics.ACTUATOR_STATE)
        self.add_input("cmd", UpperLayerCommand, topics.UPPER_COMMAND, previous=True)
        self._last = FaultEstimate(**fault_estimate_fields(np.zeros(4)))

    def compute(self, stamp, current, previous) -> None:
        fields = fault_estimator_step(self.estimator, current["state"], current["path"], previous["cmd"],
                                      current["actuators"])
        msg = FaultEstimate(**fields)
        msg.header.stamp, msg.header.frame_id = stamp, "base_link"
        self._last = msg
        self.publish(topics.FAULT_ESTIMATE, msg)

    def hold(self, stamp) -> None:
        self._last.header.stamp = stamp
        self.publish(topics.FAULT_ESTIMATE, self._last)


def main(args=None) -> int:
    return run_stage(FaultEstimatorNode, "fault_estimator", args)


if __name__ == "__main__":
    raise SystemExit(main())
