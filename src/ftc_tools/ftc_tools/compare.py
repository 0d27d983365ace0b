"""``scripts/ftc compare``: a matrix of scenarios x configurations on one plant, one table.

Each cell is a full run through the node graph (in process by default: lockstep makes it
identical to the multi-process run, and faster), recorded to ``OUT/<scenario>/<config>/``, and
its metrics go into ``OUT/comparison.md`` and ``OUT/comparison.csv``.
"""
from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

#: columns of the table: metric key -> (header, format)
COLUMNS = {
    "max_abs_lateral_offset_m": ("max abs e [m]", "{:.3f}"),
    "rms_lateral_offset_m": ("rms e [m]", "{:.3f}"),
    "max_abs_heading_error_deg": ("max abs psi [deg]", "{:.2f}"),
    "max_abs_sideslip_deg": ("max abs beta [deg]", "{:.2f}"),
    "left_lane": ("left lane", "{}"),
    "left_lane_time_s": ("left lane at [s]", "{:.2f}"),
    "sideslip_estimate_rms_error_deg": ("beta est. rms err [deg]", "{:.3f}"),
    "fault_estimate_correlation": ("g_hat corr", "{:.3f}"),
    "first_alarm_time_s": ("alarm [s]", "{:.2f}"),
    "detection_delay_s": ("detection delay [s]", "{:.2f}"),
    "false_alarm": ("false alarm", "{}"),
    "max_abs_rear_steer_deg": ("max abs d_r [deg]", "{:.2f}"),
    "max_abs_front_steer_deg": ("max abs d_f [deg]", "{:.2f}"),
    "max_abs_yaw_moment_nm": ("max abs Mz [N m]", "{:.0f}"),
    "max_abs_wheel_torque_nm": ("max abs T [N m]", "{:.0f}"),
    "real_time_factor": ("x real time", "{:.1f}"),
}


def _cell(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return fmt.format(value)


def run_matrix(scenarios: list[str], configurations: list[str], out: Path,
               in_process: bool = True) -> list[dict]:
    """Run every (scenario, configuration); return the metrics rows (also written as they come)."""
    from vehicle_sim.scenario import load_scenario

    from ftc_tools.configurations import configuration
    from ftc_tools.launcher import run_graph
    from ftc_tools.run_metrics import metrics_from_bag

    loaded = [load_scenario(name) for name in scenarios]      # refuse bad names before running
    configs = [configuration(name) for name in configurations]
    rows = []
    total = len(loaded) * len(configs)
    start = time.monotonic()
    for scenario in loaded:
        for config in configs:
            run_dir = out / scenario.name / config.name
            if (run_dir / "bag").exists():
                raise ValueError(f"{run_dir / 'bag'} exists already; choose another --out")
            run_dir.mkdir(parents=True, exist_ok=True)
            label = f"[{len(rows) + 1}/{total}] {scenario.name} {config.name}"
            result = run_graph(scenario, config, run_dir, label, in_process)
            if result.status != "complete":
                raise RuntimeError(f"{label}: {result.status}: {result.message}")
            metrics = metrics_from_bag(run_dir / "bag", scenario, config.name, result.wall_time_s)
            (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
            rows.append(metrics)
    print(f"compare: {total} runs in {time.monotonic() - start:.0f} s", file=sys.stderr)
    return rows


def write_tables(rows: list[dict], out: Path) -> tuple[Path, Path]:
    """``comparison.md`` (one table per scenario) and ``comparison.csv`` (one row per run)."""
    md, csv_path = out / "comparison.md", out / "comparison.csv"
    keys = ["scenario", "configuration", *COLUMNS]
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    lines = ["# Fault-tolerance strategies on one plant", "",
             "Each row is a run through the node graph; metrics are computed from its bag "
             "(ground truth). `-`: not applicable to the configuration.", ""]
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        lines += [f"## {scenario}", "",
                  "| configuration | " + " | ".join(h for h, _ in COLUMNS.values()) + " |",
                  "| --- | " + " | ".join("---" for _ in COLUMNS) + " |"]
        for r in (r for r in rows if r["scenario"] == scenario):
            cells = [_cell(r.get(k), fmt) for k, (_, fmt) in COLUMNS.items()]
            lines.append(f"| {r['configuration']} | " + " | ".join(cells) + " |")
        lines.append("")
    md.write_text("\n".join(lines))
    return md, csv_path
