"""Nominal front-steer node of seed 001 (docs/equations.md 2.7) with speed-keeping wheel torques.

Per period k: the GNSS pose and velocity (/sensors/odom), the gyro yaw rate and the path
measurement (its projection is the reference, Frenet form of front_nominal.py) -> the front
road-wheel angle command and load-proportional speed-keeping torques, stamped t_k. This is the
front controller of ``active_ftc`` (Haddad et al.'s "previously designed" one).
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_controller.stages import FRONT_NOMINAL

FrontNominalNode = stage_node_class(FRONT_NOMINAL, "FrontNominalNode")


def main(args=None) -> int:
    return run_stage(FrontNominalNode, FRONT_NOMINAL.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
