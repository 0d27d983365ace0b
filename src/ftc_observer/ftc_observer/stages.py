"""One period of the observer and fault-estimator stages, from input messages to output fields.

Pure (no rclpy): the nodes call these with rclpy messages, offline reprocessing with the
rosbags messages of a recorded bag (same field names), so both run the same code.
``cmd`` is the upper-layer command of the previous period (None at the first period).
"""
from __future__ import annotations

import numpy as np

from ftc_common.design_model import DesignParams
from ftc_common.node_config import dataclass_from_params
from ftc_common.validation import finite
from ftc_common.vehicle import load_vehicle_params
from ftc_observer.fault_estimator import TdeParams, TimeDelayEstimator
from ftc_observer.luenberger import LuenbergerObserver, LuenbergerParams
from ftc_observer.smo import SlidingModeObserver, SmoParams


def previous_command(cmd) -> np.ndarray:
    """u_k-1 = [delta_f, DeltaMz] of the previous period's upper-layer command (zeros if none)."""
    return np.array((0.0, 0.0) if cmd is None else (cmd.front_steer, cmd.yaw_moment), dtype=float)


def rear_angle(actuators) -> float:
    """Measured rear road-wheel angle, the known rear-steer input of EQUATIONS.md 4.3 item 1
    (0 without an actuator-state input)."""
    return 0.0 if actuators is None else float(actuators.rear_steer_angle)


def observer_step(observer, path, imu, cmd, actuators=None) -> dict:
    """StateEstimate fields for period k (eq 12-15 via ``observer.step``)."""
    y = np.array((imu.angular_velocity.z, path.heading_error, path.lateral_offset), dtype=float)
    u = previous_command(cmd)
    d_r = rear_angle(actuators)
    finite(*y, *u, path.longitudinal_speed, path.curvature, d_r)
    out = observer.step(y, path.longitudinal_speed, path.curvature, u, rear_steer=d_r)
    return {"sideslip": float(out.x_hat[0]), "yaw_rate": float(out.x_hat[1]),
            "heading_error": float(out.x_hat[2]), "lateral_offset": float(out.x_hat[3]),
            "longitudinal_speed": float(path.longitudinal_speed),
            "output_error": [float(v) for v in out.output_error],
            "switching_gain": [float(v) for v in out.switching_gain],
            "injection": [float(v) for v in out.injection]}


def fault_estimate_fields(g_hat: np.ndarray) -> dict:
    return {"g_hat": [float(v) for v in g_hat], "g_hat_norm": float(np.linalg.norm(g_hat)),
            "g1_hat_norm": float(np.linalg.norm(g_hat[:2]))}


def fault_estimator_step(estimator, state, path, cmd, actuators=None) -> dict:
    """FaultEstimate fields for period k (eq 16 via ``estimator.step``)."""
    x_hat = np.array((state.sideslip, state.yaw_rate, state.heading_error, state.lateral_offset))
    u = previous_command(cmd)
    injection = np.asarray(state.injection, dtype=float)
    d_r = rear_angle(actuators)
    finite(*x_hat, *u, *injection, state.longitudinal_speed, path.curvature, d_r)
    g_hat = estimator.step(x_hat, state.longitudinal_speed, path.curvature, u, injection, rear_steer=d_r)
    return fault_estimate_fields(g_hat)


def observer_from_params(p: dict):
    """The pure observer a parameter set describes (also used by offline reprocessing)."""
    design = DesignParams.from_vehicle(load_vehicle_params(p["vehicle"]))
    if p["estimator"] == "luenberger":
        params = LuenbergerParams(poles=tuple(p["poles"]), form=p["luenberger_form"])
        return LuenbergerObserver(design, params, period=p["period"])
    return SlidingModeObserver(design, dataclass_from_params(SmoParams, p), period=p["period"])


def estimator_from_params(p: dict) -> TimeDelayEstimator:
    """The pure estimator a parameter set describes (also used by offline reprocessing)."""
    design = DesignParams.from_vehicle(load_vehicle_params(p["vehicle"]))
    return TimeDelayEstimator(design, TdeParams(form=p["form"], lowpass_tau=p["lowpass_tau"]),
                              period=p["period"])
