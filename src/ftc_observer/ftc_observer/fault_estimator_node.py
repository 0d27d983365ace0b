"""Fault-estimator node: :mod:`ftc_observer.fault_estimator` (eq 16) on the lockstep graph.

Per period k it takes the state estimate x_hat_k, the path curvature rho_k and the
upper-layer command u_k-1 of the previous period, and publishes g_hat_k stamped t_k.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_observer.stages import FAULT_ESTIMATOR

FaultEstimatorNode = stage_node_class(FAULT_ESTIMATOR, "FaultEstimatorNode")


def main(args=None) -> int:
    return run_stage(FaultEstimatorNode, FAULT_ESTIMATOR.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
