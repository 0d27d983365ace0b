"""The torque-allocator stage, declared once (:mod:`ftc_common.stage_spec`).

Pure (no rclpy): the node, the headless runner and offline reprocessing run :data:`ALLOCATOR`.
Wheel arrays are in ``ftc_common.wheels.WHEELS`` order; the outputs name them.
"""
from __future__ import annotations

from typing import Optional

from ftc_common import topics
from ftc_common.node_config import dataclass_from_params
from ftc_common.params import PERIOD, VEHICLE, ParamSpec, param_specs
from ftc_common.stage_spec import In, Out, StageSpec
from ftc_common.wheels import WHEELS, wheel_fields
from ftc_common.validation import finite
from ftc_common.vehicle import vehicle_params
from ftc_allocator.allocation import AllocatorParams, TorqueAllocator


#: the fault kinds of an in-wheel motor: a wheel isolated with one of them gets no torque
MOTOR_FAULT_KINDS = ("motor_loss", "motor_dead")


def isolated_wheel_caps(monitor, torque_limit: float) -> Optional[tuple[float, ...]]:
    """The per-wheel torque caps [N m] the monitor's isolation asks for (docs/equations.md
    3.7): 0 on a wheel whose motor it isolated as failed (any motor fault kind: the
    allocator stops asking that wheel for torque and re-allocates the demand to the others),
    the allocator's own ``torque_limit`` on the rest; None without an isolated motor fault."""
    # the threshold monitor isolates nothing: its status has no (or empty) isolation fields
    kind, actuator = getattr(monitor, "fault_kind", ""), getattr(monitor, "failed_actuator", "")
    if kind not in MOTOR_FAULT_KINDS or actuator not in WHEELS:
        return None
    return tuple(0.0 if w == actuator else float(torque_limit) for w in WHEELS)


def allocator_step(allocator, cmd, state, fault, path, imu, actuators, monitor=None) -> dict:
    """WheelTorques fields for period k (eqs 23-32 with the speed-keeping row); ``monitor``
    (the previous period's MonitorStatus, when the isolation input is on) caps an isolated
    failed motor at 0 N m (:func:`isolated_wheel_caps`)."""
    a = imu.linear_acceleration
    inputs = (cmd.yaw_moment, actuators.front_steer_angle, a.x, a.y, path.longitudinal_speed,
              path.reference_speed, state.sideslip, fault.g1_hat_norm, actuators.rear_steer_angle)
    finite(*inputs)
    r = allocator.step(*inputs, wheel_torque_limit=isolated_wheel_caps(
        monitor, allocator.params.torque_limit))
    return {"torque": r.torque, "longitudinal_force": r.force, "vertical_load": r.vertical_load,
            "kf": float(r.kf), "yaw_moment_demand": float(r.yaw_moment_demand),
            "yaw_moment_achieved": float(r.yaw_moment_achieved),
            "total_force_demand": float(r.total_force_demand), "saturated": bool(r.saturated)}


def allocator_from_params(p: dict) -> TorqueAllocator:
    """The pure allocator a parameter set describes (also used by offline reprocessing)."""
    return TorqueAllocator(vehicle_params(p["vehicle"]), dataclass_from_params(AllocatorParams, p),
                           period=p["period"])


# --- the declaration -----------------------------------------------------------------------

ALLOCATOR_PARAMS = {
    **param_specs(AllocatorParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
    "use_isolation": ParamSpec("read the monitor's fault isolation (MonitorStatus of the "
                               "previous period): a motor it isolates as failed gets no torque"),
}


def _uses_isolation(p) -> bool:
    return bool(p.get("use_isolation", False))


def _allocator_stage_step(allocator, p, i) -> dict:
    fields = allocator_step(allocator, i["cmd"], i["state"], i["fault"], i["path"], i["imu"],
                            i["actuators"], i.get("monitor"))
    for key in ("torque", "longitudinal_force", "vertical_load"):
        fields[key] = wheel_fields(fields[key])
    return {"torques": fields}


def _allocator_initial(p) -> dict:
    zeros = wheel_fields((0.0, 0.0, 0.0, 0.0))
    return {"torques": {"torque": zeros, "longitudinal_force": zeros, "vertical_load": zeros,
                        "kf": 0.0, "yaw_moment_demand": 0.0, "yaw_moment_achieved": 0.0,
                        "total_force_demand": 0.0, "saturated": False}}


#: Per period k: DeltaMz_k of the upper-layer command, the measured front and rear road-wheel
#: angles, ax and ay (IMU), vx and the reference speed (path measurement), beta_hat_k and
#: ||g1_hat_k|| (adaptive kf of eq 32'), with use_isolation the monitor's status of t_k-1
#: (an isolated failed motor gets 0 N m) -> one torque per named wheel, stamped t_k.
ALLOCATOR = StageSpec(
    name="torque_allocator", package="ftc_allocator", config_file="torque_allocator.yaml",
    params=ALLOCATOR_PARAMS,
    inputs=(In("cmd", topics.UPPER_COMMAND), In("state", topics.STATE_ESTIMATE),
            In("fault", topics.FAULT_ESTIMATE), In("path", topics.PATH_MEASUREMENT),
            In("imu", topics.IMU), In("actuators", topics.ACTUATOR_STATE),
            In("monitor", topics.MONITOR_STATUS, previous=True, when=_uses_isolation)),
    outputs=(Out("torques", topics.WHEEL_TORQUE_CMD),),
    build=lambda p: allocator_from_params(p), step=_allocator_stage_step,
    initial=_allocator_initial,
    summary="orientated tyre-force allocation to four in-wheel motors (seed 000 eqs 23-32)",
    # use_isolation decides the subscriptions, made when the node starts
    read_only=frozenset({"vehicle", "period", "scenario", "use_isolation"}),
    aliases=("allocator",))

STAGES = (ALLOCATOR,)
