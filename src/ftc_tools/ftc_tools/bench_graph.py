"""Closed-loop speed of the node graph (``scripts/bench_sim`` prints it after the plant figures).

For the 20 s lane change (chen2019 case 1, the fault at 5 s) through the simulator, the
configuration's controllers, the command gate and the recorder, in lockstep, for ``nominal``,
``passive_ftc`` and ``combined_ftc``, in-process and multi-process (the controllers grouped in
one process, separate from the simulator and the recorder: ``scripts/ftc run``'s default):
the real-time factor of the stepping alone (first to last sample, as the simulator measures
it) and of the whole run including start-up, discovery, closing the bag and the metrics, the
first run of each (cold: first calls, caches) and the best of the others (warm).
"""
from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

from vehicle_sim.bench import FIGURES, Figure, main as bench_main
from vehicle_sim.scenario import load_scenario

from ftc_tools.bag_io import read_bag
from ftc_tools.configurations import configuration
from ftc_tools.launcher import run_graph
from ftc_tools.run_metrics import metrics_from_bag

SCENARIO = "chen2019_case1_lane_change"
CONFIGURATIONS = ("nominal", "passive_ftc", "combined_ftc")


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


def _one_run(config, scenario, in_process: bool, label: str) -> tuple[float, float]:
    """(stepping wall s, whole run + metrics wall s) of one lockstep run."""
    out = Path(tempfile.mkdtemp(prefix="ftc-bench-"))
    try:
        start = time.perf_counter()
        result = run_graph(scenario, config, out, label, in_process)
        if result.status != "complete":
            raise RuntimeError(f"benchmark run failed: {result.message}")
        metrics_from_bag(out / "bag", scenario, config.name, result.wall_time_s)
        whole = time.perf_counter() - start
        return _stepping_wall_s(out / "bag"), whole
    finally:
        shutil.rmtree(out, ignore_errors=True)


def closed_loop(duration_s: float = 20.0, repeat: int = 1) -> list[Figure]:
    """Lockstep closed loops (``duration_s`` is the scenario's own; ``repeat`` <= 3 runs each)."""
    scenario = load_scenario(SCENARIO)
    steps = round(scenario.duration_s / scenario.plant_dt_s)
    runs = max(1, min(repeat, 3))
    rows = []
    for name in CONFIGURATIONS:
        config = configuration(name)
        for label, in_process in (("in-process", True), ("multi-process", False)):
            results = [_one_run(config, scenario, in_process, f"bench {name} {label}")
                       for _ in range(runs)]
            what = f"{name} {label}"
            rows.append(Figure(f"{what}, stepping", scenario.duration_s,
                               min(r[0] for r in results), steps))
            rows.append(Figure(f"{what}, whole run + metrics, cold", scenario.duration_s,
                               results[0][1], steps))
            if runs > 1:
                rows.append(Figure(f"{what}, whole run + metrics, warm", scenario.duration_s,
                                   min(r[1] for r in results[1:]), steps))
    return rows


def main(argv=None) -> int:
    FIGURES.append(closed_loop)
    return bench_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
