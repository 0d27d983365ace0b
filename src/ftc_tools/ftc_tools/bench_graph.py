"""Closed-loop speed of the node graph (``scripts/bench_sim`` prints it after the plant figures).

For the 20 s lane change through simulator + baseline controller + recorder, in lockstep:
the real-time factor of the stepping alone (first to last sample, as the simulator measures
it) and of the whole run including process start-up, discovery and closing the bag.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from vehicle_sim.bench import FIGURES, Figure, main as bench_main
from vehicle_sim.scenario import load_scenario

from ftc_tools.bag_io import read_bag
from ftc_tools.configurations import configuration
from ftc_tools.launcher import run_in_process, run_multiprocess, write_params

SCENARIO = "chen2019_case1_lane_change_nofault"


def _stepping_wall_s(bag: Path) -> float:
    """The simulator's own wall time from first to last sample (its final diagnostic)."""
    value = None
    for _, _, msg in read_bag(bag, {"/diagnostics"}):
        for status in msg.status:
            for kv in status.values:
                if kv.key == "stepping_wall_s" and float(kv.value) > 0.0:
                    value = float(kv.value)
    if value is None:
        raise RuntimeError(f"{bag}: no final simulator diagnostic with stepping_wall_s")
    return value


def closed_loop(duration_s: float = 20.0, repeat: int = 1) -> list[Figure]:
    """Lockstep closed loop, in-process and multi-process (``duration_s`` is the scenario's own)."""
    scenario = load_scenario(SCENARIO)
    config = configuration("nominal")
    steps = round(scenario.duration_s / scenario.plant_dt_s)
    rows = []
    for label, in_process in (("in-process", True), ("multi-process", False)):
        best_total, best_step = float("inf"), float("inf")
        for _ in range(max(1, min(repeat, 3))):
            out = Path(tempfile.mkdtemp(prefix="ftc-bench-"))
            try:
                params = write_params(out, scenario, config, out / "bag")
                if in_process:
                    result = run_in_process(config, params, scenario.duration_s, f"bench {label}")
                else:
                    result = run_multiprocess(config, params, out, scenario.duration_s, f"bench {label}")
                if result.status != "complete":
                    raise RuntimeError(f"benchmark run failed: {result.message}")
                best_total = min(best_total, result.wall_time_s)
                best_step = min(best_step, _stepping_wall_s(out / "bag"))
            finally:
                shutil.rmtree(out, ignore_errors=True)
        rows.append(Figure(f"closed loop {label}, stepping", scenario.duration_s, best_step, steps))
        rows.append(Figure(f"closed loop {label}, whole run", scenario.duration_s, best_total, steps))
    return rows


def main(argv=None) -> int:
    FIGURES.append(closed_loop)
    return bench_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
