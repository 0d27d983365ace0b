"""One period of the observer and fault-estimator stages, from input messages to output fields.

Pure (no rclpy): the nodes call these with rclpy messages, offline reprocessing with the
rosbags messages of a recorded bag (same field names), so both run the same code.
``cmd`` is the upper-layer command of the previous period (None at the first period).
"""
from __future__ import annotations

import math

import numpy as np

from ftc_common.design_model import DesignParams
from ftc_common.node_config import dataclass_from_params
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
    """Measured rear road-wheel angle, the known rear-steer input of EQUATIONS.md 4.3 item 1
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
    return {"g_hat": _float_list(g), "g_hat_norm": _norm(g), "g1_hat_norm": _norm(g[:2])}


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
