"""Upper-layer SMC node: :mod:`ftc_controller.smc` (seed 000 eqs 17-22) on the lockstep graph.

Per period k: x_c = [beta_hat_k (observer), yaw rate (IMU), heading error, lateral offset
(path measurement)], vx_k, rho_k and g_hat_k (fault estimator; zeros when
``use_fault_estimate`` is false, the paper's "without FTC"). Publishes the upper-layer command
[delta_f, DeltaMz] for the allocator and the front-steer command for the steering servo, both
stamped t_k.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_controller.stages import SMC

SmcNode = stage_node_class(SMC, "SmcNode")


def main(args=None) -> int:
    return run_stage(SmcNode, SMC.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
