"""Start a run's node graph: separate processes (default) or all nodes in this process.

Both ways read the same per-node parameter files (written to ``DIR/params/``), so a run is
wired once. The simulator starts last and waits until its subscribers have matched; the run
ends when the simulator has published its last sample and the recorder has closed the bag.
Ctrl-C stops the graph in order (simulator, controllers, then the recorder, which finalises
the bag), so nothing recorded is lost.
"""
from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from ftc_tools.progress import ProgressLine

from ftc_tools.configurations import RECORDER, SIMULATOR, Configuration, NodeSpec


@dataclass
class RunResult:
    """What happened: ``status`` is ``complete``, ``interrupted`` or ``failed`` (with ``message``)."""

    status: str
    wall_time_s: float
    message: str = ""
    published: dict | None = None   # in-process only: per-node publish counts


class Progress(ProgressLine):
    """``label: t = 1.20 / 12.00 s [###   ] 10.3x real time`` (ftc_tools.progress.ProgressLine)."""

    def __init__(self, total_s: float, label: str) -> None:
        super().__init__()
        self.total_s, self.label = total_s, label

    def update(self, t: float) -> None:  # type: ignore[override]
        frac = t / self.total_s if self.total_s > 0 else 1.0
        wall = self.elapsed
        super().update(frac, f"{self.label}: t = {t:6.2f} / {self.total_s:.2f} s ",
                       f" {t / wall if wall > 0 else 0.0:5.1f}x real time")


def write_params(out_dir: Path, scenario, config: Configuration,
                 recorder_output: Path) -> dict[str, Path]:
    """Per-node ``--params-file`` YAMLs for this run of ``scenario``; returns node name -> file.

    Nodes get the scenario's vehicle (a merged file when it overrides parameters), control
    period and road friction where they take them, then the scenario's
    ``controller.params`` overrides (a mapping node name -> parameters).
    """
    from ftc_tools.configurations import check_node_params
    check_node_params(dict(scenario.controller_params or {}), str(scenario.source))
    params_dir = out_dir / "params"
    params_dir.mkdir(parents=True, exist_ok=True)
    vehicle = scenario.vehicle
    if scenario.vehicle_overrides:
        from dataclasses import asdict

        from ftc_common.vehicle import load_vehicle_params
        merged = asdict(load_vehicle_params(scenario.vehicle, scenario.vehicle_overrides))
        vehicle = str(params_dir / "vehicle.yaml")
        Path(vehicle).write_text(yaml.safe_dump(merged, sort_keys=False))
    from_scenario = {"vehicle": vehicle, "period": scenario.control_period_s, "mu_road": scenario.mu,
                     "scenario": str(scenario.source), "lane_width_m": scenario.lane_width_m}
    # the recorder and every controller node that takes the path measurement
    subscribers = 1 + sum(1 for spec in config.nodes if spec.name != "rear_steer_controller")
    per_node = {
        SIMULATOR.name: {"use_sim_time": False, "scenario": str(scenario.source),
                         "required_commands": list(config.required_commands),
                         "startup_subscribers": subscribers},
        RECORDER.name: {"use_sim_time": True, "output": str(recorder_output)},
    }
    overrides = dict(scenario.controller_params or {})
    for spec in config.nodes:
        values = {"use_sim_time": True, **{k: from_scenario[k] for k in spec.scenario_params}, **spec.params}
        values.update(dict(overrides.get(spec.name, {})))
        per_node[spec.name] = values
    # Write each node's complete parameter set (its config defaults, then this run's values),
    # so the run directory documents exactly what ran, whatever the defaults become later.
    from ftc_common.node_config import config_defaults
    for spec in (SIMULATOR, RECORDER, *config.nodes):
        per_node[spec.name] = {**config_defaults(spec.package, spec.config_file, spec.name),
                               **per_node[spec.name]}
    files = {}
    for name, values in per_node.items():
        files[name] = params_dir / f"{name}.yaml"
        files[name].write_text(yaml.safe_dump({name: {"ros__parameters": _plain(values)}}, sort_keys=False))
    return files


def _plain(value):
    """YAML-safe copy (tuples and read-only mappings from the scenario become lists and dicts)."""
    if isinstance(value, dict) or hasattr(value, "items"):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _graph(config: Configuration) -> list[NodeSpec]:
    """Start order: recorder, controllers, simulator last."""
    return [RECORDER, *config.nodes, SIMULATOR]


def run_multiprocess(config: Configuration, params: dict[str, Path], out_dir: Path,
                     duration_s: float, label: str) -> RunResult:
    """Each node in its own python process; logs in ``out_dir/logs/``."""
    import rclpy
    from rclpy.context import Context
    from diagnostic_msgs.msg import DiagnosticArray

    from ftc_common import topics
    from ftc_common.ros_io import make_executor, qos_for, seconds_from_time

    logs = out_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    procs: dict[str, subprocess.Popen] = {}
    wall0 = time.monotonic()
    context = Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    watcher = rclpy.create_node("ftc_run_progress", context=context)
    sim_t = [0.0]

    def on_diagnostics(msg) -> None:
        # The simulator reports its time once a simulated second; listening there instead of
        # on /clock keeps this process off the per-step critical path.
        for status in msg.status:
            if status.hardware_id == "vehicle_sim":
                sim_t[0] = max(sim_t[0], seconds_from_time(msg.header.stamp))

    watcher.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics,
                                qos_for(topics.DIAGNOSTICS))
    watch_exec = make_executor(context, "single")
    watch_exec.add_node(watcher)
    progress = Progress(duration_s, label)
    status, message = "complete", ""
    try:
        for spec in _graph(config):
            log = open(logs / f"{spec.name}.log", "w")
            # A session of its own: the terminal's Ctrl-C reaches only this process, which
            # then stops the children in order.
            procs[spec.name] = subprocess.Popen(
                [sys.executable, "-m", spec.module, "--ros-args", "--params-file", str(params[spec.name])],
                stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=os.environ.copy())
            log.close()
        sim = procs[SIMULATOR.name]
        while sim.poll() is None:
            watch_exec.spin_once(timeout_sec=0.1)
            progress.update(sim_t[0])
            # The recorder exits by itself (rc 0) once the simulator has announced the end.
            dead = [n for n, p in procs.items() if n != SIMULATOR.name and p.poll() is not None
                    and not (n == RECORDER.name and p.returncode == 0)]
            if dead:
                name = dead[0]
                status, message = "failed", f"node {name} exited early: {_tail(logs / f'{name}.log')}"
                break
        progress.update(sim_t[0])
        progress.finish()
        if status == "complete" and sim.returncode != 0:
            status, message = "failed", f"simulator exited with {sim.returncode}: {_tail(logs / 'vehicle_sim.log')}"
    except KeyboardInterrupt:
        progress.finish()
        status, message = "interrupted", "stopped by Ctrl-C; the bag holds the run up to here"
    finally:
        _stop(procs, recorder_wait_s=30.0 if status == "complete" else 10.0)
        watch_exec.shutdown()
        watcher.destroy_node()
        rclpy.shutdown(context=context)
    if status == "complete" and procs[RECORDER.name].returncode not in (0, None):
        status, message = "failed", f"recorder exited with {procs[RECORDER.name].returncode}: " \
                                    f"{_tail(logs / 'recorder.log')}"
    return RunResult(status, time.monotonic() - wall0, message)


def _stop(procs: dict[str, subprocess.Popen], recorder_wait_s: float) -> None:
    """Stop in order: simulator, controllers (SIGINT), then let the recorder finish the bag."""
    order = [SIMULATOR.name, *[n for n in procs if n not in (SIMULATOR.name, RECORDER.name)]]
    for name in order:
        proc = procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for name in order:
        _wait_or_kill(procs.get(name), 5.0)
    rec = procs.get(RECORDER.name)
    if rec is not None and rec.poll() is None:
        try:
            rec.wait(timeout=recorder_wait_s)   # it exits by itself once the run is over
        except subprocess.TimeoutExpired:
            rec.send_signal(signal.SIGINT)      # finalises the bag in its finally block
            _wait_or_kill(rec, 10.0)


def _wait_or_kill(proc: subprocess.Popen | None, timeout: float) -> None:
    if proc is None:
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _tail(path: Path, n: int = 5) -> str:
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    except OSError:
        return "(no log)"
    return " | ".join(lines[-n:]) or "(empty log)"


def run_in_process(config: Configuration, params: dict[str, Path], duration_s: float,
                   label: str, executor_kind: str = "events") -> RunResult:
    """Every node in this process on one executor (deterministic, easy to debug and test)."""
    import rclpy
    from rclpy.context import Context

    from ftc_common.ros_io import make_executor, overrides_from_yaml

    wall0 = time.monotonic()
    context = Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    nodes = {}
    status, message = "complete", ""
    progress = Progress(duration_s, label)
    executor = make_executor(context, executor_kind)
    try:
        for spec in _graph(config):
            cls = getattr(importlib.import_module(spec.module), spec.cls)
            nodes[spec.name] = cls(context=context,
                                   parameter_overrides=overrides_from_yaml(params[spec.name], spec.name))
            executor.add_node(nodes[spec.name])
        sim, recorder = nodes[SIMULATOR.name], nodes[RECORDER.name]
        while not (sim.done and recorder.finished):
            executor.spin_once(timeout_sec=0.05)
            progress.update(sim.sim.t)
        progress.finish()
    except KeyboardInterrupt:
        progress.finish()
        status, message = "interrupted", "stopped by Ctrl-C; the bag holds the run up to here"
    finally:
        published = {name: dict(getattr(node, "published", {})) for name, node in nodes.items()}
        if RECORDER.name in nodes:
            nodes[RECORDER.name].close()
        executor.shutdown()
        for node in nodes.values():
            node.destroy_node()
        rclpy.shutdown(context=context)
    return RunResult(status, time.monotonic() - wall0, message, published)
