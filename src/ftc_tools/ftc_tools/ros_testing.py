"""Test harness for your own integration tests: a scenario x configuration graph in-process.
ROS glue (rclpy), no algorithm.

``start_graph(scenario, configuration, out_dir)`` builds the same graph as ``scripts/ftc run
--in-process`` (recorder, the configuration's nodes, simulator; parameters from
:func:`ftc_tools.launcher.write_params`) on a private rclpy Context and a ROS domain no other
participant on this machine uses, with discovery kept on localhost. The simulator is held at
each lockstep period, so a test steps the closed loop period by period and reads any topic in
between. Installed as a pytest plugin (entry point ``pytest11: ftc``), it gives the fixture
``ftc_graph``: the same factory, bag in the test's ``tmp_path``, closed after the test::

    from ftc_common.ros_io import nanoseconds_from_time

    def test_my_observer(ftc_graph):
        graph = ftc_graph("steady_state_circle", "passive_ftc")
        graph.step(50)                                        # 50 control periods: t = 0.5 s
        estimate = graph.latest("/ftc/state_estimate")
        assert nanoseconds_from_time(estimate.header.stamp) == graph.time_ns
        assert abs(estimate.yaw_rate - graph.truth().yaw_rate) < 1e-3
        graph.inject_fault("motor_dead", "rear_left")         # from now on
        graph.run_until(1.0)
        assert graph.latest("/sensors/actuator_state").applied_torque.rear_left == 0.0
        assert graph.metrics()["max_abs_lateral_offset_m"] < 0.5   # runs to the end (20 s)

Outside pytest: ``with start_graph("steady_state_circle", "passive_ftc", out_dir) as graph:``.
``replace={"smc_controller": MyNode}`` runs your node class instead of one of ours; it is
constructed as ours are, ``MyNode(context=..., parameter_overrides=[...])`` (the node's
parameters from its params file), and must answer each period's inputs with outputs stamped
like them (the lockstep key), subscribing ``/sensors/path_measurement`` if ours does (the
simulator starts once its expected subscribers have matched). A subclass of a stage node (or
any node with ``self._matches = ftc_common.ros_io.MatchReporter(self)``) also reports its
matched endpoints, and the simulator then waits for them too (the start-up handshake).

After ``start_graph`` and after every ``step``/``run_until``, the graph has answered the
current sample: the simulator holds t_k with every required command for t_k received, and
``latest()`` holds the messages stamped t_k. Only ``run()`` and ``metrics()`` let it run free.
"""
from __future__ import annotations

import importlib
import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Graph", "Truth", "free_domain_id", "start_graph"]

# domain choice (shared with scripts/ftc run): ftc_common.domains
from ftc_common import discovery  # noqa: E402
from ftc_common.domains import DOMAIN_IDS, _bound_udp_ports, _claimed, free_domain_id  # noqa: E402,F401


@dataclass(frozen=True)
class Truth:
    """The simulator's ground truth at sample ``t``: the latest /ground_truth/odom and
    /ground_truth/path_measurement messages, and the states tests compare estimates with."""

    t: float                 # [s] sample time
    sideslip: float          # beta [rad] = atan2(vy, vx), body frame
    yaw_rate: float          # [rad/s]
    lateral_offset: float    # e [m], left of the path positive
    heading_error: float     # psi [rad]
    odom: Any                # nav_msgs/Odometry
    path: Any                # ftc_msgs/PathMeasurement


def _stamp_ns(msg: Any) -> int | None:
    """Nanoseconds of a message's header stamp (a Clock message's time); None without one."""
    from ftc_common.ros_io import nanoseconds_from_time
    if hasattr(msg, "header"):
        return nanoseconds_from_time(msg.header.stamp)
    if hasattr(msg, "clock"):
        return nanoseconds_from_time(msg.clock)
    return None


class Graph:
    """A running graph (see the module docstring); make one with :func:`start_graph`."""

    def __init__(self, scenario: str | Path, configuration: str, out_dir: str | Path, *,
                 replace: Mapping[str, type] | None = None, timeout_s: float = 30.0,
                 history: int = 200) -> None:
        from vehicle_sim.scenario import load_scenario

        from ftc_tools.configurations import configuration as find_configuration

        self.scenario = load_scenario(str(scenario))
        self.configuration = find_configuration(configuration)
        names = [spec.name for spec in self.configuration.nodes]
        unknown = sorted(set(replace or {}) - set(names))
        if unknown:
            raise ValueError(f"replace: {', '.join(unknown)} is not a node of {configuration}; "
                             f"its nodes: {', '.join(names)}")
        self.out_dir = Path(out_dir)
        self.bag = self.out_dir / "bag"
        self.timeout_s = timeout_s
        self.nodes: dict[str, Any] = {}
        self.domain_id: int | None = None
        self._replace = dict(replace or {})
        self._history = history
        self._messages: dict[str, deque] = {}
        self._stamps: dict[str, int] = {}
        self._target_k = 0
        self._held = False
        self._metrics: dict | None = None
        self._closed = False
        self._context = self._executor = self._listener = None
        self._wall0 = time.monotonic()
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    # ---- building ----------------------------------------------------------------------
    def _start(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter import Parameter

        from ftc_common.ros_io import make_executor, overrides_from_yaml
        from ftc_tools.configurations import SIMULATOR
        from ftc_tools.launcher import graph_nodes, write_params

        params = write_params(self.out_dir, self.scenario, self.configuration, self.bag)
        self.domain_id = free_domain_id()
        _claimed.add(self.domain_id)
        self._context = Context()
        # on this machine only: as the environment says if that is local already (scripts/
        # env.sh's loopback profile, which Fast DDS reads once per process, at its first
        # participant), else LOCALHOST for this graph's rcl_init (read there only)
        saved = os.environ.get(discovery.RANGE_ENV)
        if not discovery.is_local():
            os.environ[discovery.RANGE_ENV] = "LOCALHOST"
        try:
            rclpy.init(context=self._context, domain_id=self.domain_id,
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        finally:
            if saved is None:
                os.environ.pop(discovery.RANGE_ENV, None)
            else:
                os.environ[discovery.RANGE_ENV] = saved
        self._executor = make_executor(self._context)
        self._listener = self._make_listener()
        for spec in graph_nodes(self.configuration):
            cls = self._replace.get(spec.name) or getattr(importlib.import_module(spec.module), spec.cls)
            overrides = overrides_from_yaml(params[spec.name], spec.name)
            if spec is SIMULATOR:   # the listener subscribes the path measurement too
                overrides = [Parameter(p.name, value=p.value + 1) if p.name == "startup_subscribers"
                             else p for p in overrides]
                # a node of yours is waited for at the start only if it reports its matches
                # (ftc_common.ros_io.MatchReporter), as the stage nodes do
                silent = {n for n, node in self.nodes.items() if not hasattr(node, "_matches")}
                overrides = [Parameter(p.name, value=[n for n in p.value if n not in silent] or [""])
                             if p.name == "startup_nodes" else p for p in overrides]
            self.nodes[spec.name] = cls(context=self._context, parameter_overrides=overrides)
            self._executor.add_node(self.nodes[spec.name])
        self._gate(self.nodes[SIMULATOR.name])
        self._spin_until(lambda: self._held or self.done, "the graph did not start")
        self._settle()

    def _make_listener(self):
        from rclpy.node import Node

        from ftc_common import topics
        from ftc_common.ros_io import message_class, qos_for

        node = Node("ftc_testing_listener", context=self._context)
        for topic, type_name in topics.TOPIC_TYPES.items():
            self._messages[topic] = deque(maxlen=self._history)
            node.create_subscription(message_class(type_name), topic,
                                     lambda msg, t=topic: self._on_message(t, msg), qos_for(topic))
        self._executor.add_node(node)
        return node

    def _on_message(self, topic: str, msg: Any) -> None:
        self._messages[topic].append(msg)
        stamp = _stamp_ns(msg)
        if stamp is not None:
            self._stamps[topic] = max(stamp, self._stamps.get(topic, stamp))

    def _gate(self, sim) -> None:
        """Hold the simulator at sample ``_target_k``: its ``_advance`` (called once a period's
        commands are in, or on its command timeout) waits for :meth:`_release` there."""
        self._sim_advance = sim._advance

        def gated() -> None:
            if sim.sim.k >= self._target_k:
                self._held = True
            else:
                self._sim_advance()
        sim._advance = gated

    def _release(self) -> None:
        if self._held:
            self._held = False
            self.sim.waiting_since = time.monotonic()   # held wall time is no command timeout
            self._sim_advance()

    # ---- spinning ----------------------------------------------------------------------
    def _spin_until(self, done: Callable[[], bool], what: str) -> None:
        """Spin until ``done()``; TimeoutError when the simulator makes no progress for timeout_s."""
        self._check_open()
        k, since = self.sim.sim.k, time.monotonic()
        while not done():
            if self._held:   # spinning while held (a service call): no command timeout either
                self.sim.waiting_since = time.monotonic()
            self._executor.spin_once(timeout_sec=0.05)
            if self.sim.sim.k != k:
                k, since = self.sim.sim.k, time.monotonic()
            elif time.monotonic() - since > self.timeout_s:
                raise TimeoutError(f"{what}: the simulator stayed at t = {self.time:.3f} s "
                                   f"({self.sim.state}) for {self.timeout_s} s of wall time")

    def _settle(self, wait_s: float = 1.0) -> None:
        """Spin until the listener has sample t_k of every topic that had t_k-1 (and of the
        simulator's samples and the commands), so ``latest()`` is of this period."""
        from ftc_common import topics
        from vehicle_sim import sim_io

        now = self.time_ns
        previous = now - round(self.period * 1e9)
        expected = {t for t, _ in sim_io.SAMPLE_TOPICS} | {
            t for t, name in sim_io.COMMAND_TOPICS.items() if name in self.sim.required}
        expected |= {t for t, s in self._stamps.items() if s >= previous}
        # not every period: statuses, latched topics, TF (at the simulator's tf_rate_hz)
        expected -= {topics.DIAGNOSTICS, topics.TF, *topics.LATCHED}
        end = time.monotonic() + wait_s
        while time.monotonic() < end and any(self._stamps.get(t, -1) < now for t in expected):
            if self._held:      # held here: no command timeout
                self.sim.waiting_since = time.monotonic()
            self._executor.spin_once(timeout_sec=0.01)

    # ---- public API --------------------------------------------------------------------
    @property
    def sim(self):
        """The simulator node (:class:`vehicle_sim.simulator_node.SimulatorNode`)."""
        return self.nodes["vehicle_sim"]

    @property
    def period(self) -> float:
        """Control period [s] of the scenario."""
        return self.scenario.control_period_s

    @property
    def time(self) -> float:
        """Simulator time [s] of the current sample."""
        return self.sim.sim.t

    @property
    def time_ns(self) -> int:
        """Simulator time [ns], what the current messages' header stamps carry."""
        return self.sim.t_ns

    @property
    def done(self) -> bool:
        """True once the simulator has published its last sample."""
        return self.sim.done

    def step(self, periods: int = 1) -> float:
        """Advance ``periods`` lockstep periods (fewer at the end of the run); returns the time.

        A node that does not answer a period costs the simulator's ``command_timeout_s``
        (5 s wall), after which it holds the last command (``graph.sim.counters['timeouts']``).
        """
        self._check_open()
        if self.done:
            raise RuntimeError(f"the run is over (t = {self.time:.3f} s); nothing left to step")
        self._target_k = min(self.sim.sim.k + max(1, int(periods)), self.sim.sim.n_steps)
        return self._advance_to_target()

    def run_until(self, t: float) -> float:
        """Advance to the first sample at or after ``t`` seconds (the run's end at most)."""
        self._check_open()
        k = min(math.ceil(t / self.period - 1e-9), self.sim.sim.n_steps)
        if k > self.sim.sim.k:
            self._target_k = k
            self._advance_to_target()
        return self.time

    def _advance_to_target(self) -> float:
        target = self._target_k
        self._release()
        self._spin_until(lambda: self.sim.sim.k >= target and (self._held or self.done),
                         f"stepping to t = {target * self.period:.3f} s")
        self._settle()
        return self.time

    def run(self) -> None:
        """Run free to the end of the scenario, until the recorder has the whole run."""
        self._check_open()
        recorder = self.nodes["recorder"]
        self._target_k = math.inf
        self._release()
        self._spin_until(lambda: self.done and recorder.finished, "running to the end")

    def latest(self, topic: str) -> Any:
        """The newest message received on ``topic`` (None before the first)."""
        return self._history_of(topic)[-1] if self._history_of(topic) else None

    def messages(self, topic: str) -> list:
        """The last ``history`` messages received on ``topic``, oldest first."""
        return list(self._history_of(topic))

    def _history_of(self, topic: str) -> deque:
        if topic not in self._messages:
            raise ValueError(f"unknown topic {topic!r}; topics: {', '.join(self._messages)}")
        return self._messages[topic]

    def truth(self) -> Truth:
        """The ground truth of the current sample."""
        from ftc_common import topics
        odom = self.latest(topics.GROUND_TRUTH_ODOM)
        path = self.latest(topics.GROUND_TRUTH_PATH_MEASUREMENT)
        twist = odom.twist.twist
        return Truth(t=_stamp_ns(odom) * 1e-9, sideslip=math.atan2(twist.linear.y, twist.linear.x),
                     yaw_rate=twist.angular.z, lateral_offset=path.lateral_offset,
                     heading_error=path.heading_error, odom=odom, path=path)

    def inject_fault(self, kind: str, target: str, magnitude: float = 0.0, *, frequency: float = 0.0,
                     delay: float = 0.0, duration: float = 0.0) -> str:
        """Schedule a fault through the simulator's InjectFault service (arguments as in
        ftc_msgs/srv/InjectFault: ``delay`` and ``duration`` in sim seconds, 0 = now / for
        ever); returns the simulator's answer, ValueError with its reason when refused."""
        from ftc_msgs.srv import InjectFault

        from ftc_common import topics

        self._check_open()
        client = self._listener.create_client(InjectFault, topics.FAULT_INJECT_SERVICE)
        try:
            self._spin_until(client.service_is_ready, "the inject_fault service did not appear")
            future = client.call_async(InjectFault.Request(
                kind=kind, target=target, magnitude=float(magnitude), frequency=float(frequency),
                delay=float(delay), duration=float(duration)))
            self._spin_until(future.done, "the inject_fault service did not answer")
        finally:
            self._listener.destroy_client(client)
        response = future.result()
        if not response.accepted:
            raise ValueError(f"fault refused: {response.message}")
        return response.message

    def metrics(self) -> dict:
        """Run to the end, close the bag and return its metrics.json content
        (:func:`ftc_tools.run_metrics.metrics_from_bag`)."""
        if self._metrics is None:
            self._check_open()
            from ftc_tools.run_metrics import metrics_from_bag
            self.run()
            self.nodes["recorder"].close()
            self._metrics = metrics_from_bag(self.bag, self.scenario, self.configuration.name,
                                             time.monotonic() - self._wall0)
        return self._metrics

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the graph is closed")

    def close(self) -> None:
        """Close the bag, destroy the nodes, shut the context down (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        import rclpy
        try:
            recorder = self.nodes.get("recorder")
            if recorder is not None:
                recorder.close()
        finally:
            if self._executor is not None:
                self._executor.shutdown()
            for node in [*self.nodes.values(), self._listener]:
                if node is not None:
                    node.destroy_node()
            if self._context is not None and self._context.ok():
                rclpy.shutdown(context=self._context)
            _claimed.discard(self.domain_id)

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_graph(scenario: str | Path, configuration: str, out_dir: str | Path, *,
                replace: Mapping[str, type] | None = None, timeout_s: float = 30.0,
                history: int = 200) -> Graph:
    """Start ``configuration`` (e.g. 'passive_ftc') on ``scenario`` (a shipped name or a YAML
    path), params and bag under ``out_dir`` (the bag directory must not exist yet), and
    return it held at t = 0 with the first sample answered.

    ``replace``: node name -> your node class; ``timeout_s``: wall seconds without simulator
    progress before TimeoutError; ``history``: messages kept per topic for ``messages()``.
    """
    return Graph(scenario, configuration, out_dir, replace=replace, timeout_s=timeout_s,
                 history=history)


try:
    import pytest
except ImportError:   # the harness works without pytest; the fixture needs it
    pytest = None

if pytest is not None:
    __all__.append("ftc_graph")

    @pytest.fixture
    def ftc_graph(tmp_path: Path) -> Iterator[Callable[..., Graph]]:
        """Factory ``ftc_graph(scenario, configuration, **start_graph_kwargs)`` -> a started
        :class:`Graph` with params and bag in ``tmp_path``; every graph is closed after the test."""
        graphs: list[Graph] = []

        def start(scenario: str | Path, configuration: str, **kwargs: Any) -> Graph:
            out = tmp_path / f"ftc_graph{len(graphs)}"
            graphs.append(start_graph(scenario, configuration, out, **kwargs))
            return graphs[-1]

        try:
            yield start
        finally:
            for graph in reversed(graphs):
                graph.close()
