"""``scripts/ftc``: the project's command line.

    scripts/ftc run SCENARIO [--config CONFIG] [--out DIR] [--in-process | --processes P]
                    [--realtime [--rate R] | --lockstep] [--no-sim] [--domain N]
    scripts/ftc scenarios
    scripts/ftc compare [--scenarios S ...] [--configs C ...] [--out DIR]
    scripts/ftc metrics BAG_OR_RUN_DIR
    scripts/ftc replay BAG [--rate R] [--loop] [--topics T ...] [--exclude T ...] ...
    scripts/ftc plot RUN_DIR [RUN_DIR ...] [--out DIR]
    scripts/ftc reprocess BAG --stage STAGE [--params FILE] [--out BAG2]
    scripts/ftc campaign [--runs N] [--workers K] [--seed S] [--campaign FILE|NAME] [--out DIR]
    scripts/ftc report CAMPAIGN_DIR [--out DIR]
    scripts/ftc train-detector CAMPAIGN_DIR --out FILE [--seed S]
    scripts/ftc check-interface [--duration S] [--config C] [--period T] [--domain N]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scripts/ftc",
        description="Fault-tolerant path following for 4WS4WD electric vehicles on ROS 2 Jazzy.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser(
        "run", help="run a closed-loop scenario through the node graph, record a bag, print metrics",
        description="Run SCENARIO through the node graph (simulator, the configuration's "
                    "controller nodes and the command gate, recorder): by default the controllers "
                    "and the gate in one process, the simulator and the recorder in theirs "
                    "(--processes per-node: one process per node; --in-process: all in this one), "
                    "in lockstep unless --realtime, and write DIR/bag (rosbag2 MCAP), "
                    "DIR/metrics.json and DIR/logs/.")
    run.add_argument("scenario", help="a shipped scenario name (see: scripts/ftc scenarios) or a YAML path")
    run.add_argument("--config", help="controller configuration (default: the scenario's own; "
                                      "see scripts/ftc scenarios)")
    run.add_argument("--out", type=Path, help="output directory (default: runs/<scenario>-<timestamp>/)")
    run.add_argument("--in-process", action="store_true", help="run every node in this one process")
    from ftc_tools.launcher import GROUPINGS
    run.add_argument("--processes", choices=GROUPINGS, default="grouped",
                     help="without --in-process: 'grouped' (default) runs the controller nodes and "
                          "the command gate in one process (each still a node of its own), the "
                          "simulator and the recorder in theirs; 'per-node' gives every node its "
                          "own process")
    timing = run.add_mutually_exclusive_group()
    timing.add_argument("--realtime", action="store_true",
                        help="step on the wall clock (the scenario's timing.mode otherwise): "
                             "missed and late commands are counted and go into metrics.json")
    timing.add_argument("--lockstep", action="store_true",
                        help="step when the period's commands are in, as fast as the graph "
                             "answers (the default unless the scenario says realtime)")
    run.add_argument("--no-sim", action="store_true",
                     help="start only the controller graph (the configuration's controllers, the "
                          "command gate, the recorder; parameters from the scenario) for a vehicle, "
                          "another simulator or a replayed bag on --domain N: it reads the vehicle's "
                          "topics and publishes /vehicle/cmd/*; ends on the vehicle's "
                          "/vehicle_sim/done or Ctrl-C; no metrics (no ground truth)")
    run.add_argument("--execution", choices=("lockstep", "timed"),
                     help="how the stages run: 'lockstep' (each period once every input of its "
                          "stamp is in) or 'timed' (each stage on its own period with the newest "
                          "input of each kind, stamps of the inputs used recorded). Default: "
                          "lockstep for lockstep runs, timed for --realtime and --no-sim")
    run.add_argument("--rate", type=float, metavar="R",
                     help="realtime: sim seconds per wall second, 0.01-100 (default: the "
                          "scenario's timing.realtime_rate, 1.0); implies --realtime")
    run.add_argument("--domain", type=int, metavar="N",
                     help="ROS domain id of the run's graph, 0-101 (to let a viewer, a replay or "
                          "a vehicle's graph join it). Default: ROS_DOMAIN_ID when set in the "
                          "environment (honoured as if given here), else a domain no participant "
                          "on this machine uses and no other run holds, which is printed; so runs "
                          "started side by side never talk to each other")

    sub.add_parser("scenarios", help="list the shipped scenarios and the controller configurations")

    compare = sub.add_parser(
        "compare", help="run scenarios x configurations and write one comparison table",
        description="Run every scenario with every configuration through the node graph and "
                    "write OUT/comparison.md and OUT/comparison.csv (plus each run's bag and "
                    "metrics under OUT/<scenario>/<configuration>/).")
    compare.add_argument("--scenarios", nargs="+", metavar="S", help="default: every shipped scenario")
    compare.add_argument("--configs", nargs="+", metavar="C",
                         default=["nominal", "no_ftc", "passive_ftc", "active_ftc", "combined_ftc",
                                  "learned_ftc"],
                         help="default: nominal no_ftc passive_ftc active_ftc combined_ftc learned_ftc")
    compare.add_argument("--out", type=Path, help="default: runs/compare-<timestamp>/")
    compare.add_argument("--multi-process", action="store_true",
                         help="the graph in separate processes, as scripts/ftc run (slower; same "
                              "results in lockstep)")
    compare.add_argument("--domain", type=int, metavar="N",
                         help="ROS domain of the runs (default: ROS_DOMAIN_ID, else a free one, "
                              "held for the comparison, as scripts/ftc run does)")

    replay = sub.add_parser(
        "replay", help="republish a recorded bag into the live graph (as ros2 bag play)",
        description="Republish BAG's messages with their recorded timing (scaled by --rate) and "
                    "each topic's recorded QoS. Ctrl-C stops.")
    replay.add_argument("bag", help="a rosbag2 bag directory (DIR/bag of a run, or any MCAP bag)")
    replay.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    replay.add_argument("--loop", action="store_true", help="play again from the start at the end")
    replay.add_argument("--topics", nargs="+", default=[], metavar="T", help="replay only these topics")
    replay.add_argument("--exclude", nargs="+", default=[], metavar="T", help="do not replay these topics")
    replay.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                        help="skip the first S seconds of the bag")
    replay.add_argument("--clock", action="store_true",
                        help="publish /clock from the bag's time (100 Hz; the recorded /clock is not replayed)")
    replay.add_argument("--start-paused", action="store_true", help="wait for Enter before playing")
    replay.add_argument("--wait-for", metavar="TOPIC", default=None,
                        help="lockstep with the graph: before the messages of a later header stamp, "
                             "wait until TOPIC (e.g. /vehicle/cmd/wheel_torques) carries one stamped "
                             "with the earlier one, instead of pacing by --rate (not with --loop)")
    replay.add_argument("--wait-timeout", type=float, default=10.0, metavar="S",
                        help="with --wait-for: wall seconds a stamp waits before going on (default 10)")

    from ftc_tools.reprocess import STAGES as REPROCESS_STAGES
    reprocess = sub.add_parser(
        "reprocess", help="re-run one stage's algorithm over a recorded bag and compare",
        description="Feed the recorded inputs of STAGE to its pure algorithm (the code its node "
                    "runs), with the run's parameters (and --params on top), and print the largest "
                    "difference per output field between recomputed and recorded outputs. A timed "
                    "run's stages are fed the messages they used (/ftc/stage_inputs).")
    reprocess.add_argument("bag", type=Path, help="a run directory (with bag/) or a bag directory")
    reprocess.add_argument("--stage", required=True,
                           choices=list(REPROCESS_STAGES),
                           help="tracker: the path tracker (every configuration); controller: the "
                                "SMC; monitor: the fault monitor of active_ftc and combined_ftc")
    reprocess.add_argument("--params", type=Path, metavar="FILE",
                           help="parameter YAML (ros__parameters of the node, or a flat mapping)")
    reprocess.add_argument("--out", type=Path, metavar="BAG2",
                           help="write a copy of the bag with the recomputed outputs")

    metrics = sub.add_parser("metrics", help="recompute metrics.json of a recorded run from its bag")
    metrics.add_argument("path", type=Path, help="a run directory (with bag/) or a bag directory")

    plot = sub.add_parser(
        "plot", help="plot recorded runs (path, errors, yaw rate, sideslip, fault estimate, actuators)",
        description="Write PNG figures of one or more recorded runs, overlaid (Chen et al. 2019 "
                    "Figs 4-11 style: path, lateral offset, heading error, yaw rate, sideslip, "
                    "fault estimate, front steering, yaw moment, wheel torques, summary.png).")
    plot.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR",
                      help="run directories written by scripts/ftc run (with bag/)")
    plot.add_argument("--out", type=Path, metavar="DIR",
                      help="output directory (default: FIRST_RUN_DIR/plots/)")
    campaign = sub.add_parser(
        "campaign", help="many headless runs with random faults; score three fault detectors",
        description="Draw N runs from the campaign file (base scenarios, sensor noise, fault kinds "
                    "with magnitude ranges, onsets, fault-free share), run each headlessly (the "
                    "node graph's own stage functions, no ROS) over K worker processes, and score "
                    "the residual monitor, the ||g_hat|| threshold and a decision tree (trained on "
                    "the 'train' runs) on the held-out runs with seed 002's frame metrics. Writes "
                    "OUT/runs.csv, series.npz, summary.json, summary.md, tree.txt, campaign.yaml. "
                    "Ctrl-C scores and writes the runs finished so far.")
    campaign.add_argument("--runs", type=int, default=100, metavar="N", help="number of runs (default 100)")
    campaign.add_argument("--workers", type=int, metavar="K",
                          help="worker processes (default: one per core)")
    campaign.add_argument("--seed", type=int, default=0, metavar="S",
                          help="campaign seed: the same seed draws the same runs (default 0)")
    campaign.add_argument("--campaign", metavar="FILE|NAME",
                          help="campaign file, or a shipped campaign's name: 'campaign' (the "
                               "default: passive_ftc, fault detection) or 'envelope' (all five "
                               "configurations over speed 10-30 m/s, mu 0.3-1.2, plant-only mass "
                               "and yaw inertia +-25 %%, faults on every target)")
    campaign.add_argument("--duration", type=float, metavar="S",
                          help="cut every run at S seconds (default: each scenario's duration)")
    campaign.add_argument("--out", type=Path, metavar="DIR", help="default: runs/campaign-<timestamp>/")
    campaign.add_argument("--backend", choices=("local", "dask"), default="local",
                          help="where the runs go: 'local' worker processes (default) or a Dask "
                               "cluster (installed on first use; see README)")
    campaign.add_argument("--address", metavar="ADDR",
                          help="--backend dask: the scheduler of an existing cluster, e.g. "
                               "tcp://host:8786 (default: a local cluster of --workers processes)")

    from ftc_tools.check_interface_node import DESCRIPTION, add_arguments
    add_arguments(sub.add_parser("check-interface", description=DESCRIPTION,
                                 help="check a live vehicle's topics against what the controllers read"))
    report = sub.add_parser(
        "report", help="tables and PNG plots of a campaign directory",
        description="Re-score a campaign directory's recorded series and write OUT/report.md (the "
                    "summary table, detection rate by fault kind, threshold sweeps) and PNG plots: "
                    "detection-delay distribution per detector, detection rate by fault kind, "
                    "threshold sweep (detection vs false alarms); for a campaign that draws its "
                    "configuration or operating point (--campaign envelope) also the path-following "
                    "table per configuration, feasible and infeasible draws apart, and envelope.png "
                    "(max |e| against speed and friction).")
    report.add_argument("campaign_dir", type=Path, metavar="CAMPAIGN_DIR",
                        help="a directory written by scripts/ftc campaign")
    report.add_argument("--out", type=Path, metavar="DIR", help="default: CAMPAIGN_DIR/report/")
    train = sub.add_parser(
        "train-detector", help="the learned detector's model file from a campaign directory",
        description="Train the decision tree that scripts/ftc report scores (the campaign's 'train' "
                    "runs, its tree parameters, the probability threshold calibrated on their healthy "
                    "frames, its debounce and arming time), with it the isolation tree that names "
                    "the failed actuator and the fault kind, and write both as plain JSON, the model "
                    "file of the learned_monitor node (configuration learned_ftc; its model_file "
                    "parameter). Deterministic: the same directory and seed give the same file.")
    train.add_argument("campaign_dir", type=Path, metavar="CAMPAIGN_DIR",
                       help="a directory written by scripts/ftc campaign")
    train.add_argument("--out", type=Path, metavar="FILE", required=True,
                       help="model file to write (JSON), e.g. src/fault_monitor/config/detector_tree.json")
    train.add_argument("--seed", type=int, metavar="S",
                       help="the tree's random_state (default: the campaign's seed)")
    return parser


def _root() -> Path:
    return Path(__file__).resolve().parents[3]


def out_problem(out: Path | None, new: bool = False, label: str | None = None) -> str | None:
    """Why ``out`` cannot be the output directory (one sentence), or None: it, or the first
    of its parents that exists, is a file (mkdir would raise FileExistsError or
    NotADirectoryError), or, with ``new`` (a bag to be written), it exists already.
    ``label`` names it in the sentence (default: ``--out OUT``)."""
    if out is None:
        return None
    label = label or f"--out {out}"
    if new and (out.exists() or out.is_symlink()):
        return f"{label} already exists; choose another --out"
    for existing in (out, *out.parents):
        if existing.is_dir():
            return None
        if existing.exists() or existing.is_symlink():
            kind = "a file, not a directory" if existing.is_file() else "not a directory"
            if existing == out:
                return f"{label} is {kind}; choose another --out"
            return f"{label} cannot be made: {existing} is {kind}; choose another --out"
    return None


def _with_timing(scenario, args):
    """The scenario with the timing the command line asks for (--realtime, --rate, --lockstep)."""
    from dataclasses import replace

    if args.lockstep:
        return replace(scenario, mode="lockstep")
    if args.realtime or args.rate is not None:
        return replace(scenario, mode="realtime",
                       realtime_rate=scenario.realtime_rate if args.rate is None else args.rate)
    return scenario


def cmd_run(args) -> int:
    from vehicle_sim.scenario import ScenarioError, load_scenario

    from ftc_tools.configurations import PLANNED, check_node_params, configuration
    from ftc_tools.launcher import local_delivery_for, run_in_process, run_multiprocess, write_params
    from ftc_tools.run_metrics import metrics_from_bag

    if args.rate is not None and not 0.01 <= args.rate <= 100.0:
        print(f"scripts/ftc run: --rate {args.rate:g} is not allowed; allowed: 0.01-100 sim "
              "seconds per wall second", file=sys.stderr)
        return 2
    if args.rate is not None and args.lockstep:
        print("scripts/ftc run: --rate is for realtime runs; drop --lockstep or --rate", file=sys.stderr)
        return 2
    if args.no_sim and (args.realtime or args.lockstep or args.rate is not None or args.in_process):
        print("scripts/ftc run: --no-sim runs no simulator, so --realtime, --lockstep, --rate and "
              "--in-process do not apply (the vehicle sets the pace)", file=sys.stderr)
        return 2
    if args.no_sim and args.domain is None and not os.environ.get("ROS_DOMAIN_ID", "").strip():
        print("scripts/ftc run: --no-sim joins a vehicle's ROS graph: say which with --domain N "
              "(or ROS_DOMAIN_ID)", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
        check_node_params(dict(scenario.controller_params or {}), str(scenario.source))
    except (ScenarioError, ValueError) as err:
        print(f"scripts/ftc run: {err}", file=sys.stderr)
        return 2
    name = args.config or scenario.controller_config
    if args.config is None and name in PLANNED:
        print(f"note: the scenario asks for configuration {name!r}, which is not implemented yet "
              f"({PLANNED[name]}); running 'nominal'. Pass --config to choose.", file=sys.stderr)
        name = "nominal"
    try:
        config = configuration(name)
    except ValueError as err:
        print(f"scripts/ftc run: {err}", file=sys.stderr)
        return 2
    domain = _run_domain(args)
    if isinstance(domain, str):
        print(f"scripts/ftc run: {domain}", file=sys.stderr)
        return 2
    domain_id, domain_lock, how = domain
    out = args.out or _root() / "runs" / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if (out / "bag").exists():
        print(f"scripts/ftc run: {out / 'bag'} already exists; choose another --out", file=sys.stderr)
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        print(f"scripts/ftc run: cannot make the output directory {out}: {err.strerror}", file=sys.stderr)
        return 2
    scenario = _with_timing(scenario, args)
    execution = args.execution or ("timed" if args.no_sim or scenario.mode == "realtime" else "lockstep")
    params = write_params(out, scenario, config, out / "bag", execution=execution)
    where = ", in-process" if args.in_process else f", {args.processes} processes"
    when = f", realtime x{scenario.realtime_rate:g}" if scenario.mode == "realtime" else ""
    when += ", timed stages" if execution == "timed" else ""
    label = f"{scenario.name} [{config.name}{where}{when}]"
    # every node process (and this one's rclpy, in-process) joins this domain
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    print(f"ROS domain {domain_id} ({how})", file=sys.stderr)
    if args.no_sim:
        return _run_no_sim(config, params, out, label, args)
    print(f"running {label}: {scenario.duration_s:g} s of sim time -> {out}", file=sys.stderr)
    try:
        local = local_delivery_for(scenario)
        if args.in_process:
            result = run_in_process(config, params, scenario.duration_s, label,
                                    local_delivery=local)
        else:
            result = run_multiprocess(config, params, out, scenario.duration_s, label,
                                      run_id=f"{out.name}-{os.getpid()}", grouping=args.processes,
                                      local_delivery=local)
    finally:
        if domain_lock is not None:
            domain_lock.release()      # the graph's participants are gone
    if result.status == "failed":
        print(f"scripts/ftc run: the run failed: {result.message}", file=sys.stderr)
        metrics = {"scenario": scenario.name, "configuration": config.name,
                   "scenario_file": str(scenario.source)}
        try:      # the partial bag, as far as it goes
            metrics.update(metrics_from_bag(out / "bag", scenario, config.name, result.wall_time_s))
        except Exception as err:      # noqa: BLE001 - no bag, an empty one, ...: keep the reason
            metrics["metrics_error"] = f"{type(err).__name__}: {err}"
        metrics.update(status="failed", reason=result.message)
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        print(f"metrics: {out / 'metrics.json'} (status failed)", file=sys.stderr)
        return 1
    metrics = metrics_from_bag(out / "bag", scenario, config.name, result.wall_time_s)
    metrics["status"] = result.status
    if result.status == "interrupted":
        metrics["interrupted"] = True
        print(f"scripts/ftc run: {result.message}", file=sys.stderr)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    from ftc_tools.metrics import format_summary
    print(format_summary(metrics))
    print(f"bag: {out / 'bag'}\nmetrics: {out / 'metrics.json'}")
    return 130 if result.status == "interrupted" else 0


def _run_no_sim(config, params, out: Path, label: str, args) -> int:
    """``scripts/ftc run --no-sim``: the controller graph alone, until the vehicle's end or Ctrl-C."""
    from vehicle_sim.sim_io import COMMAND_TOPICS, SENSOR_TOPICS

    from ftc_tools.launcher import run_multiprocess

    from ftc_common.topics import REFERENCE_PATH

    print(f"controller graph {label} without a simulator -> {out}; it reads "
          f"{', '.join(SENSOR_TOPICS)}, {REFERENCE_PATH} (once) and /clock, and publishes "
          f"{', '.join(COMMAND_TOPICS)}; "
          "Ctrl-C stops it", file=sys.stderr)
    result = run_multiprocess(config, params, out, math.inf, f"{label} (no simulator)",
                              run_id=f"{out.name}-{os.getpid()}", grouping=args.processes,
                              simulator=False, local_delivery=False)
    if result.status == "failed":
        print(f"scripts/ftc run: the controller graph failed: {result.message}", file=sys.stderr)
        return 1
    if result.status == "interrupted":
        print(f"scripts/ftc run: {result.message}", file=sys.stderr)
    print(f"bag: {out / 'bag'} (no metrics: without a simulator there is no ground truth)")
    return 130 if result.status == "interrupted" else 0


def _run_domain(args):
    """The run's ROS domain: (id, held DomainLock or None, how it was chosen), or why not (a
    sentence). --domain, else ROS_DOMAIN_ID, else a free one held by a lock file until the
    run ends, so two runs choosing at the same moment cannot both take it."""
    from ftc_common.domains import DomainLock, domain_problem, hold_free_domain

    if args.domain is not None or os.environ.get("ROS_DOMAIN_ID", "").strip():
        if args.domain is not None:
            domain, how = args.domain, "--domain"
        else:
            text = os.environ["ROS_DOMAIN_ID"].strip()
            try:
                domain = int(text)
            except ValueError:
                return f"ROS_DOMAIN_ID={text!r} is not a domain id; unset it or pass --domain N (0-101)"
            how = "from ROS_DOMAIN_ID"
        problem = domain_problem(domain)
        if problem:
            return f"{problem}; choose another with --domain"
        lock = DomainLock(domain)     # shared with any run already there; keeps free choices off it
        return domain, (lock if lock.acquire() else None), how
    try:
        lock = hold_free_domain()
    except RuntimeError as err:
        return str(err)
    return lock.domain, lock, "free; --domain to choose"


def cmd_scenarios(args) -> int:
    from vehicle_sim.scenario import list_scenarios, load_scenario

    from ftc_tools.configurations import CONFIGURATIONS, PLANNED

    print("scenarios (scripts/ftc run NAME):")
    for name in list_scenarios():
        sc = load_scenario(name)
        print(f"  {name:<38} {sc.duration_s:5.1f} s  config {sc.controller_config:<13} {sc.description.splitlines()[0] if sc.description else ''}")
    print("configurations (--config):")
    for name, cfg in CONFIGURATIONS.items():
        print(f"  {name:<13} {cfg.description}")
    for name, where in PLANNED.items():
        print(f"  {name:<13} not implemented yet: {where}")
    return 0


def cmd_compare(args) -> int:
    from vehicle_sim.scenario import ScenarioError, list_scenarios

    from ftc_tools.compare import run_matrix, write_tables

    out = args.out or _root() / "runs" / f"compare-{time.strftime('%Y%m%d-%H%M%S')}"
    domain = _run_domain(args)      # its graphs keep to a domain of their own, as runs do
    if isinstance(domain, str):
        print(f"scripts/ftc compare: {domain}", file=sys.stderr)
        return 2
    domain_id, domain_lock, how = domain
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    print(f"ROS domain {domain_id} ({how})", file=sys.stderr)
    try:
        rows = run_matrix(args.scenarios or list_scenarios(), args.configs, out,
                          in_process=not args.multi_process)
    except (ScenarioError, ValueError) as err:
        print(f"scripts/ftc compare: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("scripts/ftc compare: interrupted; finished runs are in " + str(out), file=sys.stderr)
        return 130
    finally:
        if domain_lock is not None:
            domain_lock.release()
    md, csv_path = write_tables(rows, out)
    print(md.read_text())
    print(f"tables: {md} and {csv_path}")
    return 0


def cmd_replay(args) -> int:
    from ftc_tools.replay import ReplayOptions, main as replay_main

    bad = [f"{name} must be {rule}, got {value:g}" for name, value, rule, ok in (
        ("--rate", args.rate, "> 0", args.rate > 0.0),
        ("--start-offset", args.start_offset, ">= 0", args.start_offset >= 0.0),
        ("--wait-timeout", args.wait_timeout, "> 0", args.wait_timeout > 0.0)) if not ok]
    if bad:
        print(f"scripts/ftc replay: {'; '.join(bad)}", file=sys.stderr)
        return 2
    if args.wait_for is not None and not args.wait_for.startswith("/"):
        print(f"scripts/ftc replay: --wait-for takes a topic name (/...), got {args.wait_for!r}",
              file=sys.stderr)
        return 2
    if _reindex_if_needed(Path(args.bag), "replay") == 2:
        return 2
    return replay_main(args.bag, ReplayOptions(
        rate=args.rate, loop=args.loop, topics=args.topics, exclude=args.exclude,
        start_offset=args.start_offset, clock=args.clock, start_paused=args.start_paused,
        wait_for=args.wait_for, wait_timeout_s=args.wait_timeout))


def _reindex_if_needed(bag: Path, command: str) -> int | None:
    """Re-index ``bag`` if it lacks metadata.yaml (a killed recorder's) and say in one line
    what was lost; 2 after a one-line refusal, None otherwise."""
    from ftc_tools.bag_io import BadBag, ensure_indexed
    try:
        note = ensure_indexed(bag)
    except (BadBag, OSError) as err:
        print(f"scripts/ftc {command}: {err}", file=sys.stderr)
        return 2
    if note:
        print(f"scripts/ftc {command}: {note}", file=sys.stderr)
    return None


def _run_and_bag(path: Path) -> tuple[Path, Path]:
    """(run directory, bag directory) of a run directory (with bag/) or a bag directory."""
    run_dir = path if (path / "bag").is_dir() else path.parent
    return run_dir, (run_dir / "bag" if (run_dir / "bag").is_dir() else path)


def _old_metrics(run_dir: Path) -> dict:
    try:
        return json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}


def cmd_metrics(args) -> int:
    from vehicle_sim.scenario import ScenarioError

    from ftc_tools.bag_io import BadBag, reindexed
    from ftc_tools.run_metrics import REQUIRED, metrics_from_bag, run_configuration, run_scenario

    run_dir, bag = _run_and_bag(args.path)
    had_metadata = (bag / "metadata.yaml").exists()
    if _reindex_if_needed(bag, "metrics") == 2:
        return 2
    if not (bag / "metadata.yaml").exists():
        print(f"scripts/ftc metrics: {bag} is not a rosbag2 bag (no metadata.yaml)", file=sys.stderr)
        return 2
    if had_metadata and reindexed(bag):     # re-indexed earlier: say again what it lost
        print(f"scripts/ftc metrics: {reindexed(bag)}", file=sys.stderr)
    old = _old_metrics(run_dir)
    # the scenario the bag carries (or DIR/scenario.yaml), else the file metrics.json names
    try:
        scenario, _ = run_scenario(run_dir, bag, old)
    except ScenarioError as err:
        print(f"scripts/ftc metrics: cannot tell the bag's scenario ({err})", file=sys.stderr)
        return 2
    try:
        metrics = metrics_from_bag(bag, scenario, run_configuration(run_dir, old), old.get("wall_time_s"),
                                   required=REQUIRED)
    except BadBag as err:
        print(f"scripts/ftc metrics: {err}", file=sys.stderr)
        return 2
    # how the run ended is not in the bag: metrics.json's word on it stands
    metrics.update({k: old[k] for k in ("status", "interrupted", "reason") if k in old})
    from ftc_tools.metrics import format_summary
    print(format_summary(metrics))
    return 0


def cmd_plot(args) -> int:
    from ftc_tools.plots import FIGURES, NotARunDir, load_run, make_figures, resolve_run_dir

    for path in args.runs:
        _, bag = _run_and_bag(path)
        if _reindex_if_needed(bag, "plot") == 2:
            return 2
    try:
        run_dirs = [resolve_run_dir(p)[0] for p in args.runs]
    except NotARunDir as err:
        print(f"scripts/ftc plot: {err}", file=sys.stderr)
        return 2
    out = args.out or run_dirs[0] / "plots"
    problem = out_problem(out, label=None if args.out else f"the default output directory {out}")
    if problem:
        print(f"scripts/ftc plot: {problem}", file=sys.stderr)
        return 2
    from ftc_tools.bag_io import BadBag
    try:
        # as ftc_tools.plots.plot_runs, with each run's scenario (for the injected fault) and
        # configuration read as scripts/ftc metrics does: from the bag, DIR/scenario.yaml,
        # then what metrics.json names
        runs = [_with_scenario(load_run(d), d) for d in run_dirs]
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        figures = make_figures(runs)
        for name, fig in figures.items():
            paths.append(out / f"{name}.png")
            fig.savefig(paths[-1])
        for name in FIGURES.keys() - figures.keys():
            (out / f"{name}.png").unlink(missing_ok=True)
    except BadBag as err:
        print(f"scripts/ftc plot: {err}", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


def _with_scenario(run, run_dir: Path):
    """``run`` (plots.RunData) with the scenario and configuration the run directory carries."""
    from vehicle_sim.scenario import ScenarioError

    from ftc_common.vehicle import load_vehicle_params
    from ftc_tools.plots import resolve_run_dir
    from ftc_tools.run_metrics import run_configuration, run_scenario

    run_dir, bag = resolve_run_dir(run_dir)
    try:
        scenario, _ = run_scenario(run_dir, bag, run.metrics)
        iz = float(load_vehicle_params(scenario.vehicle, scenario.vehicle_overrides).Iz)
    except (ScenarioError, ValueError, OSError):
        return run                      # only the injected-fault curve is lost
    run.scenario, run.iz = scenario, iz
    if not run.metrics.get("scenario"):
        run.scenario_name = scenario.name
    if run.configuration == "unknown":
        run.configuration = run_configuration(run_dir, run.metrics)
    return run


def cmd_reprocess(args) -> int:
    from ftc_tools.reprocess import format_result, reprocess, write_reprocessed_bag

    bag = args.bag / "bag" if (args.bag / "bag").is_dir() else args.bag
    if _reindex_if_needed(bag, "reprocess") == 2:
        return 2
    if not (bag / "metadata.yaml").exists():
        print(f"scripts/ftc reprocess: {args.bag} is not a run directory or rosbag2 bag "
              "(no metadata.yaml)", file=sys.stderr)
        return 2
    if args.params is not None and not args.params.is_file():
        print(f"scripts/ftc reprocess: --params {args.params}: no such file", file=sys.stderr)
        return 2
    params = _moved_run_params(bag, args.stage, args.params)
    try:
        result = reprocess(bag, args.stage, params)
        print(format_result(result))
        if args.out:
            n = write_reprocessed_bag(bag, args.out, result)
            print(f"wrote {args.out} ({n} messages recomputed)")
    except ValueError as err:
        print(f"scripts/ftc reprocess: {err}", file=sys.stderr)
        return 2
    finally:
        if params is not None and params != args.params:
            params.unlink(missing_ok=True)
    return 0


def _moved_run_params(bag: Path, stage: str, params: Path | None) -> Path | None:
    """``--params`` for reprocess, plus ``vehicle`` pointed at this run directory's
    params/vehicle.yaml when the run's parameters name one in the directory the run was
    recorded in, which is gone (a run directory moved or copied to another machine)."""
    import tempfile

    import yaml

    from ftc_tools.reprocess import STAGES

    run_params = bag.parent / "params"
    node = STAGES.get(stage)
    try:
        values = yaml.safe_load((run_params / f"{node}.yaml").read_text())[node]["ros__parameters"]
        vehicle = str(values.get("vehicle", ""))
    except Exception:   # noqa: BLE001 - no parameter file of the run: nothing to adjust
        return params
    here = run_params / "vehicle.yaml"
    if not vehicle.endswith((".yaml", ".yml")) or Path(vehicle).is_file() or Path(vehicle).name != "vehicle.yaml" \
            or not here.is_file():
        return params
    extra: dict = {}
    if params is not None:
        try:
            data = yaml.safe_load(params.read_text()) or {}
        except (OSError, yaml.YAMLError):
            return params               # reprocess itself refuses it in one sentence
        if isinstance(data, dict) and len(data) == 1 and isinstance(next(iter(data.values())), dict) \
                and "ros__parameters" in next(iter(data.values())):
            data = next(iter(data.values()))["ros__parameters"]
        if not isinstance(data, dict):
            return params
        extra = data
    fd, name = tempfile.mkstemp(prefix="ftc-reprocess-", suffix=".yaml")
    with open(fd, "w") as f:
        yaml.safe_dump({"vehicle": str(here), **extra}, f)
    return Path(name)


def cmd_campaign(args) -> int:
    from ftc_tools.campaign import CampaignError, default_workers, run_campaign

    out = args.out or _root() / "runs" / f"campaign-{time.strftime('%Y%m%d-%H%M%S')}"
    if (out / "runs.csv").exists():
        print(f"scripts/ftc campaign: {out} already holds a campaign; choose another --out",
              file=sys.stderr)
        return 2
    workers = args.workers if args.workers is not None else default_workers()
    if args.address and args.backend != "dask":
        print("scripts/ftc campaign: --address is for --backend dask", file=sys.stderr)
        return 2
    try:
        summary = run_campaign(out, args.runs, workers, args.seed, args.campaign, args.duration,
                               backend=args.backend, address=args.address)
    except CampaignError as err:
        print(f"scripts/ftc campaign: {err}", file=sys.stderr)
        return 2
    print(summary["table"])
    print(f"{summary['runs_completed']} runs in {summary['wall_time_s']:.1f} s "
          f"({summary['runs_per_s']:.2f} runs/s, {summary['workers']} workers); "
          f"results in {out} (runs.csv, summary.md, summary.json, series.npz, tree.txt)")
    return 130 if summary.get("interrupted") else 0


def cmd_report(args) -> int:
    from ftc_tools.campaign import CampaignError
    from ftc_tools.campaign_report import write_report

    out = args.out or args.campaign_dir / "report"
    problem = out_problem(out, label=None if args.out else f"the default output directory {out}")
    if problem:
        print(f"scripts/ftc report: {problem}", file=sys.stderr)
        return 2
    try:
        paths = write_report(args.campaign_dir, out)
    except CampaignError as err:
        print(f"scripts/ftc report: {err}", file=sys.stderr)
        return 2
    print(paths[0].read_text())
    for path in paths:
        print(path)
    return 0


def cmd_train_detector(args) -> int:
    from ftc_tools.campaign import CampaignError
    from ftc_tools.train_detector import main as train

    if args.out.is_dir():
        print(f"scripts/ftc train-detector: --out {args.out} is a directory; name the model file",
              file=sys.stderr)
        return 2
    try:
        model = train(args.campaign_dir, args.out, args.seed)
    except CampaignError as err:
        print(f"scripts/ftc train-detector: {err}", file=sys.stderr)
        return 2
    t = model.training
    print(f"{args.out}: tree of {len(model.left)} nodes (depth {model.depth}) from "
          f"{t['train_runs']} training runs ({t['train_faulty_runs']} faulty, {t['train_frames']} "
          f"training frames) of {t['campaign']}, seed {t['seed']}; P(faulty) > "
          f"{model.probability_threshold:.4g} on {model.debounce_frames} frames in a row, armed "
          f"from {model.arm_s:g} s")
    if model.isolation is not None:
        iso = model.isolation
        print(f"  isolation: tree of {len(iso.left)} nodes over {len(iso.classes)} classes "
              f"(actuator/kind), decided on {iso.frames} frames from the alarm")
    return 0


def _terminate_as_interrupt(signum, frame) -> None:
    # SIGTERM (e.g. from `timeout` or a job scheduler) stops a run like Ctrl-C does: the
    # launcher then stops its node processes in order and the bag is finalised, instead of
    # leaving orphaned nodes that keep talking on the ROS domain.
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    # every --out, checked before anything runs: a file there cost a traceback (exit 1)
    out = getattr(args, "out", None)
    if args.command == "train-detector":    # --out names a file: its directory is checked
        problem = out_problem(out.parent, label=f"--out {out}")
    else:
        problem = out_problem(out, new=args.command == "reprocess")
    if problem:
        print(f"scripts/ftc {args.command}: {problem}", file=sys.stderr)
        return 2
    return {"run": cmd_run, "scenarios": cmd_scenarios, "metrics": cmd_metrics, "compare": cmd_compare,
            "replay": cmd_replay, "plot": cmd_plot, "reprocess": cmd_reprocess,
            "campaign": cmd_campaign, "report": cmd_report, "train-detector": cmd_train_detector,
            "check-interface": cmd_check_interface}[args.command](args)


def cmd_check_interface(args) -> int:
    from ftc_tools.check_interface_node import run
    return run(args.duration, args.config, args.period, args.domain)


if __name__ == "__main__":
    import faulthandler

    from ftc_common import discovery
    # the process's, not main()'s (called in-process by tests, whose stderr has no file): a
    # crash in the middleware's C++ (a SIGSEGV) then names the Python line it came from
    faulthandler.enable()
    # scripts/env.sh's discovery rule, for this process and the node processes it starts (an
    # exported SUBNET drops the loopback profile a shell sourced before)
    discovery.keep_local()
    sys.exit(main())
