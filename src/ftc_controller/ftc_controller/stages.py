"""One period of the controller stages, from input messages to output fields (pure, no rclpy).

Called by the nodes with rclpy messages and by offline reprocessing with a bag's messages.
"""
from __future__ import annotations

import numpy as np

from ftc_common.design_model import DesignParams
from ftc_common.node_config import dataclass_from_params
from ftc_common.validation import finite
from ftc_common.vehicle import load_vehicle_params
from ftc_controller.smc import SlidingModeController, SmcParams


def smc_step(controller, use_fault_estimate: bool, state, fault, path, imu) -> tuple[dict, dict]:
    """UpperLayerCommand and SteeringCommand fields for period k (eqs 17-22).

    x_c = [beta_hat (observer), yaw rate (IMU), heading error, lateral offset (measured)].
    """
    x_c = np.array((state.sideslip, imu.angular_velocity.z, path.heading_error, path.lateral_offset))
    g_hat = np.asarray(fault.g_hat, dtype=float) if use_fault_estimate else np.zeros(4)
    finite(*x_c, *g_hat, path.longitudinal_speed, path.curvature)
    out = controller.step(x_c, path.longitudinal_speed, path.curvature, g_hat)
    upper = {"front_steer": float(out.front_steer), "yaw_moment": float(out.yaw_moment),
             "sliding_surface": [float(v) for v in out.surface], "switching_gain": float(out.tau),
             "reference_yaw_rate": float(out.reference_yaw_rate), "saturated": bool(out.saturated)}
    return upper, {"angle": float(out.front_steer)}


def baseline_step(controller, path, imu):
    """The baseline follower's output for period k (front steer, wheel torques in WHEELS order)."""
    return controller.step(path.lateral_offset, path.heading_error, path.curvature,
                           path.longitudinal_speed, imu.angular_velocity.z, path.reference_speed)


def smc_from_params(p: dict) -> SlidingModeController:
    """The pure controller a parameter set describes (also used by offline reprocessing)."""
    design = DesignParams.from_vehicle(load_vehicle_params(p["vehicle"]))
    return SlidingModeController(design, dataclass_from_params(SmcParams, p), period=p["period"])
