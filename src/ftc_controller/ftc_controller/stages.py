"""One period of the controller stages, from input messages to output fields (pure, no rclpy).

Called by the nodes with rclpy messages and by offline reprocessing with a bag's messages.
"""
from __future__ import annotations

import numpy as np

from ftc_common.design_model import DesignParams
from ftc_common.node_config import dataclass_from_params
from ftc_common.validation import finite
from ftc_common.vehicle import vehicle_params
from ftc_controller.smc import SlidingModeController, SmcParams


def smc_step(controller, use_fault_estimate: bool, state, fault, path, imu,
             actuators=None) -> tuple[dict, dict]:
    """UpperLayerCommand and SteeringCommand fields for period k (eqs 17-22).

    x_c = [beta_hat (observer), yaw rate (IMU), heading error, lateral offset (measured)]; the
    measured rear angle is a known input (EQUATIONS.md 4.3 item 1).
    """
    x_c = np.array((state.sideslip, imu.angular_velocity.z, path.heading_error, path.lateral_offset))
    g_hat = np.asarray(fault.g_hat, dtype=float) if use_fault_estimate else np.zeros(4)
    d_r = 0.0 if actuators is None else float(actuators.rear_steer_angle)
    finite(*x_c.tolist(), *g_hat.tolist(), path.longitudinal_speed, path.curvature, d_r)
    out = controller.step(x_c, path.longitudinal_speed, path.curvature, g_hat, rear_steer=d_r)
    front_steer = float(out.front_steer)
    surface = out.surface
    surface = surface.tolist() if isinstance(surface, np.ndarray) and surface.dtype == np.float64 \
        else [float(v) for v in surface]
    upper = {"front_steer": front_steer, "yaw_moment": float(out.yaw_moment),
             "sliding_surface": surface, "switching_gain": float(out.tau),
             "reference_yaw_rate": float(out.reference_yaw_rate), "saturated": bool(out.saturated)}
    return upper, {"angle": front_steer}


def baseline_from_params(p: dict):
    """The baseline follower a parameter set describes (vehicle file + LQR weights and limits)."""
    from ftc_controller.baseline import BaselineController, BaselineParams

    q = dict(p)
    vehicle = vehicle_params(q.pop("vehicle"))
    return BaselineController(BaselineParams.from_vehicle(vehicle, **q))


def baseline_step(controller, path, imu):
    """The baseline follower's output for period k (front steer, wheel torques in WHEELS order)."""
    return controller.step(path.lateral_offset, path.heading_error, path.curvature,
                           path.longitudinal_speed, imu.angular_velocity.z, path.reference_speed)


def smc_from_params(p: dict) -> SlidingModeController:
    """The pure controller a parameter set describes (also used by offline reprocessing)."""
    design = DesignParams.from_vehicle(vehicle_params(p["vehicle"]))
    return SlidingModeController(design, dataclass_from_params(SmcParams, p), period=p["period"])


def pose_from_odometry(odom) -> tuple[float, float, float, float, float, float]:
    """(x, y, heading, vx, vy, yaw_rate) of a nav_msgs/Odometry (planar, heading from z/w)."""
    import math
    q = odom.pose.pose.orientation
    heading = 2.0 * math.atan2(q.z, q.w)
    t = odom.twist.twist
    return (odom.pose.pose.position.x, odom.pose.pose.position.y, heading,
            t.linear.x, t.linear.y, t.angular.z)


def projection_from_measurement(path):
    """The ftc_common.paths.Projection a PathMeasurement carries (the reference of seed 001)."""
    from ftc_common.paths import Projection
    return Projection(s=path.arc_length, x_ref=path.reference_x, y_ref=path.reference_y,
                      heading=path.reference_heading, curvature=path.curvature,
                      lateral_offset=path.lateral_offset, heading_error=path.heading_error)


def front_nominal_from_params(p: dict):
    """(FrontNominalController, BaselineParams for the speed-keeping torques) of a parameter set."""
    from ftc_controller.baseline import BaselineParams
    from ftc_controller.front_nominal import FrontNominalController, FrontNominalParams

    vehicle = vehicle_params(p["vehicle"])
    params = FrontNominalParams.from_vehicle(vehicle, k0=p["k0"], k1=p["k1"],
                                             yaw_rate_gain=p["yaw_rate_gain"],
                                             heading_form=p["heading_form"], steer_limit=p["steer_limit"])
    controller = FrontNominalController(params, vehicle.lf + vehicle.lr, period=p["period"])
    return controller, BaselineParams.from_vehicle(vehicle, k_v=p["k_v"])


def front_nominal_step(controller, speed_params, path, imu, odom) -> tuple[dict, dict]:
    """SteeringCommand and WheelTorques fields for period k (EQUATIONS.md 2.7 + 1.8 speed law)."""
    from ftc_controller.baseline import speed_force, speed_keeping_torques

    x, y, heading, vx, vy, _ = pose_from_odometry(odom)
    yaw_rate = imu.angular_velocity.z
    finite(x, y, heading, vx, vy, yaw_rate, path.lateral_offset, path.heading_error,
           path.curvature, path.reference_speed)
    out = controller.step(x, y, heading, vx, vy, yaw_rate, projection_from_measurement(path))
    force = speed_force(speed_params, path.reference_speed, path.longitudinal_speed)
    torque, clipped = speed_keeping_torques(speed_params, force)
    return ({"angle": float(out.front_steer)},
            {"torque": clipped, "total_force_demand": float(force),
             "saturated": bool(out.saturated or (clipped != torque).any())})


REAR_FIELDS = ("K0", "K1", "rear_law", "c1", "K2", "K3", "K4", "filter_wn", "reference_rate_limit",
               "actuation", "reference_acceleration", "frame_swap", "yaw_rate_gain")


def rear_steer_from_params(p: dict):
    """(RearSteerController, reference Path) of a parameter set: the path comes from the scenario."""
    from vehicle_sim.scenario import load_scenario

    from ftc_controller.rear_steer import RearSteerController, RearSteerParams

    if not p["scenario"]:
        raise ValueError("parameter scenario (the reference path to follow) is required")
    path = load_scenario(p["scenario"]).make_path()
    params = dataclass_from_params(RearSteerParams, {k: p[k] for k in REAR_FIELDS})
    return RearSteerController(params, vehicle_params(p["vehicle"]), period=p["period"]), path


def rear_steer_step(controller, path_ref, status, imu, odom, actuators) -> dict:
    """RearSteerCommand fields for period k: idle until the monitor's mode is REAR_STEER_ACTIVE
    (1), then the flatness reference + backstepping torque (EQUATIONS.md 2.4-2.6)."""
    x, y, heading, vx, vy, _ = pose_from_odometry(odom)
    t = status.header.stamp.sec + status.header.stamp.nanosec * 1e-9
    d_f, d_r, d_r_dot = actuators.front_steer_angle, actuators.rear_steer_angle, actuators.rear_steer_rate
    finite(x, y, heading, vx, vy, d_f, d_r, d_r_dot, imu.angular_velocity.z)
    if status.mode == 1 and not controller.active:
        controller.activate(t, d_r, d_r_dot)
    out = controller.step(t, x, y, heading, vx, vy, d_f, d_r, d_r_dot, path_ref,
                          yaw_rate=imu.angular_velocity.z)
    return {"control_mode": 1 if out.mode == "torque" else 0, "active": bool(out.active),
            "reference_angle": float(out.reference_angle), "reference_rate": float(out.reference_rate),
            "actuator_torque": float(out.actuator_torque)}
