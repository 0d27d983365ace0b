"""Start a run's node graph: separate processes (default) or all nodes in this process.

Both ways read the same per-node parameter files (written to ``DIR/params/``), so a run is
wired once. The simulator starts last and waits until its subscribers have matched; the run
ends when the simulator has published its last sample and the recorder has closed the bag.
Ctrl-C stops the graph in order (simulator, controllers, then the recorder, which finalises
the bag), so nothing recorded is lost.

Node processes never outlive the launching process, however it ends (even SIGKILL): each
gets SIGTERM from the kernel when its parent dies (Linux ``PR_SET_PDEATHSIG``, set between
fork and exec), and ``FTC_PARENT_PID`` in its environment, which the nodes' ``main()`` also
watch (elsewhere). ``FTC_RUN_ID`` in every node's environment names the run it belongs to.
A node that dies during the run fails the run, named with its signal or exit code.
"""
from __future__ import annotations

import importlib
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from ftc_tools.progress import ProgressLine

from ftc_tools.configurations import GATE, RECORDER, SIMULATOR, Configuration, NodeSpec


@dataclass
class RunResult:
    """What happened: ``status`` is ``complete``, ``interrupted`` or ``failed`` (with ``message``)."""

    status: str
    wall_time_s: float
    message: str = ""
    published: dict | None = None   # in-process only: per-node publish counts


class Progress(ProgressLine):
    """``label: t = 1.20 / 12.00 s [###   ] 10.3x real time`` (ftc_tools.progress.ProgressLine)."""

    #: wall s between redraws (the run loops call update far more often)
    REDRAW_S = 0.1

    def __init__(self, total_s: float, label: str) -> None:
        super().__init__()
        self.total_s, self.label = total_s, label
        self._drawn = -1.0

    def update(self, t: float) -> None:  # type: ignore[override]
        now = time.monotonic()
        if now - self._drawn < self.REDRAW_S and t < self.total_s:
            return
        self._drawn = now
        wall = self.elapsed
        if not math.isfinite(self.total_s):      # no end known (the vehicle's time, --no-sim)
            super().update(0.0, f"{self.label}: vehicle time t = {t:6.2f} s ", "")
            return
        frac = t / self.total_s if self.total_s > 0 else 1.0
        super().update(frac, f"{self.label}: t = {t:6.2f} / {self.total_s:.2f} s ",
                       f" {t / wall if wall > 0 else 0.0:5.1f}x real time")


def write_params(out_dir: Path, scenario, config: Configuration,
                 recorder_output: Path, execution: str = "lockstep") -> dict[str, Path]:
    """Per-node ``--params-file`` YAMLs for this run of ``scenario``; returns node name -> file.

    Nodes get the scenario's vehicle (a merged file when it overrides parameters), control
    period and road friction where they take them, the simulator the scenario's timing (mode
    and realtime rate; ``dataclasses.replace`` the scenario to override), then the scenario's
    ``controller.params`` overrides (a mapping node name -> parameters). Every stage also gets
    its execution parameters (:class:`ftc_common.stage_spec.StageExecution`: ``execution``,
    the control period as ``timed_period_s``, ``max_input_age_s``). ``DIR/scenario.yaml``
    is a copy of the scenario file.
    """
    from ftc_tools.configurations import check_node_params
    check_node_params(dict(scenario.controller_params or {}), str(scenario.source))
    params_dir = out_dir / "params"
    params_dir.mkdir(parents=True, exist_ok=True)
    # The scenario travels with the run: its file's bytes as loaded, DIR/scenario.yaml (the
    # recorder also puts the text in the bag), so the run can be re-scored anywhere later.
    copy, source = out_dir / "scenario.yaml", Path(scenario.source)
    if source.is_file() and not (copy.exists() and copy.samefile(source)):
        copy.write_bytes(source.read_bytes())
    vehicle = scenario.vehicle
    if scenario.vehicle_overrides:
        from dataclasses import asdict

        from ftc_common.vehicle import load_vehicle_params
        merged = asdict(load_vehicle_params(scenario.vehicle, scenario.vehicle_overrides))
        vehicle = str(params_dir / "vehicle.yaml")
        Path(vehicle).write_text(yaml.safe_dump(merged, sort_keys=False))
    from_scenario = {"vehicle": vehicle, "period": scenario.control_period_s, "mu_road": scenario.mu,
                     "lane_width_m": scenario.lane_width_m, "reference_speed": float(scenario.speed),
                     "actuator_model_dt": float(scenario.plant_dt_s)}
    from ftc_common import topics
    from ftc_tools.configurations import stage_specs
    specs = stage_specs()
    # the recorder and every controller node that takes the sensed odometry
    subscribers = 1 + sum(1 for spec in config.nodes
                          if any(i.topic == topics.SENSED_ODOM for i in specs[spec.name].inputs))
    per_node = {
        SIMULATOR.name: {"use_sim_time": False, "scenario": str(scenario.source),
                         "required_commands": list(config.required_commands),
                         "startup_subscribers": subscribers,
                         # the recorder, every controller and the gate report their matches
                         # before the start
                         "startup_nodes": [spec.name for spec in (RECORDER, *config.nodes, GATE)],
                         "mode": scenario.mode, "realtime_rate": float(scenario.realtime_rate)},
        RECORDER.name: {"use_sim_time": True, "output": str(recorder_output)},
    }
    per_node[GATE.name] = {
        "use_sim_time": True, "vehicle": vehicle, "period": scenario.control_period_s,
        "required_commands": list(config.required_commands),
        # each stage's first output is its heartbeat (the gate names the silent ones)
        "heartbeats": ",".join(f"{spec.name}={specs[spec.name].outputs[0].topic}"
                               for spec in config.nodes)}
    overrides = dict(scenario.controller_params or {})
    per_node[GATE.name].update(dict(overrides.get(GATE.name, {})))
    if execution not in ("lockstep", "timed"):
        raise ValueError(f"execution {execution!r}: allowed values are lockstep, timed")
    from ftc_common.node_config import config_defaults
    timed = {**config_defaults("ftc_common", "stage_execution.yaml", "stage_execution"),
             "execution": execution, "timed_period_s": float(scenario.control_period_s)}
    for spec in config.nodes:
        values = {"use_sim_time": True, **{k: from_scenario[k] for k in spec.scenario_params}, **spec.params}
        values.update(dict(overrides.get(spec.name, {})))
        per_node[spec.name] = values
    # Write each node's complete parameter set (its config defaults, then this run's values),
    # so the run directory documents exactly what ran, whatever the defaults become later.
    for spec in (SIMULATOR, RECORDER, GATE, *config.nodes):
        per_node[spec.name] = {**config_defaults(spec.package, spec.config_file, spec.name),
                               **per_node[spec.name]}
    for spec in config.nodes:
        per_node[spec.name].update(timed)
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


def graph_nodes(config: Configuration) -> list[NodeSpec]:
    """Every node of a run of ``config``, in start order: recorder, controllers, the command
    gate, simulator last."""
    return [RECORDER, *config.nodes, GATE, SIMULATOR]


#: how ``run_multiprocess`` puts the nodes into processes (``scripts/ftc run --processes``)
GROUPINGS = ("grouped", "per-node")
CONTROLLERS = "controllers"


@dataclass(frozen=True)
class Process:
    """One node process of a run: a node's own ``main()``, or a container of several nodes
    (:mod:`ftc_common.container_node`) reading each node's parameter file."""

    name: str
    nodes: tuple[NodeSpec, ...]

    def command(self, params: dict[str, Path]) -> list[str]:
        if len(self.nodes) == 1:
            return [sys.executable, "-m", self.nodes[0].module, "--ros-args",
                    "--params-file", str(params[self.nodes[0].name])]
        files = [arg for spec in self.nodes for arg in ("--params-file", str(params[spec.name]))]
        return [sys.executable, "-m", "ftc_common.container_node", "--name", self.name,
                *(f"{spec.module}:{spec.cls}" for spec in self.nodes), "--ros-args", *files]

    def describe(self) -> str:
        """``node observer`` / ``process controllers (nodes observer, smc_controller)``."""
        if len(self.nodes) == 1:
            return f"node {self.nodes[0].name}"
        return f"process {self.name} (nodes {', '.join(spec.name for spec in self.nodes)})"


def processes(config: Configuration, grouping: str = "grouped", simulator: bool = True) -> list[Process]:
    """The run's processes in start order (recorder, controllers, simulator last): with
    ``grouped`` the controller stages and the command gate share one process (messages between
    them stay in it, which is where the latency of a period is spent), with ``per-node`` each
    node has its own."""
    if grouping not in GROUPINGS:
        raise ValueError(f"grouping {grouping!r}: allowed values are {', '.join(GROUPINGS)}")
    if grouping == "grouped":
        middle = [Process(CONTROLLERS, (*config.nodes, GATE))]
    else:
        middle = [Process(spec.name, (spec,)) for spec in (*config.nodes, GATE)]
    sim = [Process(SIMULATOR.name, (SIMULATOR,))] if simulator else []
    return [Process(RECORDER.name, (RECORDER,)), *middle, *sim]


#: environment of every node process: the run it belongs to and the process that started it
RUN_ID_ENV, PARENT_PID_ENV = "FTC_RUN_ID", "FTC_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int):
    """preexec_fn: in the child, ask the kernel for SIGTERM when the parent dies (Linux; a
    no-op elsewhere), and exit at once if the parent has already gone (the fork-prctl race)."""
    libc = None
    if sys.platform.startswith("linux"):
        import ctypes
        try:
            libc = ctypes.CDLL(None, use_errno=True)
        except OSError:
            libc = None

    def preexec() -> None:
        if libc is not None:
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:
            os._exit(1)
    return preexec


def node_environment(run_id: str) -> dict[str, str]:
    """The environment of a node process of run ``run_id`` (this process's, plus the markers)."""
    env = os.environ.copy()
    env[RUN_ID_ENV] = run_id
    # a node process that crashes in C (SIGSEGV, SIGABRT) writes its Python stack to its log,
    # whose tail the run's failure message quotes
    env.setdefault("PYTHONFAULTHANDLER", "1")
    env[PARENT_PID_ENV] = str(os.getpid())
    return env


def describe_exit(returncode: int | None) -> str:
    """``was killed by SIGKILL`` / ``exited with 3`` / ``is still running``."""
    if returncode is None:
        return "is still running"
    if returncode < 0:
        try:
            return f"was killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"was killed by signal {-returncode}"
    return f"exited with {returncode}"


class _CtrlC:
    """Ctrl-C as KeyboardInterrupt, also when it lands inside rclpy's C++ code: the launcher
    keeps Python's SIGINT handler (rclpy's own is off, SignalHandlerOptions.NO), and a
    KeyboardInterrupt raised while pybind11 converts a taken message surfaces as
    ``RuntimeError: Unable to convert call argument ...`` (seen once under load: a traceback
    and exit 1 instead of the interrupted run). :meth:`spin_once` turns that back into
    KeyboardInterrupt when a SIGINT has arrived. A SIGINT that is ignored (a background job)
    stays ignored."""

    def __init__(self) -> None:
        self.seen = False
        self._previous = None

    def __enter__(self) -> "_CtrlC":
        import threading
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def _on_sigint(self, signum, frame) -> None:
        self.seen = True
        raise KeyboardInterrupt

    def spin_once(self, spin, *args, **kwargs) -> None:
        """``spin(*args, **kwargs)`` (an executor's spin_once or spin_until_future_complete)."""
        try:
            spin(*args, **kwargs)
        except RuntimeError:
            if self.seen:
                raise KeyboardInterrupt from None
            raise


def run_multiprocess(config: Configuration, params: dict[str, Path], out_dir: Path,
                     duration_s: float, label: str, run_id: str | None = None,
                     grouping: str = "grouped", simulator: bool = True,
                     local_delivery: bool = True) -> RunResult:
    """The graph in separate python processes (:func:`processes`: the controllers in one by
    default, ``grouping="per-node"`` one per node); a log per process in ``out_dir/logs/``,
    ``out_dir/logs/pids.txt`` lists ``node pid`` per node; ``run_id`` (default: from the pid
    and time) marks the processes' environment (``FTC_RUN_ID``).

    ``simulator=False`` (``scripts/ftc run --no-sim``) starts the controller graph and the
    recorder only, for a vehicle (or another simulator, or a replayed bag) on the domain: the
    run ends when the vehicle announces its end (``/vehicle_sim/done``) and the recorder has
    every topic up to it, or on Ctrl-C. ``local_delivery``: a container hands stage outputs
    to its own nodes directly (:mod:`ftc_common.local_delivery`; lockstep runs on the
    simulator: see :func:`local_delivery_for`)."""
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
    watcher = watch_exec = None
    sim_t = [0.0]

    def on_diagnostics(msg) -> None:
        # The simulator reports its time once a simulated second; listening there instead of
        # on /clock keeps this process off the per-step critical path. Without one, the
        # stages' periodic statuses (also once a simulated second) tell the vehicle's time.
        for status in msg.status:
            if status.hardware_id == "vehicle_sim" or not simulator:
                sim_t[0] = max(sim_t[0], seconds_from_time(msg.header.stamp))

    progress = Progress(duration_s, label)
    status, message = "complete", ""
    run_id = run_id or f"{os.getpid()}-{time.time_ns()}"
    env = node_environment(run_id)
    if not local_delivery:
        env.setdefault("FTC_LOCAL_DELIVERY", "0")
    preexec = _die_with_parent(os.getpid())

    groups = {proc.name: proc for proc in processes(config, grouping, simulator)}

    def dead_nodes() -> list[str]:
        # The recorder exits by itself (rc 0) once the simulator has announced the end.
        return [n for n, p in procs.items() if n != SIMULATOR.name and p.poll() is not None
                and not (n == RECORDER.name and p.returncode == 0)]

    def ended() -> bool:
        if simulator:
            return procs[SIMULATOR.name].poll() is not None
        return procs[RECORDER.name].poll() is not None     # it had the vehicle's whole run

    def died(name: str) -> str:
        return f"{groups[name].describe()} {describe_exit(procs[name].returncode)}: " \
               f"{_tail(logs / f'{name}.log')}"

    try:
        with open(logs / "pids.txt", "w") as pids:
            for group in groups.values():
                log = open(logs / f"{group.name}.log", "w")
                # A session of its own: the terminal's Ctrl-C reaches only this process, which
                # then stops the children in order; the kernel stops them if this one dies.
                procs[group.name] = subprocess.Popen(
                    group.command(params), stdout=log, stderr=subprocess.STDOUT,
                    start_new_session=True, env=env, preexec_fn=preexec)
                log.close()
                for spec in group.nodes:
                    pids.write(f"{spec.name} {procs[group.name].pid}\n")
                pids.flush()
        # rclpy (and its DDS threads) only once every child has been forked: preexec_fn is
        # not safe in a process with threads
        rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        watcher = rclpy.create_node("ftc_run_progress", context=context)
        watcher.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics,
                                    qos_for(topics.DIAGNOSTICS))
        watch_exec = make_executor(context, "single")
        watch_exec.add_node(watcher)
        sim = procs[SIMULATOR.name] if simulator else procs[RECORDER.name]
        with _CtrlC() as ctrl_c:
            while not ended():
                ctrl_c.spin_once(watch_exec.spin_once, timeout_sec=0.1)
                progress.update(sim_t[0])
                dead = dead_nodes()
                if dead:
                    status, message = "failed", died(dead[0])
                    break
        progress.update(sim_t[0])
        progress.finish()
        if status == "complete" and sim.returncode != 0:
            # a node that died first is the cause (the simulator then stops for want of commands)
            dead = dead_nodes()
            status, message = "failed", died(dead[0]) if dead else \
                f"simulator {describe_exit(sim.returncode)}: {_tail(logs / 'vehicle_sim.log')}"
    except KeyboardInterrupt:
        progress.finish()
        status, message = "interrupted", "stopped by Ctrl-C; the bag holds the run up to here"
    finally:
        # a failed run has no end to wait for: the recorder closes the bag at once
        try:
            _stop(procs, recorder_wait_s={"complete": 30.0, "interrupted": 10.0}.get(status, 0.0))
        except KeyboardInterrupt:       # a second Ctrl-C while stopping: stop at once
            for proc in procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            if status == "complete":
                status, message = "interrupted", "stopped by Ctrl-C while the graph was stopping"
        if watch_exec is not None:
            watch_exec.shutdown()
        if watcher is not None:
            watcher.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
    if status == "complete" and procs[RECORDER.name].returncode not in (0, None):
        status, message = "failed", f"recorder {describe_exit(procs[RECORDER.name].returncode)}: " \
                                    f"{_tail(logs / 'recorder.log')}"
    return RunResult(status, time.monotonic() - wall0, message)


def run_graph(scenario, config: Configuration, out_dir: Path, label: str, in_process: bool = False,
              grouping: str = "grouped") -> RunResult:
    """One run of ``scenario`` with ``config`` into ``out_dir`` (parameter files, bag
    ``out_dir/bag``, logs): in this process or in separate ones (``grouping``)."""
    params = write_params(out_dir, scenario, config, out_dir / "bag")
    local = local_delivery_for(scenario)
    if in_process:
        return run_in_process(config, params, scenario.duration_s, label, local_delivery=local)
    return run_multiprocess(config, params, out_dir, scenario.duration_s, label, grouping=grouping,
                            local_delivery=local)


def local_delivery_for(scenario) -> bool:
    """Whether a run of ``scenario`` on the simulator hands stage outputs over inside a
    process: in lockstep (the stepping's latency per period: +30-65 % stepping measured); not
    on the wall clock, where it was measured worse (bench_realtime on 2026-12-25: 286 missed
    periods in 20 s and a 5.4 ms median latency against 83 and 2.2 ms through the middleware;
    not understood yet), nor without a simulator."""
    return scenario.mode == "lockstep"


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
            if recorder_wait_s <= 0.0:
                raise subprocess.TimeoutExpired(rec.args, 0.0)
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
                   label: str, executor_kind: str = "events",
                   local_delivery: bool = True) -> RunResult:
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
        for spec in graph_nodes(config):
            cls = getattr(importlib.import_module(spec.module), spec.cls)
            nodes[spec.name] = cls(context=context,
                                   parameter_overrides=overrides_from_yaml(params[spec.name], spec.name))
            executor.add_node(nodes[spec.name])
        from ftc_common import local_delivery as handover
        if local_delivery and handover.enabled():   # stage -> stage inside the process
            handover.link(list(nodes.values()))
        sim, recorder = nodes[SIMULATOR.name], nodes[RECORDER.name]
        from rclpy.task import Future
        _never = Future()
        with _CtrlC() as ctrl_c:
            while not (sim.done and recorder.finished):
                ctrl_c.spin_once(executor.spin_until_future_complete, _never, timeout_sec=0.05)
                progress.update(sim.sim.t)
                if getattr(sim, "refusal", ""):      # another graph on this domain (simulator_node)
                    status, message = "failed", f"simulator refused to start: {sim.refusal}"
                    break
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
