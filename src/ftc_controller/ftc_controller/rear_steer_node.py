"""Rear-steer controller node of seed 001: idle until the monitor trips, then active FTC.

Per period k: the monitor status, the GNSS pose and velocity (/sensors/odom), the gyro yaw
rate and the measured front and rear road-wheel angles -> RearSteerCommand stamped t_k. Until
the status says REAR_STEER_ACTIVE the rear angle is held at 0 (angle mode); at the alarm the
flatness-based reference (docs/equations.md 2.4, 2.5) starts bumplessly from the measured rear angle
and the backstepping law (2.6) drives the actuator torque U_r.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_controller.stages import REAR_STEER

RearSteerNode = stage_node_class(REAR_STEER, "RearSteerNode")


def main(args=None) -> int:
    return run_stage(RearSteerNode, REAR_STEER.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
