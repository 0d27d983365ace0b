"""One period of the fault-monitor stage, from input messages to output fields (pure, no rclpy).

Called by the node with rclpy messages, by the headless runner with stand-ins of the same
shape. The lateral residual is r = -e of the path measurement (EQUATIONS.md 2.2).
"""
from __future__ import annotations

import math

from fault_monitor.monitor import MonitorOutput, MonitorParams, ResidualMonitor


def monitor_from_params(p: dict) -> ResidualMonitor:
    """The pure monitor a parameter set describes (``fault_estimate_threshold`` 0 = off)."""
    threshold = p["fault_estimate_threshold"] or None
    return ResidualMonitor(MonitorParams(
        threshold_m=p["threshold_m"], debounce_samples=p["debounce_samples"],
        fault_estimate_threshold=threshold, fault_estimate_debounce=p["fault_estimate_debounce"],
        lane_width_m=p["lane_width_m"], vehicle_width_m=p["vehicle_width_m"], period=p["period"]))


def monitor_step(monitor: ResidualMonitor, t: float, path, fault=None) -> tuple[MonitorOutput, dict]:
    """(the monitor's output, MonitorStatus fields except alarm_time) for the sample at t [s]."""
    out = monitor.step(t, -path.lateral_offset, None if fault is None else fault.g_hat_norm)
    fields = {"mode": 1 if out.alarm else 0,    # MonitorStatus.REAR_STEER_ACTIVE / NOMINAL
              "residual": float(out.residual) if math.isfinite(out.residual) else 0.0,
              "threshold": float(out.threshold),
              "fault_estimate_residual": float(out.fault_estimate_residual or 0.0),
              "fault_estimate_threshold": float(out.fault_estimate_threshold or 0.0),
              "alarm": bool(out.alarm)}
    return out, fields
