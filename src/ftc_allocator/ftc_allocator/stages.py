"""One period of the allocator stage, from input messages to output fields (pure, no rclpy).

Called by the node with rclpy messages and by offline reprocessing with a bag's messages.
Wheel arrays are in ``ftc_common.wheels.WHEELS`` order; the node names them.
"""
from __future__ import annotations

from ftc_common.node_config import dataclass_from_params
from ftc_common.validation import finite
from ftc_common.vehicle import vehicle_params
from ftc_allocator.allocation import AllocatorParams, TorqueAllocator


def allocator_step(allocator, cmd, state, fault, path, imu, actuators) -> dict:
    """WheelTorques fields for period k (eqs 23-32 with the speed-keeping row)."""
    a = imu.linear_acceleration
    inputs = (cmd.yaw_moment, actuators.front_steer_angle, a.x, a.y, path.longitudinal_speed,
              path.reference_speed, state.sideslip, fault.g1_hat_norm, actuators.rear_steer_angle)
    finite(*inputs)
    r = allocator.step(*inputs)
    return {"torque": r.torque, "longitudinal_force": r.force, "vertical_load": r.vertical_load,
            "kf": float(r.kf), "yaw_moment_demand": float(r.yaw_moment_demand),
            "yaw_moment_achieved": float(r.yaw_moment_achieved),
            "total_force_demand": float(r.total_force_demand), "saturated": bool(r.saturated)}


def allocator_from_params(p: dict) -> TorqueAllocator:
    """The pure allocator a parameter set describes (also used by offline reprocessing)."""
    return TorqueAllocator(vehicle_params(p["vehicle"]), dataclass_from_params(AllocatorParams, p),
                           period=p["period"])
