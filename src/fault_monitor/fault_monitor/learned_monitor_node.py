"""Learned fault-detector node: :mod:`fault_monitor.learned_monitor` on the graph.

Per period k: the frame features of the graph's own topics (sensed path projection, IMU, GNSS
odometry, state and fault estimates, actuator state, the controllers' commands of period k)
-> the trained tree's P(faulty) every 20 Hz frame -> MonitorStatus (NOMINAL /
REAR_STEER_ACTIVE, latched) stamped t_k. The model file is plain JSON
(``scripts/ftc train-detector``); the alarm is also an ERROR on /diagnostics.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from fault_monitor.stages import LEARNED_MONITOR

LearnedMonitorNode = stage_node_class(LEARNED_MONITOR, "LearnedMonitorNode")


def main(args=None) -> int:
    return run_stage(LearnedMonitorNode, LEARNED_MONITOR.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
