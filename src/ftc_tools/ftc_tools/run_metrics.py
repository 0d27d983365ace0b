"""A run's metrics from its bag: ground truth in, ``ftc_tools.metrics`` out.

Reading the bag (not the nodes' memory) keeps ``metrics.json`` honest: it is computed from
what was recorded, and ``scripts/ftc metrics`` recomputes it for any recorded run.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ftc_common import topics
from ftc_tools.bag_io import read_bag
from ftc_tools.metrics import RunInfo, RunSeries, compute_run_metrics


def series_from_bag(bag: str | Path) -> tuple[RunSeries, float | None]:
    """Ground-truth time series of a recorded run, and the earliest fault onset (None if none)."""
    path_rows, odom_rows, onsets = [], {}, []
    wanted = {topics.GROUND_TRUTH_PATH_MEASUREMENT, topics.GROUND_TRUTH_ODOM, topics.FAULT_EVENTS}
    for topic, _, msg in read_bag(bag, wanted):
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if topic == topics.GROUND_TRUTH_PATH_MEASUREMENT:
            path_rows.append((stamp, msg.lateral_offset, msg.heading_error, msg.curvature,
                              msg.longitudinal_speed))
        elif topic == topics.GROUND_TRUTH_ODOM:
            tw = msg.twist.twist
            odom_rows[stamp] = (math.atan2(tw.linear.y, tw.linear.x), tw.angular.z)
        else:
            onsets.append(msg.onset.sec + msg.onset.nanosec * 1e-9)
    path_rows.sort()
    t = np.array([r[0] for r in path_rows])
    odom = np.array([odom_rows.get(r[0], (math.nan, math.nan)) for r in path_rows]).reshape(-1, 2)
    rho = np.array([r[3] for r in path_rows])
    vx = np.array([r[4] for r in path_rows])
    series = RunSeries(t=t, lateral_offset=np.array([r[1] for r in path_rows]),
                       heading_error=np.array([r[2] for r in path_rows]),
                       sideslip=odom[:, 0], yaw_rate=odom[:, 1], reference_yaw_rate=vx * rho)
    return series, (min(onsets) if onsets else None)


def metrics_from_bag(bag: str | Path, scenario, configuration: str, wall_time_s: float | None) -> dict:
    """metrics.json content for a run of ``scenario`` recorded in ``bag``."""
    series, onset = series_from_bag(bag)
    vehicle_width = _vehicle_width(scenario)
    info = RunInfo(scenario=scenario.name, configuration=configuration, seed=scenario.seed,
                   lane_width_m=scenario.lane_width_m, vehicle_width_m=vehicle_width,
                   fault_onset_s=onset, wall_time_s=wall_time_s)
    metrics = compute_run_metrics(series, info)
    metrics["scenario_file"] = str(scenario.source)
    return metrics


def _vehicle_width(scenario) -> float:
    from ftc_common.vehicle import load_vehicle_params
    return float(load_vehicle_params(scenario.vehicle, scenario.vehicle_overrides).width)
