"""Observer node: :mod:`ftc_observer.smo` (or the Luenberger baseline) on the lockstep graph.

Per period k it takes y_k = [yaw rate (IMU), heading error, lateral offset (path
measurement)], vx_k and rho_k, and the upper-layer command u_k-1 = [delta_f, DeltaMz] that
the SMC published for the previous period (zero at k = 0), and publishes the estimate x_hat_k
(sideslip estimated, not measured) stamped t_k.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_observer.stages import OBSERVER

ObserverNode = stage_node_class(OBSERVER, "ObserverNode")


def main(args=None) -> int:
    return run_stage(ObserverNode, OBSERVER.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
