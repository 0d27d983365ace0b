"""Torque-allocator node: :mod:`ftc_allocator.allocation` (seed 000 eqs 23-32) on the graph.

Per period k: DeltaMz_k of the upper-layer command, the measured front and rear road-wheel
angles, ax and ay (IMU), vx and the reference speed (path measurement), beta_hat_k and
||g1_hat_k|| (for the adaptive kf of eq 32'). Publishes one torque per named wheel, stamped t_k.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_allocator.stages import ALLOCATOR

AllocatorNode = stage_node_class(ALLOCATOR, "AllocatorNode")


def main(args=None) -> int:
    return run_stage(AllocatorNode, ALLOCATOR.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
