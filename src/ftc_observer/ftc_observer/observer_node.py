"""Observer node: :mod:`ftc_observer.smo` (or the Luenberger baseline) on the lockstep graph.

Per period k it takes y_k = [yaw rate (IMU), heading error, lateral offset (path
measurement)], vx_k and rho_k, and the upper-layer command u_k-1 = [delta_f, DeltaMz] that
the SMC published for the previous period (zero at k = 0), and publishes the estimate x_hat_k
(sideslip estimated, not measured) stamped t_k.
"""
from __future__ import annotations

from ftc_msgs.msg import ActuatorState, PathMeasurement, StateEstimate, UpperLayerCommand
from sensor_msgs.msg import Imu

from ftc_common import topics
from ftc_common.ros_io import ParamSpec
from ftc_common.stage_node import StageNode, run_stage
from ftc_observer.stages import observer_from_params, observer_step

PARAMS = {
    "vehicle": ParamSpec("vehicle parameter file name in ftc_common/config, or a YAML path"),
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "estimator": ParamSpec("which observer", choices=("smo", "luenberger")),
    "poles": ParamSpec("observer poles [rad/s], 4 distinct negative values"),
    "xi1": ParamSpec("boundary layer per channel [rad/s, rad, m]"),
    "xi0": ParamSpec("adaptation threshold per channel, 0 < xi0 <= xi1"),
    "mu0": ParamSpec("initial switching gains [rad/s^2, rad/s, m/s]"),
    "mu_min": ParamSpec("switching-gain lower clamp"),
    "k_bar": ParamSpec("adaptation gains [1/s^2]"),
    "max_substep": ParamSpec("longest Euler substep [s]", 1e-5, 0.1),
    "switching": ParamSpec("switching term form", choices=("componentwise", "vector_norm")),
    "injection_map": ParamSpec("switching injection map Gamma", choices=("output", "steering_matched")),
    "mu_law": ParamSpec("switching-gain law", choices=("plestan", "product_crossing")),
    "measurement_hold": ParamSpec("measurement between samples", choices=("foh", "zoh")),
    "luenberger_form": ParamSpec("Luenberger form", choices=("current", "predictor")),
}


class ObserverNode(StageNode):
    package, config_file, params = "ftc_observer", "observer.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("observer", **kwargs)
        self.observer = observer_from_params(self.p)
        self.estimator = StateEstimate.LUENBERGER if self.p["estimator"] == "luenberger" else StateEstimate.SMO
        self.add_output(StateEstimate, topics.STATE_ESTIMATE)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        self.add_input("imu", Imu, topics.IMU)
        self.add_input("actuators", ActuatorState, topics.ACTUATOR_STATE)
        self.add_input("cmd", UpperLayerCommand, topics.UPPER_COMMAND, previous=True)
        self._last: StateEstimate | None = None

    def compute(self, stamp, current, previous) -> None:
        fields = observer_step(self.observer, current["path"], current["imu"], previous["cmd"],
                               current["actuators"])
        msg = StateEstimate(estimator=self.estimator, **fields)
        msg.header.stamp, msg.header.frame_id = stamp, "base_link"
        self._last = msg
        self.publish(topics.STATE_ESTIMATE, msg)

    def hold(self, stamp) -> None:
        if self._last is not None:
            self._last.header.stamp = stamp
            self.publish(topics.STATE_ESTIMATE, self._last)


def main(args=None) -> int:
    return run_stage(ObserverNode, "observer", args)


if __name__ == "__main__":
    raise SystemExit(main())
