"""Simulator node: closes the loop around :class:`vehicle_sim.simulation.Simulation`.

What it publishes is what a vehicle gives (sensed odometry, IMU, actuator feedback, the
reference path once, transient local) plus its ground truth for metrics
(``/ground_truth/*``, TF); the path-relative errors the controllers read come from the path
tracker (``ftc_controller.path_tracker``), which rebuilds the path from its poses.

Lockstep mode (default): publish /clock and every sensor topic for sample t_k, wait until each
required command stamped t_k has arrived, then integrate [t_k, t_k+1] and publish t_k+1. Runs
are deterministic and as fast as the graph answers. A command that has not arrived within
``command_timeout_s`` of wall time is held at its last value and reported on /diagnostics, as
is a command with a NaN/inf (never integrated).

Real-time mode advances on a wall timer instead (one period per ``period / realtime_rate``
wall s), with whatever commands arrived, after ``realtime_warmup_periods`` stepped in lockstep
(the graph's first calls are not a deadline; their latencies are kept all the same). A period whose required commands (stamped t_k) are
not all in when its tick comes is *missed*: counted, reported on /diagnostics (WARN, naming
the command) and integrated with the last commands; a command that arrives after its period
ended is *late*: counted and reported with its lateness, and applied if it is still the newest
of its kind. Every command's latency, from the publication of its sample to its arrival here
(wall clock, measured in this process), is kept; the last diagnostic of the run carries the
counts and each command's latency median, p99 and max (``scripts/ftc run`` puts them in
metrics.json under ``timing``).

Faults come from the scenario, from the InjectFault service and from the /faults/inject
topic; each transition is a FaultEvent.
"""
from __future__ import annotations

import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ftc_msgs.msg import FaultEvent
from ftc_msgs.srv import InjectFault
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Header

from ftc_common import topics
from ftc_common.ros_io import (LogThrottle, ParamSpec, declare_from_config, message_class,
                               nanoseconds_from_time, qos_for, seconds_from_time, spin_until,
                               time_from_seconds)
from ftc_common.vehicle import wheel_positions
from vehicle_sim import sim_io
from vehicle_sim.faults import FaultSpec
from vehicle_sim.plant import PlantInputs
from vehicle_sim.scenario import ScenarioError, load_scenario
from vehicle_sim.simulation import Simulation, StepOutputs

COMMANDS = ("front_steer", "rear_steer", "wheel_torques")
DIAG_NAME = "vehicle_sim: simulator"


PARAMS = {
    "scenario": ParamSpec("scenario name (shipped in vehicle_sim/scenarios) or YAML path"),
    "mode": ParamSpec("lockstep: step when the period's commands are in; realtime: wall timer",
                      choices=("lockstep", "realtime")),
    "required_commands": ParamSpec(f"commands that must arrive each lockstep period; subset of {list(COMMANDS)}"),
    "command_timeout_s": ParamSpec("wall s to wait for a period's commands before holding the last ones",
                                   0.001, 600.0),
    "startup_subscribers": ParamSpec("start once this many subscribers match the sensed odometry", 0, 64),
    "startup_nodes": ParamSpec("nodes whose match reports (/ftc/graph_matches) must cover the graph "
                               "before the start; [''] = none"),
    "startup_timeout_s": ParamSpec("wall s to wait for the graph at startup, then start anyway", 0.0, 600.0),
    "realtime_rate": ParamSpec("realtime mode: sim seconds per wall second", 0.01, 1000.0),
    "realtime_warmup_periods": ParamSpec("realtime mode: periods stepped in lockstep first, while "
                                         "the graph makes its first calls", 0, 1000),
    "tf_rate_hz": ParamSpec("sim Hz of the TF transforms (for viewers; 0 = none, >= the control "
                            "rate = every sample)", 0.0, 10000.0),
}


class SimulatorNode(Node):
    """The plant of a scenario as a ROS node (see module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("vehicle_sim", **kwargs)
        p = self._declare_parameters()
        self.scenario = load_scenario(p["scenario"])
        self.sim = Simulation(self.scenario, project_sensed=False)
        self.sim.warm()     # numba compiles at the first call: not inside the first sample
        self.mode = p["mode"]
        self.required = tuple(p["required_commands"])
        self.command_timeout_s = p["command_timeout_s"]
        self.startup_subscribers = p["startup_subscribers"]
        self.startup_timeout_s = p["startup_timeout_s"]
        self.startup_nodes = tuple(n for n in p["startup_nodes"] if n)
        #: node -> its latest match report (ftc_common.ros_io.MatchReporter)
        self.match_reports: dict[str, dict] = {}
        from std_msgs.msg import String
        self.create_subscription(String, topics.GRAPH_MATCHES, self._on_matches, qos_for(topics.GRAPH_MATCHES))
        # TF is for viewers, not the loop: every n-th sample (0: never)
        rate = p["tf_rate_hz"]
        self.tf_every = max(1, round(1.0 / (rate * self.sim.period))) if rate > 0 else 0

        published = (*(t for t, _ in sim_io.SAMPLE_TOPICS), topics.TF, topics.TF_STATIC,
                     topics.REFERENCE_PATH, topics.FAULT_EVENTS, topics.DIAGNOSTICS, topics.SIM_DONE)
        self.pub = {name: self.create_publisher(message_class(topics.TOPIC_TYPES[name]), name,
                                                qos_for(name)) for name in published}
        self.published = {name: 0 for name in self.pub}
        for topic in sim_io.COMMAND_TOPICS:
            self.create_subscription(message_class(topics.TOPIC_TYPES[topic]), topic,
                                     lambda msg, t=topic: self._on_command(t, msg), qos_for(topic))
        self._cmd_subs = {s.topic_name: s for s in self.subscriptions}
        self.create_subscription(FaultEvent, topics.FAULT_INJECT, self._on_inject_topic,
                                 qos_for(topics.FAULT_INJECT))
        self.create_service(InjectFault, topics.FAULT_INJECT_SERVICE, self._on_inject_service)

        self.inputs = PlantInputs()
        self.received: set[str] = set()
        self.counters = {"timeouts": 0, "nan_commands": 0, "late_commands": 0, "missed_periods": 0}
        self._log = LogThrottle(self.get_logger())
        #: wall time (time.monotonic) at which each recent sample k went out
        self._sample_wall: dict[int, float] = {}
        #: command name -> latencies [s] from its sample's publication to its arrival
        self.latencies: dict[str, list[float]] = {name: [] for name in COMMANDS}
        #: command name -> stamp [ns] of the newest one applied (realtime: no going back)
        self._applied_ns: dict[str, int] = {}
        self._period_ns = int(round(self.sim.period * 1e9))
        self.state = "starting"
        self.stepping_wall_s = 0.0
        self._ready_since: float | None = None
        self._last_message = ""
        self.wall_start = time.monotonic()
        self.waiting_since = self.wall_start
        self._last_diag_k = -1
        self._problem = ""
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.02, self._watchdog, clock=steady)
        self._rate = p["realtime_rate"]
        self.warmup_periods = p["realtime_warmup_periods"] if self.mode == "realtime" else 0
        self._make_messages()
        self._publish_static_tf()
        self._publish_reference_path()
        for spec in self.scenario.faults:
            self._publish_fault_event(spec, active=False)

    # ---- parameters --------------------------------------------------------------------
    def _declare_parameters(self) -> dict:
        p = declare_from_config(self, "vehicle_sim", "simulator.yaml", PARAMS)
        bad = [c for c in p["required_commands"] if c not in COMMANDS]
        if bad:
            raise ValueError(f"parameter required_commands has {bad}: allowed values are {list(COMMANDS)}")
        return p

    # ---- stepping ----------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.state == "done"

    @property
    def t_ns(self) -> int:
        return int(round(self.sim.t * 1e9))

    def _graph_ready(self) -> bool:
        """True once the graph is there: ``startup_subscribers`` matched on the sensed
        odometry, a publisher of every required command, and every endpoint the ROS graph
        shows on this node's topics matched with it (each publisher with every discovered
        subscriber of its topic, each command subscription with every discovered publisher,
        and nothing matched that the graph does not show yet), so no node that reads or writes
        a topic of the loop misses the first sample. What is missing is kept in
        ``_startup_gap`` (named if the start times out)."""
        gaps = []
        odom_subs = self.pub[topics.SENSED_ODOM].get_subscription_count()
        if odom_subs < self.startup_subscribers:
            gaps.append(f"{odom_subs} of {self.startup_subscribers} subscribers on {topics.SENSED_ODOM}")
        wanted = {name: topic for topic, name in sim_io.COMMAND_TOPICS.items()}
        gaps += [f"no publisher on {wanted[c]}" for c in self.required
                 if self._cmd_subs[wanted[c]].get_publisher_count() == 0]
        # both ways: an endpoint matched but not yet in the ROS graph (its node's discovery
        # info still on the way) would hide another graph from _other_graph
        for topic, pub in self.pub.items():
            seen, matched = self.count_subscribers(topic), pub.get_subscription_count()
            if matched != seen:
                gaps.append(f"{topic}: {matched} of {seen} subscribers matched")
        for topic, sub in self._cmd_subs.items():
            seen, matched = self.count_publishers(topic), sub.get_publisher_count()
            if matched != seen:
                gaps.append(f"{topic}: {matched} of {seen} publishers matched")
        gaps += self._nodes_gaps()
        self._startup_gap = "; ".join(gaps)
        return not gaps

    def _on_matches(self, msg) -> None:
        import json
        try:
            report = json.loads(msg.data)
            self.match_reports[str(report["node"])] = report
        except (ValueError, KeyError, TypeError):
            pass                      # not a report of ours: nothing to wait for

    def _nodes_gaps(self) -> list[str]:
        """What keeps the ``startup_nodes`` from being ready: a node that has not reported, or
        an endpoint of its that has matched fewer endpoints than the ROS graph shows on its
        topic (its first message would not reach them all)."""
        gaps = []
        for name in self.startup_nodes:
            report = self.match_reports.get(name)
            if report is None:
                gaps.append(f"no match report from {name}")
                continue
            for topic, matched in report.get("publishers", {}).items():
                seen = self.count_subscribers(topic)
                if matched < seen:
                    gaps.append(f"{name}: {topic} matched {matched} of {seen} subscribers")
            for topic, matched in report.get("subscriptions", {}).items():
                seen = self.count_publishers(topic)
                if matched < seen:
                    gaps.append(f"{name}: {topic} matched {matched} of {seen} publishers")
        # and from this side: every reported reader of a topic published here matched by this
        # node's writer (the ROS graph may not show a reader yet whose node has reported it)
        reports = [self.match_reports[n] for n in self.startup_nodes if n in self.match_reports]
        for topic, pub in self.pub.items():
            readers = sum(1 for r in reports if topic in r.get("subscriptions", {}))
            if pub.get_subscription_count() < readers:
                gaps.append(f"{topic}: {pub.get_subscription_count()} of {readers} reported "
                            "subscribers matched")
        for topic, sub in self._cmd_subs.items():
            writers = sum(1 for r in reports if topic in r.get("publishers", {}))
            if sub.get_publisher_count() < writers:
                gaps.append(f"{topic}: {sub.get_publisher_count()} of {writers} reported "
                            "publishers matched")
        return gaps

    def _other_graph(self) -> str:
        """Why another graph shares this ROS domain (one sentence), or "": a second publisher
        of this node's sensor topics (another simulator), or a command topic published by
        more than one node (told apart by DDS participant, as two graphs' nodes share names)."""
        domain = self.context.get_domain_id()
        verb = "not starting" if self.state == "starting" else f"stopped at t = {self.sim.t:.2f} s"
        advice = (f"on ROS domain {domain}; {verb} (stop that graph, or run this one on "
                  "another domain: scripts/ftc run --domain N)")
        for topic, _ in sim_io.SAMPLE_TOPICS:
            if topic.startswith(("/sensors/", "/ground_truth/")) and self.count_publishers(topic) > 1:
                return f"another simulator already publishes {topic} {advice}"
        # the vehicle's command topics (one gate per graph) and the controllers' (one graph's
        # controllers per topic)
        for topic in (*sim_io.COMMAND_TOPICS, *sim_io.CONTROLLER_COMMAND_TOPICS):
            writers = {(tuple(info.endpoint_gid[:12]), info.node_namespace, info.node_name)
                       for info in self.get_publishers_info_by_topic(topic)}
            if len(writers) > 1:
                nodes = ", ".join(sorted(name for _, _, name in writers))
                return (f"{topic} has publishers in {len(writers)} nodes ({nodes}), so another "
                        f"graph's controllers are here {advice}")
        return ""

    #: wall s after the start during which another graph found on the domain still stops the
    #: run (DDS discovery of a participant can come seconds after the graph's own matched)
    RECHECK_S = 5.0

    def _start(self) -> None:
        self.refusal = self._other_graph()
        if self.refusal:
            self.state = "refused"     # main() reports it and exits 2; nothing was published
            return
        self.state = "running"
        self.wall_start = time.monotonic()
        self._recheck_timer = self.create_timer(0.25, self._recheck_other_graph,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.mode == "realtime" and not self.warmup_periods:
            self._start_wall_clock()
        self._publish_outputs(self.sim.outputs())

    def _start_wall_clock(self) -> None:
        """Realtime: from now on a tick ends each period, the first one period from now."""
        self._realtime_timer = self.create_timer(self.sim.period / self._rate, self._realtime_tick,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def lockstep_now(self) -> bool:
        """True while the simulator waits for each period's commands: lockstep mode, and the
        warm-up periods of realtime mode."""
        return self.mode == "lockstep" or self.sim.k < self.warmup_periods

    def _recheck_other_graph(self) -> None:
        """The start check, repeated for RECHECK_S after the start: another graph discovered
        late stops the run (state refused: commands are ignored, main() exits 2)."""
        if self.state != "running" or time.monotonic() - self.wall_start > self.RECHECK_S:
            self._recheck_timer.cancel()
            return
        self.refusal = self._other_graph()
        if self.refusal:
            self.state = "refused"
            self._recheck_timer.cancel()

    def _watchdog(self) -> None:
        now = time.monotonic()
        if self.state == "starting":
            if self._graph_ready():
                # Every endpoint seen is matched; give endpoints still being discovered a
                # moment too before the first sample goes out.
                if self._ready_since is None:
                    self._ready_since = now
                elif now - self._ready_since >= 0.2:
                    self._start()
            else:
                self._ready_since = None
                if now - self.wall_start > self.startup_timeout_s:
                    self._diagnose(DiagnosticStatus.WARN, f"graph incomplete at startup "
                                   f"({self._startup_gap}); starting anyway")
                    self._start()
        elif self.state == "running" and self.lockstep_now:
            if now - self.waiting_since > self.command_timeout_s:
                missing = sorted(set(self.required) - self.received)
                self.counters["timeouts"] += 1
                self._diagnose(DiagnosticStatus.WARN,
                               f"no {', '.join(missing)} command for t={self.sim.t:.3f} s within "
                               f"{self.command_timeout_s} s; holding the last one")
                self._advance()

    def _realtime_tick(self) -> None:
        if self.state != "running":
            return
        missing = sorted(set(self.required) - self.received)
        if missing:
            self.counters["missed_periods"] += 1
            self._diagnose(DiagnosticStatus.WARN,
                           f"missed period t={self.sim.t:.3f} s: no {', '.join(missing)} command by "
                           f"its end ({self.sim.period / self._rate * 1e3:.1f} ms wall after the "
                           "sample); integrating with the last one", persists=False)
        self._advance()

    def _advance(self) -> None:
        for transition in self.sim.step(self.inputs):
            self._publish_fault_event(transition.spec, transition.active)
        self.received.clear()
        self._publish_outputs(self.sim.outputs())
        if self.sim.finished:
            self.state = "done"
            self.stepping_wall_s = time.monotonic() - self.wall_start
            self._diagnose(DiagnosticStatus.OK,
                           f"run complete: {self.sim.k} steps in {self.stepping_wall_s:.2f} s wall "
                           f"({self.sim.t / max(self.stepping_wall_s, 1e-9):.1f}x real time)",
                           values=self.latency_values())
            self.get_logger().info(self._last_message)
            self._publish(topics.SIM_DONE, Header(stamp=time_from_seconds(self.sim.t), frame_id="map"))

    # ---- commands ----------------------------------------------------------------------
    def _on_command(self, topic: str, msg) -> None:
        """A command callback (sim_io.apply_command sets the plant inputs it carries)."""
        name = sim_io.COMMAND_TOPICS[topic]
        if self._accept(name, msg.header.stamp) and not sim_io.apply_command(self.inputs, topic, msg):
            self.counters["nan_commands"] += 1
            self._diagnose(DiagnosticStatus.WARN,
                           f"non-finite {name} command at t={seconds_from_time(msg.header.stamp):.3f} s "
                           "ignored; holding the last valid one")
        self._maybe_advance()

    def _accept(self, name: str, stamp) -> bool:
        """Bookkeeping shared by the command callbacks; True if the command may be applied."""
        if self.state != "running":
            return False
        stamp_ns = nanoseconds_from_time(stamp)
        if self.mode == "realtime":
            k, now = round(stamp_ns / self._period_ns), time.monotonic()
            if k in self._sample_wall:
                self.latencies[name].append(now - self._sample_wall[k])
            if not self.lockstep_now:
                return self._accept_realtime(name, stamp_ns, k, now)
        if name in self.required and stamp_ns != self.t_ns:
            self.counters["late_commands"] += 1
            return False
        self.received.add(name)
        return True

    def _accept_realtime(self, name: str, stamp_ns: int, k: int, now: float) -> bool:
        """Realtime: count and report a command of sample ``k`` that came (at wall ``now``)
        after its period ended (late); apply only the newest command of each kind."""
        if stamp_ns < self.t_ns:
            self.counters["late_commands"] += 1
            end = self._sample_wall.get(k + 1)
            lateness_ms = (now - end) * 1e3 if end is not None else math.nan
            said = f"{lateness_ms:.2f} ms" if end is not None else "more than a period"
            self._diagnose(DiagnosticStatus.WARN, f"late {name} command for t={stamp_ns * 1e-9:.3f} s: "
                           f"arrived {said} after its period ended", persists=False,
                           values=(("late_command", name), ("lateness_ms", f"{lateness_ms:.3f}")))
        elif stamp_ns == self.t_ns:
            self.received.add(name)
        if stamp_ns <= self._applied_ns.get(name, -1):
            return False
        self._applied_ns[name] = stamp_ns
        return True

    def _maybe_advance(self) -> None:
        if self.lockstep_now and self.state == "running" and self.received.issuperset(self.required):
            self._advance()
            if self.mode == "realtime" and self.sim.k == self.warmup_periods:
                self._start_wall_clock()

    # ---- faults ------------------------------------------------------------------------
    def _inject(self, kind: str, target: str, magnitude: float, frequency: float,
                onset: float, end: float | None) -> FaultSpec:
        spec = FaultSpec(kind=kind, target=target, magnitude=magnitude, onset_s=onset, end_s=end,
                         frequency_hz=frequency)
        self.sim.inject(spec)
        self._publish_fault_event(spec, active=False)
        return spec

    def _on_inject_service(self, request, response):
        try:
            # NaN compares False with every bound: without these checks a NaN delay read as
            # "now" and a NaN (or negative) duration as "until the end of the run"
            for name, value, meaning in (("delay", request.delay, "0 = at the next step"),
                                         ("duration", request.duration, "0 = until the end of the run")):
                if not (math.isfinite(value) and value >= 0.0):
                    raise ValueError(f"{name} {value!r} is not allowed; allowed: a finite number of "
                                     f"seconds >= 0 ({meaning})")
            onset = self.sim.t + request.delay
            end = onset + request.duration if request.duration > 0.0 else None
            spec = self._inject(request.kind, request.target, request.magnitude, request.frequency, onset, end)
        except ValueError as err:
            response.accepted, response.message = False, str(err)
            self.get_logger().warning(f"fault injection refused: {err}")
        else:
            response.accepted, response.message = True, f"{spec.kind} on {spec.target} from t={onset:.3f} s"
        return response

    def _on_inject_topic(self, msg: FaultEvent) -> None:
        try:
            onset, end = seconds_from_time(msg.onset), seconds_from_time(msg.end)
            for name, value in (("onset", onset), ("end", end)):
                if not (math.isfinite(value) and value >= 0.0):   # a Time's sec is signed
                    raise ValueError(f"{name} {value!r} s is not allowed; allowed: a sim time >= 0 s"
                                     f"{' (0 = never)' if name == 'end' else ''}")
            self._inject(msg.kind, msg.target, msg.magnitude, msg.frequency,
                         max(onset, self.sim.t), end if end > 0.0 else None)
        except ValueError as err:
            # one WARN: a refusal is an event, not a state of the run (see _diagnose)
            self._diagnose(DiagnosticStatus.WARN, f"fault injection refused: {err}", persists=False)

    # ---- publishing --------------------------------------------------------------------
    def _publish(self, topic: str, msg) -> None:
        self.pub[topic].publish(msg)
        self.published[topic] += 1

    def _publish_outputs(self, out: StepOutputs) -> None:
        # Message objects are reused (rclpy serialises on publish), filled by sim_io (the same
        # code fills the headless runner's stand-ins), in sim_io.SAMPLE_TOPICS order.
        stamp = time_from_seconds(out.t)
        sim_io.fill_sample(self._sample_msgs, out, stamp)
        for topic, msg in self._sample_msgs.items():
            self._publish(topic, msg)
        if self.mode == "realtime":
            # (the lockstep warm-up's too: the first wall-clock period's late commands need it)
            self._sample_wall[out.k] = time.monotonic()
            self._sample_wall.pop(out.k - 100, None)
        # TF after the sample (the controllers' inputs are out): for viewers, not the loop
        if self.tf_every and out.k % self.tf_every == 0:
            sim_io.fill_tf(self._tf_msgs, out, stamp)
            for msg in self._tf_msgs:
                self._publish(topics.TF, msg)
        self.waiting_since = time.monotonic()
        if out.k - self._last_diag_k >= 100:  # once a simulated second at 10 ms
            self._diagnose(DiagnosticStatus.OK if not self._problem else DiagnosticStatus.WARN,
                           self._problem or f"{self.state}, {self.mode}")

    def _make_messages(self) -> None:
        self._sample_msgs = {}
        for topic, frame_id in sim_io.SAMPLE_TOPICS:
            msg = message_class(topics.TOPIC_TYPES[topic])()
            if topic != topics.CLOCK:
                msg.header.frame_id = frame_id
            if topic in sim_io.ODOM_CHILD_FRAMES:
                msg.child_frame_id = sim_io.ODOM_CHILD_FRAMES[topic]
            self._sample_msgs[topic] = msg
        self._tf_msgs = self._transforms(topics.TF, sim_io.TF_FRAMES)

    @staticmethod
    def _transforms(topic: str, frames) -> list:
        """One TransformStamped of ``topic``'s type per (parent, child) of ``frames``."""
        cls = message_class(topics.TOPIC_TYPES[topic])
        msgs = []
        for parent, child in frames:
            msg = cls()
            msg.header.frame_id, msg.child_frame_id = parent, child
            msgs.append(msg)
        return msgs

    def _publish_static_tf(self) -> None:
        x, y = wheel_positions(self.sim.vehicle)
        msgs = sim_io.fill_static_tf(self._transforms(topics.TF_STATIC, sim_io.TF_STATIC_FRAMES),
                                     time_from_seconds(self.sim.t), zip(x.tolist(), y.tolist()))
        for msg in msgs:
            self._publish(topics.TF_STATIC, msg)

    def _publish_reference_path(self) -> None:
        """The scenario's path, once (transient local), as its knots (sim_io.fill_reference_path):
        the path tracker and the rear-steer controller rebuild it from these poses."""
        msg = PathMsg()
        msg.header.stamp = time_from_seconds(self.sim.t)
        self._publish(topics.REFERENCE_PATH, sim_io.fill_reference_path(msg, self.sim.path, PoseStamped))

    def _publish_fault_event(self, spec: FaultSpec, active: bool) -> None:
        msg = FaultEvent(kind=spec.kind, target=spec.target, magnitude=float(spec.magnitude),
                         frequency=float(spec.frequency_hz), active=active)
        msg.header.stamp = time_from_seconds(self.sim.t)
        msg.onset = time_from_seconds(spec.onset_s)
        msg.end = time_from_seconds(spec.end_s) if spec.end_s is not None else time_from_seconds(0.0)
        self._publish(topics.FAULT_EVENTS, msg)

    def latency_values(self) -> list[tuple[str, str]]:
        """``latency_ms_<command>``: "median p99 max count" of the run's command latencies
        (realtime mode; nothing in lockstep, where latency is not what the run is about)."""
        import numpy as np

        out = []
        for name, values in self.latencies.items():
            if values:
                ms = np.asarray(values) * 1e3
                out.append((f"latency_ms_{name}", f"{np.median(ms):.3f} {np.percentile(ms, 99):.3f} "
                                                  f"{ms.max():.3f} {ms.size}"))
        return out

    def _diagnose(self, level: bytes, message: str, persists: bool = True,
                  values: tuple | list = ()) -> None:
        """Publish one status. A WARN that ``persists`` (a held command: the plant runs on an
        old input) becomes the periodic status until the end of the run; one that does not (a
        refused injection, nothing changed) is reported once and the periodic status stays
        as it was."""
        if level != DiagnosticStatus.OK:
            if persists:
                self._problem = message
            self._log("warning", message)
        self._last_message = message
        status = DiagnosticStatus(level=level, name=DIAG_NAME, message=message, hardware_id="vehicle_sim")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("t", f"{self.sim.t:.3f}"), ("step", self.sim.k), ("mode", self.mode),
            ("active_faults", ",".join(f.kind for f in self.sim.plant.active_faults()) or "none"),
            ("stepping_wall_s", f"{self.stepping_wall_s:.4f}"), *self.counters.items(), *values)]
        array = DiagnosticArray(status=[status])
        array.header.stamp = time_from_seconds(self.sim.t)
        self._publish(topics.DIAGNOSTICS, array)
        self._last_diag_k = self.sim.k


def main(args: list[str] | None = None) -> int:
    """Run the simulator node. Refuses (exit 2, one sentence) to start beside another graph on
    the domain. Started by ``scripts/ftc run`` (``FTC_PARENT_PID`` in the environment), it
    stops as on SIGTERM once that parent has gone, however it died (Linux parent-death
    signal, and a check of the parent pid twice a second)."""

    from ftc_common.parent_watch import follow_parent, watch_parent
    if not follow_parent("vehicle_sim"):
        return 1
    rclpy.init(args=args)
    watch_parent()
    node = None
    try:
        node = SimulatorNode()
        spin_until(node, lambda: node.done or node.state == "refused", linger_s=0.5)
        if node.state == "refused":
            print(f"vehicle_sim: {node.refusal}", file=sys.stderr)
            return 2
        return 0
    except (ScenarioError, ValueError) as err:
        print(f"vehicle_sim: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
