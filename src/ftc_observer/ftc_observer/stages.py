"""The observer and fault-estimator stages, declared once (:mod:`ftc_common.stage_spec`).

Pure (no rclpy): the nodes (``StageNode``), the headless runner and offline reprocessing run
:data:`OBSERVER` and :data:`FAULT_ESTIMATOR` with rclpy messages, stand-ins and rosbags
messages (same field names), so all three run the same code. ``cmd`` is the upper-layer
command of the previous period (None at the first period).
"""
from __future__ import annotations

import math

import numpy as np

from ftc_common.design_model import DesignParams
from ftc_common import topics
from ftc_common.node_config import dataclass_from_params
from ftc_common.params import PERIOD, VEHICLE, ParamSpec, param_specs
from ftc_common.stage_spec import In, Out, StageSpec
from ftc_common.validation import finite
from ftc_common.vehicle import vehicle_params
from ftc_observer.fault_estimator import TdeParams, TimeDelayEstimator
from ftc_observer.luenberger import LuenbergerObserver, LuenbergerParams
from ftc_observer.smo import SlidingModeObserver, SmoParams


def previous_command(cmd) -> np.ndarray:
    """u_k-1 = [delta_f, DeltaMz] of the previous period's upper-layer command (zeros if none)."""
    return np.array(_previous_command(cmd), dtype=float)


def _previous_command(cmd) -> tuple[float, float]:
    return (0.0, 0.0) if cmd is None else (float(cmd.front_steer), float(cmd.yaw_moment))


def rear_angle(actuators) -> float:
    """Measured rear road-wheel angle, the known rear-steer input of docs/equations.md 4.3 item 1
    (0 without an actuator-state input)."""
    return 0.0 if actuators is None else float(actuators.rear_steer_angle)


def _float_list(values) -> list[float]:
    """[float(v) for v in values], the quick way for a float64 array (same values)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64:
        return values.tolist()
    return [float(v) for v in values]


def _norm(a: np.ndarray) -> float:
    """float(np.linalg.norm(a)) of a 1-D float64 array, computed as norm does (sqrt of
    a.dot(a)) without its generic dispatch."""
    v = a.ravel(order='K')
    return math.sqrt(v.dot(v))


def observer_step(observer, path, imu, cmd, actuators=None) -> dict:
    """StateEstimate fields for period k (eq 12-15 via ``observer.step``)."""
    y = (float(imu.angular_velocity.z), float(path.heading_error), float(path.lateral_offset))
    u = _previous_command(cmd)
    d_r = rear_angle(actuators)
    finite(*y, *u, path.longitudinal_speed, path.curvature, d_r)
    out = observer.step(np.array(y), path.longitudinal_speed, path.curvature, np.array(u),
                        rear_steer=d_r)
    x_hat = _float_list(out.x_hat)
    return {"sideslip": x_hat[0], "yaw_rate": x_hat[1],
            "heading_error": x_hat[2], "lateral_offset": x_hat[3],
            "longitudinal_speed": float(path.longitudinal_speed),
            "output_error": _float_list(out.output_error),
            "switching_gain": _float_list(out.switching_gain),
            "injection": _float_list(out.injection)}


def fault_estimate_fields(g_hat: np.ndarray) -> dict:
    g = np.asarray(g_hat, dtype=float)
    values = _float_list(g)
    # ||g1_hat|| written out (not a BLAS dot, whose kernel may fuse the multiply-add): the
    # compiled headless loop computes it the same way (ftc_tools.fused_loop)
    g0, g1 = values[0], values[1]
    return {"g_hat": values, "g_hat_norm": _norm(g), "g1_hat_norm": math.sqrt(g0 * g0 + g1 * g1)}


def fault_estimator_step(estimator, state, path, cmd, actuators=None) -> dict:
    """FaultEstimate fields for period k (eq 16 via ``estimator.step``)."""
    x_hat = np.array((state.sideslip, state.yaw_rate, state.heading_error, state.lateral_offset))
    u = _previous_command(cmd)
    injection = np.asarray(state.injection, dtype=float)
    d_r = rear_angle(actuators)
    finite(*x_hat.tolist(), *u, *injection.tolist(), state.longitudinal_speed, path.curvature, d_r)
    g_hat = estimator.step(x_hat, state.longitudinal_speed, path.curvature, np.array(u), injection,
                           rear_steer=d_r)
    return fault_estimate_fields(g_hat)


def observer_from_params(p: dict):
    """The pure observer a parameter set describes (also used by offline reprocessing)."""
    design = DesignParams.from_vehicle(vehicle_params(p["vehicle"]))
    if p["estimator"] == "luenberger":
        params = LuenbergerParams(poles=tuple(p["poles"]), form=p["luenberger_form"])
        return LuenbergerObserver(design, params, period=p["period"])
    return SlidingModeObserver(design, dataclass_from_params(SmoParams, p), period=p["period"])


def estimator_from_params(p: dict) -> TimeDelayEstimator:
    """The pure estimator a parameter set describes (also used by offline reprocessing)."""
    design = DesignParams.from_vehicle(vehicle_params(p["vehicle"]))
    return TimeDelayEstimator(design, TdeParams(form=p["form"], lowpass_tau=p["lowpass_tau"]),
                              period=p["period"])


# --- the declarations ----------------------------------------------------------------------

#: StateEstimate.SMO / LUENBERGER (ftc_msgs/StateEstimate constants)
SMO, LUENBERGER = 0, 1

OBSERVER_PARAMS = {
    **param_specs(SmoParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
    "estimator": ParamSpec("which observer: sliding mode (seed 000) or Luenberger (seed 002)", choices=("smo", "luenberger")),
    "luenberger_form": ParamSpec("Luenberger observer form (seed 002 eqs 5-6)", choices=("current", "predictor")),
}

FAULT_ESTIMATOR_PARAMS = {
    **param_specs(TdeParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
}


def _observer_stage_step(observer, p, i) -> dict:
    fields = observer_step(observer, i["path"], i["imu"], i["cmd"], i["actuators"])
    fields["estimator"] = LUENBERGER if p["estimator"] == "luenberger" else SMO
    return {"state": fields}


def _fault_estimator_stage_step(estimator, p, i) -> dict:
    return {"fault": fault_estimator_step(estimator, i["state"], i["path"], i["cmd"], i["actuators"])}


#: Per period k: y_k = [yaw rate (IMU), heading error, lateral offset (path measurement)],
#: vx_k, rho_k, the measured rear angle and u_k-1 = [delta_f, DeltaMz] of the SMC's previous
#: period (zero at k = 0) -> x_hat_k (sideslip estimated, not measured), stamped t_k.
OBSERVER = StageSpec(
    name="observer", package="ftc_observer", config_file="observer.yaml", params=OBSERVER_PARAMS,
    inputs=(In("path", topics.PATH_MEASUREMENT), In("imu", topics.IMU),
            In("actuators", topics.ACTUATOR_STATE),
            In("cmd", topics.UPPER_COMMAND, previous=True)),
    outputs=(Out("state", topics.STATE_ESTIMATE),),
    build=lambda p: observer_from_params(p), step=_observer_stage_step,
    summary="sliding-mode observer (seed 000 eqs 12-15) or the Luenberger baseline (seed 002)")

#: Per period k: x_hat_k, rho_k and u_k-1 -> g_hat_k (eq 16), stamped t_k; zeros are held
#: before the first valid period.
FAULT_ESTIMATOR = StageSpec(
    name="fault_estimator", package="ftc_observer", config_file="fault_estimator.yaml",
    params=FAULT_ESTIMATOR_PARAMS,
    inputs=(In("state", topics.STATE_ESTIMATE), In("path", topics.PATH_MEASUREMENT),
            In("actuators", topics.ACTUATOR_STATE),
            In("cmd", topics.UPPER_COMMAND, previous=True)),
    outputs=(Out("fault", topics.FAULT_ESTIMATE),),
    build=lambda p: estimator_from_params(p), step=_fault_estimator_stage_step,
    initial=lambda p: {"fault": fault_estimate_fields(np.zeros(4))},
    summary="time-delay estimate g_hat of the lumped fault (seed 000 eq 16)", aliases=("tde",))

STAGES = (OBSERVER, FAULT_ESTIMATOR)
