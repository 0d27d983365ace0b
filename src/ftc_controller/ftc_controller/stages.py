"""The controller stages, declared once (:mod:`ftc_common.stage_spec`): the path tracker every
configuration runs first, the seed-000 SMC, the baseline follower, seed 001's nominal front
steering and its rear-steer controller.

Pure (no rclpy): the nodes, the headless runner and offline reprocessing run these specs with
rclpy messages, stand-ins and a bag's messages (same field names).
"""
from __future__ import annotations

from math import atan2 as _atan2

import numpy as np

from ftc_common.design_model import DesignParams
from ftc_common import topics
from ftc_common.node_config import dataclass_from_params
from ftc_common.params import PERIOD, VEHICLE, ParamSpec, param_specs
from ftc_common.stage_spec import In, Out, StageSpec
from ftc_common.wheels import wheel_fields
from ftc_common.validation import finite
from ftc_common.vehicle import vehicle_params
from ftc_controller.baseline import BaselineParams
from ftc_controller.front_nominal import FrontNominalParams
from ftc_common.reference_path import PathFromPosesError, path_measurement_fields
from ftc_common.validation import InvalidInput
from ftc_controller.path_tracker import PathTracker, PathTrackerParams, ground_speed
from ftc_controller.rear_steer import RearSteerParams
from ftc_controller.smc import SlidingModeController, SmcParams


def smc_step(controller, use_fault_estimate: bool, state, fault, path, imu,
             actuators=None) -> tuple[dict, dict]:
    """UpperLayerCommand and SteeringCommand fields for period k (eqs 17-22).

    x_c = [beta_hat (observer), yaw rate (IMU), heading error, lateral offset (measured)]; the
    measured rear angle is a known input (docs/equations.md 4.3 item 1).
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


def planar_pose(odom) -> tuple[float, float, float, float, float]:
    """(x, y, heading, vx, vy) of a nav_msgs/Odometry (planar, heading = 2 atan2(z, w))."""
    pose, v = odom.pose.pose, odom.twist.twist.linear
    q = pose.orientation
    return pose.position.x, pose.position.y, 2.0 * _atan2(q.z, q.w), v.x, v.y


def pose_from_odometry(odom) -> tuple[float, float, float, float, float, float]:
    """(x, y, heading, vx, vy, yaw_rate) of a nav_msgs/Odometry (:func:`planar_pose` + yaw rate)."""
    return (*planar_pose(odom), odom.twist.twist.angular.z)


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
    """SteeringCommand and WheelTorques fields for period k (docs/equations.md 2.7 + 1.8 speed law)."""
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




def rear_steer_from_params(p: dict):
    """(RearSteerController, PathOfMessage) of a parameter set: the reference path comes from
    /reference/path, rebuilt as the path tracker rebuilds it (ftc_common.reference_path)."""
    from ftc_common.reference_path import PathOfMessage

    from ftc_controller.rear_steer import RearSteerController, RearSteerParams

    params = dataclass_from_params(RearSteerParams, {k: p[k] for k in param_specs(RearSteerParams)})
    return RearSteerController(params, vehicle_params(p["vehicle"]), period=p["period"]), PathOfMessage()


def rear_steer_step(controller, path_ref, status, imu, odom, actuators) -> dict:
    """RearSteerCommand fields for period k: idle until the monitor's mode is REAR_STEER_ACTIVE
    (1), then the flatness reference + backstepping torque (docs/equations.md 2.4-2.6)."""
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


# --- the declarations ----------------------------------------------------------------------

#: RearSteerCommand.ANGLE / TORQUE, MonitorStatus.REAR_STEER_ACTIVE (ftc_msgs constants)
ANGLE, TORQUE, REAR_STEER_ACTIVE = 0, 1, 1

SMC_PARAMS = {
    **param_specs(SmcParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
    "use_fault_estimate": ParamSpec("false: g_hat forced to 0 (tau = epsilon, 'without FTC')"),
}

BASELINE_PARAMS = {
    **param_specs(BaselineParams),
    "vehicle": VEHICLE,
}

FRONT_NOMINAL_PARAMS = {
    **param_specs(FrontNominalParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
    "k_v": param_specs(BaselineParams)["k_v"],   # the speed keeping is the baseline's
}

REAR_STEER_PARAMS = {
    **param_specs(RearSteerParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
}

PATH_TRACKER_PARAMS = param_specs(PathTrackerParams)


def _smc_stage_step(controller, p, i) -> dict:
    upper, steer = smc_step(controller, bool(p["use_fault_estimate"]), i["state"], i["fault"],
                            i["path"], i["imu"], i["actuators"])
    return {"upper": upper, "steer": steer}


def _smc_initial(p) -> dict:
    return {"upper": {"front_steer": 0.0, "yaw_moment": 0.0, "sliding_surface": [],
                      "switching_gain": 0.0, "reference_yaw_rate": 0.0, "saturated": False},
            "steer": {"angle": 0.0}}


def _zero_drive(p) -> dict:
    """Front steer and wheel torques of zero (what a drive stage holds before its first valid
    period)."""
    return {"steer": {"angle": 0.0},
            "torques": {"torque": wheel_fields((0.0, 0.0, 0.0, 0.0)), "total_force_demand": 0.0,
                        "saturated": False}}


def _baseline_stage_step(controller, p, i) -> dict:
    from ftc_common.validation import InvalidInput
    out = baseline_step(controller, i["path"], i["imu"])
    if out.held:   # the controller saw a non-finite input and repeated its last output
        raise InvalidInput("non-finite path measurement or yaw rate")
    return {"steer": {"angle": out.front_steer},
            "torques": {"torque": wheel_fields(out.wheel_torque),
                        "total_force_demand": out.total_force, "saturated": out.saturated}}


def _front_nominal_stage_step(built, p, i) -> dict:
    controller, speed = built
    steer, torques = front_nominal_step(controller, speed, i["path"], i["imu"], i["odom"])
    torques["torque"] = wheel_fields(torques["torque"])
    return {"steer": steer, "torques": torques}


def _rear_steer_stage_step(built, p, i) -> dict:
    controller, paths = built
    try:
        path = paths(i["route"])
    except PathFromPosesError as err:
        raise InvalidInput(f"reference path: {err}") from None
    return {"rear": rear_steer_step(controller, path, i["status"], i["imu"], i["odom"],
                                    i["actuators"])}


def path_tracker_step(tracker, odom) -> dict:
    """PathMeasurement fields of period k: the odometry pose projected on the tracked path
    (the pose, heading = 2 atan2(z, w), and the planar velocity: what READS declares)."""
    x, y, heading, vx, vy = planar_pose(odom)
    finite(x, y, heading, vx, vy)
    proj = tracker.track(x, y, heading)
    return path_measurement_fields(proj, ground_speed(vx, vy), tracker.reference_speed)


def _path_tracker_stage_step(tracker, p, i) -> dict:
    try:
        tracker.use(i["route"])
    except PathFromPosesError as err:
        raise InvalidInput(f"reference path: {err}") from None
    return {"path": path_tracker_step(tracker, i["odom"])}


def _path_tracker_report(tracker):
    from ftc_common.stage_spec import Report

    if tracker.past_end_s is None:
        return None
    return Report(event=f"past the end of the reference path (s = {tracker.past_end_s:.2f} m > "
                  f"length {tracker.path.length:.2f} m): errors are measured to its straight "
                  "extension", event_values=(("path_length_m", f"{tracker.path.length:.3f}"),))


#: Per period k: x_c = [beta_hat_k (observer), yaw rate (IMU), heading error, lateral offset
#: (path measurement)], vx_k, rho_k, g_hat_k (zeros when use_fault_estimate is false: the
#: paper's "without FTC") and the measured rear angle -> the upper-layer command [delta_f,
#: DeltaMz] for the allocator and the front-steer command, both stamped t_k.
SMC = StageSpec(
    name="smc_controller", package="ftc_controller", config_file="smc_controller.yaml",
    params=SMC_PARAMS,
    inputs=(In("state", topics.STATE_ESTIMATE), In("fault", topics.FAULT_ESTIMATE),
            In("path", topics.PATH_MEASUREMENT), In("imu", topics.IMU),
            In("actuators", topics.ACTUATOR_STATE)),
    outputs=(Out("upper", topics.UPPER_COMMAND), Out("steer", topics.FRONT_STEER_CMD)),
    build=lambda p: smc_from_params(p), step=_smc_stage_step, initial=_smc_initial,
    summary="upper-layer sliding-mode controller (seed 000 eqs 17-22)", aliases=("smc", "controller"))

#: Per period k: the path measurement and the IMU sample of one stamp -> front-steer and
#: wheel-torque commands with that stamp.
BASELINE = StageSpec(
    name="baseline_controller", package="ftc_controller", config_file="baseline_controller.yaml",
    params=BASELINE_PARAMS,
    inputs=(In("path", topics.PATH_MEASUREMENT), In("imu", topics.IMU)),
    outputs=(Out("steer", topics.FRONT_STEER_CMD), Out("torques", topics.WHEEL_TORQUE_CMD)),
    build=lambda p: baseline_from_params(p), step=_baseline_stage_step, initial=_zero_drive,
    summary="LQR path follower on the lateral error model + speed keeping (no fault tolerance)",
    aliases=("baseline",))

#: Per period k: the GNSS pose and velocity (/sensors/odom), the gyro yaw rate and the path
#: measurement (its projection is the reference) -> the front road-wheel angle command and
#: load-proportional speed-keeping torques, stamped t_k (seed 001's "previously designed"
#: front controller, docs/equations.md 2.7).
FRONT_NOMINAL = StageSpec(
    name="front_nominal_controller", package="ftc_controller",
    config_file="front_nominal_controller.yaml", params=FRONT_NOMINAL_PARAMS,
    inputs=(In("path", topics.PATH_MEASUREMENT), In("imu", topics.IMU),
            In("odom", topics.SENSED_ODOM)),
    outputs=(Out("steer", topics.FRONT_STEER_CMD), Out("torques", topics.WHEEL_TORQUE_CMD)),
    build=lambda p: front_nominal_from_params(p), step=_front_nominal_stage_step,
    initial=_zero_drive, summary="nominal front steering of seed 001 (docs/equations.md 2.7) + speed keeping",
    aliases=("front_nominal",))

#: Per period k: the monitor status, the GNSS pose and velocity, the gyro yaw rate and the
#: measured road-wheel angles -> RearSteerCommand stamped t_k: idle (angle 0) until the status
#: says REAR_STEER_ACTIVE, then the flatness reference (docs/equations.md 2.4, 2.5) from the
#: measured rear angle and the backstepping torque U_r (2.6).
REAR_STEER = StageSpec(
    name="rear_steer_controller", package="ftc_controller",
    config_file="rear_steer_controller.yaml", params=REAR_STEER_PARAMS,
    inputs=(In("status", topics.MONITOR_STATUS), In("imu", topics.IMU),
            In("odom", topics.SENSED_ODOM), In("actuators", topics.ACTUATOR_STATE),
            In("route", topics.REFERENCE_PATH, latched=True)),
    outputs=(Out("rear", topics.REAR_STEER_CMD),),
    build=lambda p: rear_steer_from_params(p), step=_rear_steer_stage_step,
    initial=lambda p: {"rear": {"control_mode": ANGLE, "active": False, "reference_angle": 0.0,
                                "reference_rate": 0.0, "actuator_torque": 0.0}},
    summary="seed 001 rear steering: flatness reference + backstepping torque",
    aliases=("rear_steer",))

#: Per period k: the localisation odometry (pose) of stamp t_k and the newest reference path
#: (/reference/path, published once) -> the PathMeasurement every path follower reads,
#: stamped t_k: the pose projected on the path rebuilt from its poses, tracked from s = 0
#: (ftc_controller.path_tracker; docs/equations.md 1.3, 1.12).
PATH_TRACKER = StageSpec(
    name="path_tracker", package="ftc_controller", config_file="path_tracker.yaml",
    params=PATH_TRACKER_PARAMS,
    inputs=(In("odom", topics.SENSED_ODOM), In("route", topics.REFERENCE_PATH, latched=True)),
    outputs=(Out("path", topics.PATH_MEASUREMENT, frame_id="map"),),
    build=lambda p: PathTracker(p["reference_speed"]), step=_path_tracker_stage_step,
    report=_path_tracker_report, read_only=frozenset({"reference_speed"}),
    summary="path tracking: localisation pose projected on the published path (e, psi, rho, s)",
    aliases=("tracker",))

STAGES = (PATH_TRACKER, SMC, BASELINE, FRONT_NOMINAL, REAR_STEER)
