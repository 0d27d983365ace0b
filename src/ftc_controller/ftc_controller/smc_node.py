"""Upper-layer SMC node: :mod:`ftc_controller.smc` (seed 000 eqs 17-22) on the lockstep graph.

Per period k: x_c = [beta_hat_k (observer), yaw rate (IMU), heading error, lateral offset
(path measurement)], vx_k, rho_k and g_hat_k (fault estimator; zeros when
``use_fault_estimate`` is false, the paper's "without FTC"). Publishes the upper-layer command
[delta_f, DeltaMz] for the allocator and the front-steer command for the steering servo, both
stamped t_k.
"""
from __future__ import annotations

from ftc_msgs.msg import (ActuatorState, FaultEstimate, PathMeasurement, StateEstimate,
                          SteeringCommand, UpperLayerCommand)
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec
from ftc_common.stage_node import StageNode, run_stage
from ftc_controller.stages import smc_from_params, smc_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "use_fault_estimate": ParamSpec("false: g_hat forced to 0 (tau = epsilon, 'without FTC')"),
    "mu_road": ParamSpec("road friction for the reference yaw-rate clamp [-]", 0.05, 2.0),
    "wn": ParamSpec("path-error natural frequency on the surface [rad/s]", 0.1, 20.0),
    "zeta": ParamSpec("path-error damping on the surface [-]", 0.1, 5.0),
    "switching": ParamSpec("switching term form", choices=("vector_norm", "componentwise")),
    "epsilon": ParamSpec("tau = ||g1_hat|| + epsilon [mixed units]", 1e-6, 100.0),
    "xi2": ParamSpec("boundary-layer thickness on ||s|| [mixed units]", 1e-6, 10.0),
    "epsilon_componentwise": ParamSpec("componentwise epsilon [rad/s, rad/s^2]"),
    "xi2_componentwise": ParamSpec("componentwise layer [rad, rad/s]"),
    "layer_gain_max": ParamSpec("largest layer gain tau/xi2 before the layer widens [1/s]", 0.1, 1000.0),
    "feedforward": ParamSpec("equivalent control", choices=("fixed", "literal")),
    "explicit_compensation": ParamSpec("u1 also cancels g1_hat (EQUATIONS.md 1.7 option)"),
    "tde_error_bound": ParamSpec("tau = epsilon + this with explicit compensation", 0.0, 100.0),
    "rho_filter_tau": ParamSpec("low pass of the curvature for gamma_d_dot [s]", 1e-3, 10.0),
    "friction_margin": ParamSpec("|gamma_d| <= margin*mu_road*g/vx [-]", 0.1, 1.5),
    "steer_limit": ParamSpec("|delta_f| limit [rad]", 0.01, 1.0),
    "yaw_moment_limit": ParamSpec("|DeltaMz| limit [N m]", 1.0, 1e5),
}


class SmcNode(StageNode):
    package, config_file, params = "ftc_controller", "smc_controller.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("smc_controller", **kwargs)
        self.controller = smc_from_params(self.p)
        self.use_fault_estimate = bool(self.p["use_fault_estimate"])
        self.add_output(UpperLayerCommand, topics.UPPER_COMMAND)
        self.add_output(SteeringCommand, topics.FRONT_STEER_CMD)
        self.add_input("state", StateEstimate, topics.STATE_ESTIMATE)
        self.add_input("fault", FaultEstimate, topics.FAULT_ESTIMATE)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        self.add_input("imu", Imu, topics.IMU)
        self.add_input("actuators", ActuatorState, topics.ACTUATOR_STATE)
        self._last = (UpperLayerCommand(), SteeringCommand())

    def compute(self, stamp, current, previous) -> None:
        upper, steer = smc_step(self.controller, self.use_fault_estimate, current["state"],
                                current["fault"], current["path"], current["imu"], current["actuators"])
        self._last = (UpperLayerCommand(**upper), SteeringCommand(**steer))
        self._send(stamp)

    def _send(self, stamp) -> None:
        cmd, steer = self._last
        cmd.header.stamp = steer.header.stamp = stamp
        cmd.header.frame_id = steer.header.frame_id = "base_link"
        self.publish(topics.UPPER_COMMAND, cmd)
        self.publish(topics.FRONT_STEER_CMD, steer)

    hold = _send


def main(args=None) -> int:
    return run_stage(SmcNode, "smc_controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
