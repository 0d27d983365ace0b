"""Fault-monitor node: :mod:`fault_monitor.monitor` (seed 001 residual threshold) on the graph.

Per period k: the lateral residual r = -e of the path measurement (and, when
``fault_estimate_threshold`` > 0, ||g_hat_k|| of the fault estimator) -> MonitorStatus
(NOMINAL / REAR_STEER_ACTIVE, latched) stamped t_k. The alarm is also an ERROR on
/diagnostics; a NaN/inf or stale residual never trips or clears it and is reported there.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
from ftc_msgs.msg import FaultEstimate, MonitorStatus, PathMeasurement

from ftc_common import topics
from ftc_common.ros_io import ParamSpec, seconds_from_time, time_from_seconds
from ftc_common.stage_node import StageNode, run_stage
from fault_monitor.stages import monitor_from_params, monitor_step

PARAMS = {
    "period": ParamSpec("control period [s]", 1e-4, 1.0),
    "threshold_m": ParamSpec("lateral residual threshold r_th [m]", 0.01, 10.0),
    "debounce_samples": ParamSpec("consecutive samples over r_th to trip", 1, 1000),
    "fault_estimate_threshold": ParamSpec("||g_hat|| threshold of the second residual; 0 = off", 0.0, 1e4),
    "fault_estimate_debounce": ParamSpec("consecutive samples over the ||g_hat|| threshold", 1, 1000),
    "lane_width_m": ParamSpec("lane width for the road-exit report [m]", 0.5, 20.0),
    "vehicle_width_m": ParamSpec("vehicle width [m]", 0.5, 5.0),
}


class MonitorNode(StageNode):
    package, config_file, params = "fault_monitor", "fault_monitor.yaml", PARAMS

    def __init__(self, **kwargs) -> None:
        super().__init__("fault_monitor", **kwargs)
        self.monitor = monitor_from_params(self.p)
        self.use_fault_estimate = self.p["fault_estimate_threshold"] > 0.0
        self.add_output(MonitorStatus, topics.MONITOR_STATUS)
        self.add_input("path", PathMeasurement, topics.PATH_MEASUREMENT)
        if self.use_fault_estimate:
            self.add_input("fault", FaultEstimate, topics.FAULT_ESTIMATE)
        self._last = MonitorStatus(threshold=float(self.p["threshold_m"]))
        self._alarm_reported = False

    def compute(self, stamp, current, previous) -> None:
        out, fields = monitor_step(self.monitor, seconds_from_time(stamp), current["path"],
                                   current["fault"] if self.use_fault_estimate else None)
        msg = MonitorStatus(**fields)
        if out.alarm_time is not None:
            msg.alarm_time = time_from_seconds(out.alarm_time)
        msg.header.stamp, msg.header.frame_id = stamp, "map"
        self._last = msg
        self.publish(topics.MONITOR_STATUS, msg)
        if out.problem:
            self._report_error(f"input not used: {out.problem}", stamp)
        if out.alarm and not self._alarm_reported:
            self._alarm_reported = True
            self._diagnose(DiagnosticStatus.ERROR,
                           f"fault alarm at t={out.alarm_time:.3f} s ({out.alarm_source}); "
                           "rear steering switched in", stamp,
                           (("alarm_time", f"{out.alarm_time:.3f}"), ("source", out.alarm_source)))

    def hold(self, stamp) -> None:
        self._last.header.stamp = stamp
        self.publish(topics.MONITOR_STATUS, self._last)

    def periodic_status(self):
        if self._alarm_reported:
            return DiagnosticStatus.ERROR, "fault alarm latched; rear steering active"
        return DiagnosticStatus.OK, "running, no alarm"

    def diagnostic_values(self):
        return (("alarm", self._alarm_reported),)


def main(args=None) -> int:
    return run_stage(MonitorNode, "fault_monitor", args)


if __name__ == "__main__":
    raise SystemExit(main())
