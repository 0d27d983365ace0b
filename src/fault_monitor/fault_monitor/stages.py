"""The fault-monitor stage, declared once (:mod:`ftc_common.stage_spec`).

Pure (no rclpy): the node, the headless runner and offline reprocessing run :data:`MONITOR`.
Per period k: the lateral residual r = -e of the path measurement (docs/equations.md 2.2) and,
when ``fault_estimate_threshold`` > 0, ||g_hat_k|| of the fault estimator -> MonitorStatus
(NOMINAL / REAR_STEER_ACTIVE, latched) stamped t_k. The alarm is also an ERROR on
/diagnostics; a NaN/inf or stale residual never trips or clears it and is reported there.
"""
from __future__ import annotations

import math

from fault_monitor.monitor import MonitorOutput, MonitorParams, ResidualMonitor
from ftc_common import topics
from ftc_common.params import param_specs
from ftc_common.stage_spec import In, Out, Report, StageSpec, stamp_seconds, time_fields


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


# --- the declaration -----------------------------------------------------------------------

MONITOR_PARAMS = {
    **param_specs(MonitorParams),
}


class MonitorStage:
    """The monitor with its last output (the alarm time and source the runners report)."""

    def __init__(self, p) -> None:
        self.monitor = monitor_from_params(p)
        self.output: MonitorOutput | None = None


def _monitor_stage_step(stage: MonitorStage, p, i) -> dict:
    out, fields = monitor_step(stage.monitor, stamp_seconds(i["path"].header.stamp), i["path"],
                               i.get("fault"))
    stage.output = out
    fields["alarm_time"] = time_fields(out.alarm_time if out.alarm_time is not None else 0.0)
    return {"status": fields}


def _monitor_report(stage: MonitorStage) -> Report:
    out = stage.output
    if out is None:
        return Report()
    event = latched = ""
    values: tuple = (("alarm", out.alarm),)
    if out.alarm:
        event = (f"fault alarm at t={out.alarm_time:.3f} s ({out.alarm_source}); "
                 "rear steering switched in")
        latched = "fault alarm latched; rear steering active"
    return Report(problem=out.problem, event=event,
                  event_values=(("alarm_time", f"{out.alarm_time:.3f}"), ("source", out.alarm_source))
                  if out.alarm else (), latched=latched, values=values)


MONITOR = StageSpec(
    name="fault_monitor", package="fault_monitor", config_file="fault_monitor.yaml",
    params=MONITOR_PARAMS,
    inputs=(In("path", topics.PATH_MEASUREMENT),
            In("fault", topics.FAULT_ESTIMATE, when=lambda p: p["fault_estimate_threshold"] > 0.0)),
    outputs=(Out("status", topics.MONITOR_STATUS, frame_id="map"),),
    build=MonitorStage, step=_monitor_stage_step,
    initial=lambda p: {"status": {"threshold": float(p["threshold_m"])}},
    report=_monitor_report,
    summary="residual-threshold monitor of seed 001 (lateral residual, optional norm of g_hat)",
    aliases=("monitor",))

STAGES = (MONITOR,)
