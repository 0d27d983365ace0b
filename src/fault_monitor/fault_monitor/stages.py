"""The fault-monitor stages, declared once (:mod:`ftc_common.stage_spec`).

Pure (no rclpy): the nodes, the headless runner and offline reprocessing run :data:`MONITOR`
and :data:`LEARNED_MONITOR` (the learned detector, :mod:`fault_monitor.learned_monitor`).
Per period k: the lateral residual r = -e of the path measurement (docs/equations.md 2.2) and,
when ``fault_estimate_threshold`` > 0, ||g_hat_k|| of the fault estimator -> MonitorStatus
(NOMINAL / REAR_STEER_ACTIVE, latched) stamped t_k. The alarm is also an ERROR on
/diagnostics; a NaN/inf or stale residual never trips or clears it and is reported there.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

from fault_monitor.learned_monitor import SOURCE_TREE, LearnedMonitor, LearnedOutput
from fault_monitor.monitor import MonitorOutput, MonitorParams, ResidualMonitor
from fault_monitor.tree_model import TreeModel
from ftc_common import topics
from ftc_common.params import PERIOD, VEHICLE, param, param_specs
from ftc_common.stage_spec import In, Out, Report, StageSpec, stamp_seconds, time_fields
from ftc_common.vehicle import vehicle_params
from ftc_common.wheels import wheel_tuple


def monitor_from_params(p: dict) -> ResidualMonitor:
    """The pure monitor a parameter set describes (``fault_estimate_threshold`` 0 = off)."""
    threshold = p["fault_estimate_threshold"] or None
    return ResidualMonitor(MonitorParams(
        threshold_m=p["threshold_m"], debounce_samples=p["debounce_samples"],
        fault_estimate_threshold=threshold, fault_estimate_debounce=p["fault_estimate_debounce"],
        lane_width_m=p["lane_width_m"], vehicle_width_m=p["vehicle_width_m"], period=p["period"],
        arm_s=p["arm_s"]))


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
    return _status(stage, out, fields)


def _status(stage, out, fields: dict) -> dict:
    """The status output of a monitor stage (either kind): keeps ``out`` for the report and
    adds the alarm time (zero while none)."""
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


# --- the learned detector ------------------------------------------------------------------

#: the shipped model (trained by ``scripts/ftc train-detector``; docs/equations.md 3.6)
SHIPPED_MODEL = 'detector_tree.json'


def shipped_model_path() -> Path:
    """``share/fault_monitor/config/detector_tree.json`` (the source tree's before install)."""
    from ftc_common.node_config import config_path
    try:
        installed = config_path('fault_monitor', SHIPPED_MODEL)
    except Exception:   # noqa: BLE001 - not installed (or no ament index): the source tree
        installed = None
    if installed is not None and installed.is_file():
        return installed
    return Path(__file__).resolve().parents[1] / 'config' / SHIPPED_MODEL


@dataclass(frozen=True)
class LearnedMonitorParams:
    """The learned detector node's own parameters (besides vehicle and period)."""

    model_file: str = param('', 'detector model file (JSON, scripts/ftc train-detector); '
                            'empty: the shipped one, fault_monitor/config/detector_tree.json')
    arm_s: float = param(-1.0, '[s] frames before this time are not judged; < 0: the '
                         "model's own (its training campaign's)", -1.0, 600.0)
    actuator_model_dt: float = param(0.001, '[s] integration step of the healthy actuator model '
                                     'the residual features compare with (scripts/ftc run sets '
                                     "the simulator's plant step)", 1e-5, 0.01)


class LearnedMonitorStage:
    """The learned monitor of a parameter set, with its last output."""

    def __init__(self, p) -> None:
        path = Path(p['model_file']) if p['model_file'] else shipped_model_path()
        self.model_path = path
        vehicle = vehicle_params(p['vehicle'])
        self.monitor = LearnedMonitor(TreeModel.load(path), p['period'], vehicle,
                                      p['actuator_model_dt'],
                                      arm_s=None if p['arm_s'] < 0.0 else p['arm_s'])
        self.output: LearnedOutput | None = None


def learned_status_fields(out: LearnedOutput, threshold: float, lateral_offset: float) -> dict:
    """MonitorStatus fields of the learned detector's output (alarm_time apart)."""
    return {"mode": out.mode, "detector": 1,     # MonitorStatus.LEARNED
            "residual": -float(lateral_offset), "threshold": 0.0,
            "fault_probability": float(out.probability), "probability_threshold": float(threshold),
            "alarm": bool(out.alarm),
            "failed_actuator": '' if out.isolation is None else out.isolation.actuator,
            "fault_kind": '' if out.isolation is None else out.isolation.kind,
            "isolation_confidence": 0.0 if out.isolation is None else float(out.isolation.confidence)}


def _learned_stage_step(stage: LearnedMonitorStage, p, i) -> dict:
    path, odom, act = i["path"], i["odom"], i["actuators"]
    position = odom.pose.pose.position
    out = stage.monitor.step(
        stamp_seconds(path.header.stamp), path.lateral_offset, path.heading_error,
        i["fault"].g_hat, i["imu"].angular_velocity.z, path.longitudinal_speed, path.curvature,
        i["state"].output_error, (position.x, position.y), act.front_steer_angle,
        i["steer_cmd"].angle, wheel_tuple(act.applied_torque), wheel_tuple(i["torques"].torque))
    return _status(stage, out, learned_status_fields(out, stage.monitor.model.probability_threshold,
                                                     path.lateral_offset))


def _learned_report(stage: LearnedMonitorStage) -> Report:
    out = stage.output
    if out is None:
        return Report()
    values: tuple = (("alarm", out.alarm), ("fault_probability", round(out.probability, 4)))
    if not out.alarm:
        return Report(values=values)
    latched = "fault alarm latched; rear steering active"
    iso = out.isolation
    if iso is not None:
        latched += f"; isolated: {iso.actuator} {iso.kind} (confidence {iso.confidence:.2f})"
        values += (("failed_actuator", iso.actuator), ("fault_kind", iso.kind))
    return Report(event=f"fault alarm at t={out.alarm_time:.3f} s ({SOURCE_TREE}, "
                        f"P(faulty) {out.probability:.3f}); rear steering switched in",
                  event_values=(("alarm_time", f"{out.alarm_time:.3f}"), ("source", SOURCE_TREE)),
                  latched=latched, values=values)


LEARNED_MONITOR_PARAMS = {
    **param_specs(LearnedMonitorParams),
    "vehicle": VEHICLE,
    "period": PERIOD,
}

#: Per period k: the frame-feature inputs of period k (the sensed path projection, IMU yaw
#: rate, GNSS position, output error, g_hat, actuator state and the commands of period k)
#: -> MonitorStatus stamped t_k (P(faulty) of the newest 20 Hz frame, the latched alarm, the
#: isolation once decided).
LEARNED_MONITOR = StageSpec(
    name="learned_monitor", package="fault_monitor", config_file="learned_monitor.yaml",
    params=LEARNED_MONITOR_PARAMS,
    inputs=(In("path", topics.PATH_MEASUREMENT), In("imu", topics.IMU),
            In("odom", topics.SENSED_ODOM), In("state", topics.STATE_ESTIMATE),
            In("fault", topics.FAULT_ESTIMATE), In("actuators", topics.ACTUATOR_STATE),
            In("steer_cmd", topics.FRONT_STEER_CMD), In("torques", topics.WHEEL_TORQUE_CMD)),
    outputs=(Out("status", topics.MONITOR_STATUS, frame_id="map"),),
    build=LearnedMonitorStage, step=_learned_stage_step,
    initial=lambda p: {"status": {"detector": 1, "failed_actuator": "", "fault_kind": "",
                                  "isolation_confidence": 0.0}},
    report=_learned_report,
    read_only=frozenset({"vehicle", "period", "scenario", "model_file", "actuator_model_dt"}),
    summary="learned detector: online frame features, the trained decision tree "
            "(scripts/ftc train-detector), debounced latched alarm",
    aliases=("learned",))

STAGES = (MONITOR, LEARNED_MONITOR)
