"""Fault-monitor node: :mod:`fault_monitor.monitor` (seed 001 residual threshold) on the graph.

Per period k: the lateral residual r = -e of the path measurement (and, when
``fault_estimate_threshold`` > 0, ||g_hat_k|| of the fault estimator) -> MonitorStatus
(NOMINAL / REAR_STEER_ACTIVE, latched) stamped t_k. The alarm is also an ERROR on
/diagnostics; a NaN/inf or stale residual never trips or clears it and is reported there.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from fault_monitor.stages import MONITOR

MonitorNode = stage_node_class(MONITOR, "MonitorNode")


def main(args=None) -> int:
    return run_stage(MonitorNode, MONITOR.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
