"""Issue 15 item 5: the controller graph without the simulator (``scripts/ftc run --no-sim``),
driven open loop by a recorded bag's vehicle topics (``scripts/ftc replay``: odometry, IMU,
actuator state, the reference path), gives exactly the path measurement, estimates and
commands the closed-loop run recorded: the stages are deterministic functions of their inputs
(lockstep on the stamps), whoever publishes them."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ftc_common import topics

CLI = [sys.executable, "-m", "ftc_tools.cli"]
SCENARIOS = Path(__file__).resolve().parents[1] / "src" / "vehicle_sim" / "scenarios"
#: what a vehicle gives the controller graph (and the end marker, so the graph's run ends)
VEHICLE_TOPICS = (topics.REFERENCE_PATH, topics.IMU, topics.SENSED_ODOM, topics.ACTUATOR_STATE,
                  topics.CLOCK, topics.SIM_DONE)
#: what the controllers computed from them (the path tracker's measurement first), and what
#: the gate passed on to the vehicle
COMPUTED = (topics.PATH_MEASUREMENT, topics.STATE_ESTIMATE, topics.FAULT_ESTIMATE,
            topics.UPPER_COMMAND, topics.FRONT_STEER_CMD, topics.WHEEL_TORQUE_CMD,
            topics.VEHICLE_FRONT_STEER_CMD, topics.VEHICLE_WHEEL_TORQUE_CMD)
NODES = {"path_tracker", "observer", "fault_estimator", "smc_controller", "torque_allocator",
         "command_gate"}


def by_stamp(bag: Path, topic: str) -> dict[int, object]:
    from ftc_tools.bag_io import read_bag
    return {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec: m
            for _, _, m in read_bag(bag, {topic})}


def same(a, b) -> bool:
    """Field by field, exactly (rosbags messages are dataclasses holding numpy arrays)."""
    import dataclasses

    import numpy as np
    if dataclasses.is_dataclass(a):
        return dataclasses.is_dataclass(b) and all(same(getattr(a, f.name), getattr(b, f.name))
                                                   for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and bool(np.all(a == b))
    return a == b


def wait_for_matches(domain: int, timeout_s: float = 120.0) -> None:
    """Until every controller node reports each of its replayed inputs matched (the start-up
    handshake's reports, ftc_common.ros_io.MatchReporter), so no first message is lost."""
    import json

    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import String

    from ftc_common.ros_io import make_executor, qos_for

    reports: dict[str, dict] = {}
    context = Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("no_sim_test_listener", context=context)
    node.create_subscription(String, topics.GRAPH_MATCHES,
                             lambda m: reports.__setitem__(json.loads(m.data)["node"], json.loads(m.data)),
                             qos_for(topics.GRAPH_MATCHES))
    executor = make_executor(context, "single")
    executor.add_node(node)

    def ready() -> bool:
        # every replayed input matched, every input one node of the graph publishes matched
        # with it (a stage that has not matched its neighbour yet loses the neighbour's first
        # outputs: the open loop then computed one period of 301, twice in six fresh clones),
        # and every output matched by the graph's recorder
        published = {topic for report in reports.values() for topic in report["publishers"]}
        return set(reports) >= NODES and all(
            count >= 1 for report in reports.values()
            for topic, count in report["subscriptions"].items()
            if topic in VEHICLE_TOPICS or topic in published) and all(
            count >= 1 for report in reports.values() for count in report["publishers"].values())
    try:
        deadline = time.monotonic() + timeout_s
        while not ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert ready(), f"the controller graph did not match the replay: {reports}"
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    """A recorded closed-loop passive_ftc run (3 s of case 1, its fault moved to 2 s), in process."""
    from vehicle_sim.scenario import load_scenario

    from ftc_common.domains import hold_free_domain
    from ftc_tools.configurations import configuration
    from ftc_tools.launcher import run_in_process, write_params

    tmp = tmp_path_factory.mktemp("no_sim")
    data = yaml.safe_load((SCENARIOS / "chen2019_case1_lane_change.yaml").read_text())
    data["duration_s"] = 3.0
    data["faults"][0]["onset_s"] = 2.0
    # the gate passes every command on, late or not: how late the wall-clock-paced chain is
    # depends on the machine; what is tested here is what it computes
    data["controller"]["params"] = {"command_gate": {"missing_periods": 1000}}
    scenario_file = tmp / "case1-3s.yaml"
    scenario_file.write_text(yaml.safe_dump(data, sort_keys=False))
    scenario = load_scenario(str(scenario_file))
    recorded = tmp / "closed"
    config = configuration("passive_ftc")
    saved = os.environ.get("ROS_DOMAIN_ID")
    with hold_free_domain() as lock:
        os.environ["ROS_DOMAIN_ID"] = str(lock.domain)
        try:
            result = run_in_process(config, write_params(recorded, scenario, config, recorded / "bag"),
                                    scenario.duration_s, "closed loop")
        finally:
            if saved is None:
                os.environ.pop("ROS_DOMAIN_ID", None)
            else:
                os.environ["ROS_DOMAIN_ID"] = saved
    assert result.status == "complete", result.message
    return scenario_file, recorded


def open_loop(scenario_file: Path, recorded: Path, out: Path, execution: str) -> None:
    """The controller graph alone (``--no-sim --execution E``) on a domain of its own, fed by
    a replay of the recorded vehicle topics (paused until every input matched): in lockstep
    paced by the gate's commands (``replay --wait-for``: wall-clock pacing lost periods on a
    loaded machine, where a late reference path put the chain more than 25 periods behind its
    inputs), timed at half speed."""
    from ftc_common.domains import hold_free_domain

    graph = replay = None
    with hold_free_domain() as lock:
        env = {**os.environ, "ROS_DOMAIN_ID": str(lock.domain)}
        try:
            graph = subprocess.Popen([*CLI, "run", str(scenario_file), "--config", "passive_ftc",
                                      "--no-sim", "--execution", execution, "--domain", str(lock.domain),
                                      "--out", str(out)],
                                     env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            pacing = ["--wait-for", topics.VEHICLE_WHEEL_TORQUE_CMD] if execution == "lockstep" \
                else ["--rate", "0.5"]
            replay = subprocess.Popen([*CLI, "replay", str(recorded / "bag"), *pacing,
                                       "--topics", *VEHICLE_TOPICS, "--start-paused"],
                                      env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
            wait_for_matches(lock.domain)
            time.sleep(0.5)                           # the writers' side of the matches, too
            _, err = replay.communicate("\n", timeout=120)
            assert replay.returncode == 0, err[-2000:]
            stdout, err = graph.communicate(timeout=120)
            assert graph.returncode == 0, err[-2000:]
            assert "no metrics" in stdout and not (out / "metrics.json").exists()
        finally:
            for proc in (graph, replay):
                if proc is not None and proc.poll() is None:
                    proc.kill()
                    proc.communicate()


def test_a_replayed_bag_drives_the_controller_graph_to_the_recorded_commands(closed_loop, tmp_path):
    scenario_file, recorded = closed_loop
    open_loop(scenario_file, recorded, tmp_path / "open", "lockstep")
    # every period's path measurement, estimates and commands, bit for bit
    for topic in COMPUTED:
        closed, opened = by_stamp(recorded / "bag", topic), by_stamp(tmp_path / "open" / "bag", topic)
        assert len(closed) == 301, topic
        assert sorted(opened) == sorted(closed), topic
        for stamp, msg in closed.items():
            assert same(opened[stamp], msg), (topic, stamp)


def test_a_timed_controller_graph_is_reproduced_by_reprocess(closed_loop, tmp_path):
    """Timed execution (issue 15 item 2; the --no-sim default): each stage on its own 10 ms
    of the replayed clock with the newest input of each kind. Which messages a tick sees
    depends on the machine, so the commands are not the lockstep run's; but the stamps each
    stage recorded on /ftc/stage_inputs let reprocess feed it the same messages again, and
    every stage's recomputed outputs equal the recorded ones exactly."""
    from ftc_tools.reprocess import reprocess

    scenario_file, recorded = closed_loop
    out = tmp_path / "timed"
    open_loop(scenario_file, recorded, out, "timed")
    from ftc_tools.bag_io import read_bag
    nodes = {m.node for _, _, m in read_bag(out / "bag", {topics.STAGE_INPUTS})}
    assert nodes >= {"path_tracker", "observer", "fault_estimator", "smc_controller", "torque_allocator"}
    # the stages ticked through the drive (3 s at 10 ms: up to 301 ticks each), outputs
    # stamped with the ticks. How many depends on the machine and its load: one tick where a
    # stall makes the replayed clock jump several periods (an idle 2-core machine gave ~290,
    # a loaded fresh clone 244, the same with a second suite running 141), so what is asserted
    # is that they ticked over the drive, from its first half second to its last, often
    # enough (a tenth of the periods) for the reproduction below to say something
    commands = by_stamp(out / "bag", topics.FRONT_STEER_CMD)
    stamps = sorted(commands)
    assert len(stamps) > 30 and stamps[0] < 0.5e9 and stamps[-1] > 2.5e9, \
        (len(stamps), stamps[:1], stamps[-1:])
    for stage in ("tracker", "observer", "fault_estimator", "controller", "allocator"):
        result = reprocess(out / "bag", stage)
        assert result.periods > 30, (stage, result.periods)
        assert result.max_diff == 0.0, (stage, result.max_abs_diff)


def test_no_sim_refuses_what_does_not_apply_without_a_simulator(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    for extra, words in (([], "--no-sim joins a vehicle's ROS graph: say which with --domain N"),
                         (["--domain", "5", "--realtime"], "--no-sim runs no simulator"),
                         (["--domain", "5", "--in-process"], "--no-sim runs no simulator")):
        result = subprocess.run([*CLI, "run", "steady_state_circle", "--no-sim", "--out",
                                 str(tmp_path / "x"), *extra], env=env, capture_output=True,
                                text=True, timeout=120)
        assert result.returncode == 2 and words in result.stderr, result.stderr[-2000:]
        assert "Traceback" not in result.stderr and not (tmp_path / "x").exists()
