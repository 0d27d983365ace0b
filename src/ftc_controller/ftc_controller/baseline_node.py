"""Baseline path-follower node: :class:`ftc_controller.baseline.BaselineController` on the graph.

Per lockstep period it takes the path measurement and the IMU sample of one stamp and
publishes the front-steer and wheel-torque commands with that same stamp (the simulator's key
for "this period's commands are in").
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_controller.stages import BASELINE

BaselineControllerNode = stage_node_class(BASELINE, "BaselineControllerNode")


def main(args=None) -> int:
    return run_stage(BaselineControllerNode, BASELINE.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
