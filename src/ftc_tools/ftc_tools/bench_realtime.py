"""Real-time benchmark (``scripts/bench_realtime``): the graph on the wall clock at 100 Hz.

Runs the seed-000 lane change (passive_ftc, the fault at 5 s) stretched to ``--duration``
seconds (default 60), ``--runs`` times (default 3), in real time, the controllers grouped in
one process beside the simulator's and the recorder's (``scripts/ftc run --realtime``), each
run on a free ROS domain. For each run it prints the periods whose commands were missing at
the period's end (missed), the commands that came after it (late), and the latency of the
wheel-torque and front-steer commands from the publication of their sensor sample to their
arrival at the simulator (wall clock, every stage of the configuration in between): median,
p99 and max, each also as a ratio to issue 10's target (median <= 2 ms, p99 <= 4 ms, 0 missed).
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence

import yaml

SCENARIO = "chen2019_case1_lane_change"
TARGET_MEDIAN_MS, TARGET_P99_MS = 2.0, 4.0


def long_scenario(out: Path, duration_s: float) -> Path:
    """The lane change with a straight long enough for ``duration_s`` (a file in ``out``)."""
    from vehicle_sim.scenario import load_scenario

    base = load_scenario(SCENARIO)
    data = yaml.safe_load(Path(base.source).read_text())
    data["duration_s"] = duration_s
    data["path"]["params"]["after_m"] = float(data["path"]["params"]["after_m"]) + base.speed * duration_s
    data["timing"] = {"mode": "realtime", "realtime_rate": 1.0}
    # a run shorter than the fault's onset (5 s) drives without it
    data["faults"] = [f for f in data.get("faults") or [] if f["onset_s"] < duration_s]
    path = out / f"{SCENARIO}-{duration_s:g}s-realtime.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def one_run(scenario_file: Path, configuration: str, grouping: str, out: Path) -> dict:
    """One realtime run in ``out``; its metrics.json ``timing`` (raises if the run failed)."""
    from vehicle_sim.scenario import load_scenario

    from ftc_common.domains import hold_free_domain
    from ftc_tools.configurations import configuration as get_configuration
    from ftc_tools.launcher import run_graph
    from ftc_tools.run_metrics import RecordedRun, timing_metrics

    scenario = load_scenario(str(scenario_file))
    config = get_configuration(configuration)
    lock = hold_free_domain()
    try:
        os.environ["ROS_DOMAIN_ID"] = str(lock.domain)
        result = run_graph(scenario, config, out, f"bench realtime ({lock.domain})", grouping=grouping)
    finally:
        lock.release()
    if result.status != "complete":
        raise RuntimeError(f"the run {result.status}: {result.message}")
    return timing_metrics(RecordedRun(out / "bag").sim_status)


def _ratio(value: float, target: float) -> str:
    return f"{value / target:.2f}x target"


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/bench_realtime",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3, help="realtime runs (default 3)")
    parser.add_argument("--duration", type=float, default=60.0, help="sim = wall s per run (default 60)")
    parser.add_argument("--config", default="passive_ftc", help="controller configuration (default passive_ftc)")
    parser.add_argument("--processes", choices=("grouped", "per-node"), default="grouped",
                        help="node processes (default grouped: the controllers in one)")
    args = parser.parse_args(argv)
    if args.runs < 1 or not 1.0 <= args.duration <= 600.0:
        parser.error("--runs must be >= 1 and --duration in [1, 600] s")
    tmp = Path(tempfile.mkdtemp(prefix="ftc-bench-realtime-"))
    print(f"realtime benchmark: {SCENARIO} stretched to {args.duration:g} s, {args.config}, "
          f"{args.processes} processes, {args.runs} runs at 100 Hz", flush=True)
    worst_missed, ok = 0, True
    try:
        scenario_file = long_scenario(tmp, args.duration)
        for i in range(args.runs):
            try:
                timing = one_run(scenario_file, args.config, args.processes, tmp / f"run-{i}")
            except RuntimeError as err:
                print(f"  run {i + 1}: {err}")
                ok = False
                continue
            missed = timing.get("missed_periods", 0)
            worst_missed = max(worst_missed, missed)
            print(f"  run {i + 1}: {missed} missed periods (target 0), "
                  f"{timing.get('late_commands', 0)} late commands")
            for name in ("wheel_torques", "front_steer"):
                lat = timing.get("latency_ms", {}).get(name)
                if lat is None:
                    continue
                print(f"    sensor -> {name:<13} median {lat['median']:5.2f} ms "
                      f"({_ratio(lat['median'], TARGET_MEDIAN_MS)}), p99 {lat['p99']:5.2f} ms "
                      f"({_ratio(lat['p99'], TARGET_P99_MS)}), max {lat['max']:6.2f} ms, "
                      f"{lat['count']} commands")
    except KeyboardInterrupt:
        print("bench_realtime: interrupted", file=sys.stderr)
        return 130
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
