"""Issue 10 items 3 and 4, the process side: a run's node processes never outlive the CLI, a
node that dies fails the run by name (metrics.json status failed, exit 1), and runs started
side by side with default settings each get a ROS domain of their own."""
from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

CLI = [sys.executable, "-m", "ftc_tools.cli"]


def scenario_copy(tmp_path: Path, name: str, duration_s: float) -> Path:
    """A shipped scenario with another duration (a circle gets turns enough to drive it)."""
    from vehicle_sim.scenario import load_scenario

    data = yaml.safe_load(Path(load_scenario(name).source).read_text())
    data["duration_s"] = duration_s
    if data["path"]["type"] == "circle":
        length = 2 * math.pi * data["path"]["params"]["radius_m"]
        data["path"]["params"]["turns"] = math.ceil(data["speed"] * duration_s / length) + 1.0
    path = tmp_path / f"{name}-{duration_s:g}s.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def processes_of_run(run_id: str) -> list[int]:
    """Pids of the processes with FTC_RUN_ID=run_id in their environment."""
    marker = f"FTC_RUN_ID={run_id}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:
            continue
        if marker in environ.split(b"\0"):
            found.append(int(entry.name))
    return found


def start_long_run(tmp_path: Path, config: str = "passive_ftc") -> tuple[subprocess.Popen, Path]:
    """A 600 s multi-process run on a free domain, returned once it is stepping (this test
    has seen /clock pass 1 s of sim time on that domain)."""
    import rclpy
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock

    from ftc_common import topics
    from ftc_common.domains import free_domain_id
    from ftc_common.ros_io import make_executor, qos_for

    domain = free_domain_id()
    scenario = scenario_copy(tmp_path, "steady_state_circle", 600.0)
    out = tmp_path / "run"
    context = Context()
    rclpy.init(context=context, domain_id=domain,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("supervision_test_clock", context=context)
    sim_t = [0.0]
    node.create_subscription(Clock, topics.CLOCK,
                             lambda m: sim_t.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec),
                             qos_for(topics.CLOCK))
    executor = make_executor(context, "single")
    executor.add_node(node)
    proc = subprocess.Popen([*CLI, "run", str(scenario), "--config", config, "--out", str(out),
                             "--domain", str(domain)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and proc.poll() is None and sim_t[0] < 1.0:
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    if sim_t[0] >= 1.0:
        return proc, out
    proc.kill()
    stdout, stderr = proc.communicate(timeout=30)
    pytest.fail(f"the run did not start stepping: {stderr[-2000:]}")


def pids(out: Path) -> dict[str, int]:
    return {name: int(pid) for name, pid in
            (line.split() for line in (out / "logs" / "pids.txt").read_text().splitlines())}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_of_the_cli_leaves_no_node_process(tmp_path):
    proc, out = start_long_run(tmp_path)
    run_id = f"{out.name}-{proc.pid}"
    nodes = pids(out)
    assert set(nodes) == {"recorder", "path_tracker", "observer", "fault_estimator", "smc_controller",
                          "torque_allocator", "command_gate", "vehicle_sim"}
    # three processes by default: recorder, the controllers and the gate grouped, the simulator
    assert len(set(nodes.values())) == 3
    assert nodes["observer"] == nodes["command_gate"] != nodes["vehicle_sim"]
    assert sorted(processes_of_run(run_id)) == sorted(set(nodes.values()))   # the marker finds them
    proc.kill()                       # SIGKILL: no handler, no finally of the CLI runs
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 10.0
    while processes_of_run(run_id) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_of_run(run_id) == [], "node processes outlived the CLI"
    # they stopped cleanly (SIGTERM): the recorder finalised the bag
    assert (out / "bag" / "metadata.yaml").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_node_that_dies_fails_the_run_by_name(tmp_path):
    proc, out = start_long_run(tmp_path)
    run_id = f"{out.name}-{proc.pid}"
    os.kill(pids(out)["observer"], signal.SIGKILL)
    killed = time.monotonic()
    stdout, stderr = proc.communicate(timeout=60)
    took = time.monotonic() - killed
    assert proc.returncode == 1, stderr[-2000:]
    # the observer shares the controllers' process (the default grouping): all are named
    said = ("process controllers (nodes path_tracker, observer, fault_estimator, smc_controller, "
            "torque_allocator, command_gate) was killed by SIGKILL")
    assert said in stderr
    assert "Traceback" not in stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed"
    assert metrics["reason"].startswith(said)
    assert metrics["scenario"] == "steady_state_circle" and metrics["configuration"] == "passive_ftc"
    assert metrics["samples"] > 0          # computed from the partial bag
    assert (out / "bag" / "metadata.yaml").exists()
    assert processes_of_run(run_id) == []   # the graph was stopped
    assert took < 20.0, took


def test_exit_descriptions():
    from ftc_tools.launcher import describe_exit

    assert describe_exit(-9) == "was killed by SIGKILL"
    assert describe_exit(3) == "exited with 3"
    assert describe_exit(-15) == "was killed by SIGTERM"


def test_a_node_whose_parent_has_gone_does_not_start(tmp_path):
    """FTC_PARENT_PID names the launching process; started by another, the node refuses."""
    env = {**os.environ, "FTC_PARENT_PID": "1" if os.getpid() != 1 else "2"}
    result = subprocess.run([sys.executable, "-m", "ftc_controller.baseline_node"], env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and "has gone" in result.stderr, result.stderr[-2000:]


# --- ROS domain choice ------------------------------------------------------------------------

def _domain_of(args: list[str]):
    from ftc_tools.cli import _run_domain, build_parser

    return _run_domain(build_parser().parse_args(["run", "x", *args]))


def test_domain_from_option_environment_or_free(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    domain, lock, how = _domain_of(["--domain", "7"])
    assert (domain, how) == (7, "--domain")
    if lock is not None:
        lock.release()
    monkeypatch.setenv("ROS_DOMAIN_ID", "12")
    domain, lock, how = _domain_of([])
    assert (domain, how) == (12, "from ROS_DOMAIN_ID")
    if lock is not None:
        lock.release()
    domain, lock, how = _domain_of(["--domain", "13"])
    assert domain == 13                                  # the option wins over the environment
    if lock is not None:
        lock.release()
    monkeypatch.delenv("ROS_DOMAIN_ID")
    domain, lock, how = _domain_of([])
    try:
        assert 1 <= domain <= 100 and how == "free; --domain to choose" and lock.held
        from ftc_common.domains import free_domain_id, hold_free_domain
        other = hold_free_domain(start=domain)      # the held one is skipped ...
        assert other.domain != domain
        other.release()
        assert free_domain_id(start=domain) != domain     # ... by the harness's choice too
    finally:
        lock.release()


def test_a_bound_port_makes_a_domain_taken():
    from ftc_common.domains import domain_in_use, free_domain_id, hold_free_domain, ports_of

    first = free_domain_id(start=40)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", ports_of(first).start + 11))      # a participant's user port
        assert domain_in_use(first)
        assert free_domain_id(start=first) != first
        lock = hold_free_domain(start=first)
        assert lock.domain != first
        lock.release()
    finally:
        sock.close()


@pytest.mark.parametrize("value, words", [("102", "out of range"), ("-1", "out of range")])
def test_bad_domain_is_refused_in_one_sentence(tmp_path, value, words):
    result = subprocess.run([*CLI, "run", "steady_state_circle", "--domain", value, "--out",
                             str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and words in result.stderr and "0..101" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()


def test_bad_ros_domain_id_is_refused(tmp_path):
    env = {**os.environ, "ROS_DOMAIN_ID": "abc"}
    result = subprocess.run([*CLI, "run", "steady_state_circle", "--out", str(tmp_path / "run")],
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "ROS_DOMAIN_ID" in result.stderr, result.stderr


def test_help_names_the_domain_choice():
    result = subprocess.run([*CLI, "run", "--help"], capture_output=True, text=True, timeout=60)
    text = " ".join(result.stdout.split())
    assert "--domain" in text and "ROS_DOMAIN_ID" in text and "0-101" in text


def test_two_default_runs_side_by_side_do_not_talk(tmp_path):
    """Started at the same moment with default settings (no ROS_DOMAIN_ID, no --domain), two
    runs of different scenarios each stay on their own domain and record only their own drive:
    one path measurement per sample, stamps strictly increasing (a second simulator on the same
    domain would double every stamp from t = 0), the bag's scenario its own, and the metrics
    each run has alone (the headless run's, which equal the graph's: lockstep, and the start-up
    handshake lets no stage miss a first message, however loaded the machine)."""
    import numpy as np

    from ftc_tools.bag_io import read_bag
    from ftc_tools.headless import WALL_CLOCK_METRICS, run_headless
    from vehicle_sim.scenario import load_scenario

    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    runs = {}
    for name, duration in (("steady_state_circle", 3.0), ("chen2019_case2_circle_nofault", 2.0)):
        scenario = scenario_copy(tmp_path, name, duration)
        out = tmp_path / name
        runs[name] = (scenario, duration, out, subprocess.Popen(
            [*CLI, "run", str(scenario), "--config", "nominal", "--out", str(out)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    domains = set()
    for name, (scenario, duration, out, proc) in runs.items():
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr[-2000:]
        found = re.search(r"ROS domain (\d+) \(free; --domain to choose\)", stderr)
        assert found, stderr[-2000:]
        domains.add(int(found.group(1)))
        graph = json.loads((out / "metrics.json").read_text())
        assert graph["status"] == "complete" and graph["scenario"] == name
        n = int(round(duration / 0.01)) + 1
        assert graph["samples"] == n and graph["missing_samples"] == 0
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                  for _, _, m in read_bag(out / "bag", {"/sensors/path_measurement"})]
        assert len(stamps) == n and np.all(np.diff(stamps) > 0), (name, len(stamps))
        texts = [m.data for _, _, m in read_bag(out / "bag", {"/run/scenario"})]
        assert texts == [scenario.read_text()]
        alone = run_headless(load_scenario(str(scenario)), "nominal").metrics
        for key, value in alone.items():
            if key in WALL_CLOCK_METRICS:
                continue
            if isinstance(value, float):
                assert abs(graph[key] - value) <= 1e-9, (name, key, graph[key], value)
            else:
                assert graph[key] == value, (name, key)
    assert len(domains) == 2


# --- the simulator's start check --------------------------------------------------------------

def _sim_params(tmp_path: Path, **values) -> Path:
    scenario = scenario_copy(tmp_path, "steady_state_circle", 3.0)
    params = {"scenario": str(scenario), "startup_subscribers": 0, "required_commands": ["front_steer"],
              "startup_timeout_s": 20.0, "use_sim_time": False, **values}
    path = tmp_path / "vehicle_sim.yaml"
    path.write_text(yaml.safe_dump({"vehicle_sim": {"ros__parameters": params}}))
    return path


def _outsiders(domain: int, topics_per_participant: list[list[str]]):
    """One rclpy context (one DDS participant) per list, publishing on those topics."""
    import rclpy
    from rclpy.context import Context

    from ftc_common import topics as names
    from ftc_common.ros_io import message_class, qos_for

    contexts, keep = [], []
    for i, wanted in enumerate(topics_per_participant):
        context = Context()
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        node = rclpy.create_node(f"outsider_{i}", context=context)
        keep += [node.create_publisher(message_class(names.TOPIC_TYPES[t]), t, qos_for(t)) for t in wanted]
        contexts.append((context, node))
    return contexts, keep


def _close(contexts) -> None:
    import rclpy
    for context, node in contexts:
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.parametrize("outsiders, words", [
    # another simulator's sensor stream (and a vehicle command publisher, so the graph is ready)
    ([["/sensors/odom", "/vehicle/cmd/front_steer"]], "/sensors/odom"),
    # two graphs' controllers on one command topic (one graph's gate, so the graph is ready)
    ([["/cmd/front_steer", "/vehicle/cmd/front_steer"], ["/cmd/front_steer"]], "/cmd/front_steer"),
    # two graphs' gates on the vehicle's command topic
    ([["/vehicle/cmd/front_steer"], ["/vehicle/cmd/front_steer"]], "/vehicle/cmd/front_steer"),
])
def test_simulator_refuses_to_start_beside_another_graph(tmp_path, outsiders, words):
    from ftc_common.domains import hold_free_domain

    lock = hold_free_domain()
    contexts, keep = _outsiders(lock.domain, outsiders)
    try:
        env = {**os.environ, "ROS_DOMAIN_ID": str(lock.domain)}
        result = subprocess.run([sys.executable, "-m", "vehicle_sim.simulator_node", "--ros-args",
                                 "--params-file", str(_sim_params(tmp_path))],
                                env=env, capture_output=True, text=True, timeout=120)
    finally:
        _close(contexts)
        lock.release()
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert result.returncode == 2, result.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("vehicle_sim: ") and words in lines[0], lines


def test_simulator_waits_until_every_discovered_endpoint_has_matched(tmp_path):
    """A subscriber that is discovered but can never match (TRANSIENT_LOCAL reader of a
    VOLATILE writer) holds the start until startup_timeout_s, and is named then."""
    import rclpy
    from ftc_msgs.msg import SteeringCommand
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from ftc_common import topics as names
    from ftc_common.domains import hold_free_domain
    from ftc_common.ros_io import make_executor, qos_for
    from vehicle_sim.simulator_node import SimulatorNode

    scenario = scenario_copy(tmp_path, "steady_state_circle", 3.0)
    lock = hold_free_domain()          # a domain of this test's own: nothing left behind on others
    context = Context()
    rclpy.init(context=context, domain_id=lock.domain,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    sim = helper = None
    try:
        sim = SimulatorNode(context=context, parameter_overrides=[
            Parameter("scenario", value=str(scenario)), Parameter("startup_subscribers", value=0),
            Parameter("required_commands", value=["front_steer"]),
            Parameter("startup_timeout_s", value=2.0)])
        t0 = sim.wall_start
        helper = rclpy.create_node("viewer", context=context)
        helper.create_publisher(SteeringCommand, names.VEHICLE_FRONT_STEER_CMD,
                                qos_for(names.VEHICLE_FRONT_STEER_CMD))
        helper.create_subscription(Clock, names.CLOCK, lambda m: None, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        executor = make_executor(context, "single")
        executor.add_node(sim)
        executor.add_node(helper)
        try:
            while sim.state == "starting" and time.monotonic() - t0 < 30:
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown()
        waited = time.monotonic() - t0
        assert sim.state == "running"
        assert waited >= 2.0, waited                 # not at the first match (~0.2 s)
        assert re.search(r"/clock: \d+ of \d+ subscribers matched", sim._last_message), sim._last_message
        assert "starting anyway" in sim._last_message
    finally:
        for node in (sim, helper):
            if node is not None:
                node.destroy_node()
        rclpy.shutdown(context=context)
        lock.release()
