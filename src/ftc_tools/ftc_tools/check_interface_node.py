"""``scripts/ftc check-interface``: does a live vehicle publish what the controller stack reads?
ROS glue (rclpy); the checks are ftc_common.plausibility's.

Joins a running ROS graph (any domain: ``--domain`` or ``ROS_DOMAIN_ID``), listens for a few
seconds to every vehicle-side topic a controller configuration reads, and says per topic:

* ``ok``;
* ``missing``: no publisher, or publishers but no message in the window (the detail says
  when their QoS cannot match the stack's subscription, e.g. a BEST_EFFORT sensor stream:
  the stack subscribes RELIABLE, :func:`ftc_common.ros_io.qos_for`);
* ``wrong type``: a publisher's type (``get_publishers_info_by_topic``) is not the one of
  :data:`ftc_common.topics.TOPIC_TYPES`;
* ``out of range``: a field the configuration reads left its physical range; the ranges and
  their reasons are :data:`ftc_common.plausibility.BOUNDS`, the fields each stage reads
  :data:`ftc_common.plausibility.READS`, checked with the stages' own
  :func:`~ftc_common.plausibility.compile_checks` / :func:`~ftc_common.plausibility.violations`
  (so ``out of range`` here is exactly what a stage would refuse and hold on), plus the
  speed the command gate reads of ``/sensors/odom`` (:data:`GATE_READS`);
* ``rate``: the wall-clock rate of messages with distinct header stamps (after a short
  warm-up, :data:`WARMUP_S`; a least-squares slope, ``_Listener.rate_hz``) is below
  :data:`RATE_LOW` or above :data:`RATE_HIGH` times 1/period; fewer than two distinct
  stamps arrived; the stream fell silent for more than :data:`SILENCE_S`; or the median step
  between stamps is not the period within :data:`STAMP_STEP_TOL` (the stages key their
  lockstep on the stamps and take the period from their step, ``ftc_common.stage_node``).

A topic with several problems gets the first of wrong type, missing, out of range, rate as
its status; the detail names every one.

The reference path (``/reference/path``, published once, transient local) is judged whole:
``ok`` when the stages can rebuild a path from its poses (:mod:`ftc_common.reference_path`),
``out of range`` naming the pose when they cannot, ``missing`` when none came; it has no rate.

The topics (:func:`required_topics`) are the vehicle's (:data:`vehicle_sim.sim_io.SENSOR_TOPICS`)
and the latched inputs (the reference path) that the configuration's stage specs read (``ftc_tools.configurations``; with each stage's
default parameters for conditional inputs), plus ``/sensors/odom``, the command gate's tick
(``ftc_controller/command_gate_node.py``), which every configuration runs.

Discovery: ``scripts/env.sh`` keeps ROS on this machine (:mod:`ftc_common.discovery`); to check
a vehicle on another host, export ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` first.
"""
from __future__ import annotations

import argparse
import math
import operator
import os
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ftc_common import discovery, topics

#: wall rate below this fraction of 1/period: ``rate``
RATE_LOW = 0.8
#: ... or above this multiple of it (1 / RATE_LOW): the stages would run faster than the
#: period they integrate with
RATE_HIGH = 1.25
#: the rate is measured from the first arrival this long after the first one (at most
#: WARMUP_FRACTION of the window): a RELIABLE writer that matched the checker before the
#: checker matched it repairs the samples of that gap in one burst on arrival (measured on
#: localhost: ~0.1-0.15 s of samples at once, +10 % on a 1.5 s window without the warm-up)
WARMUP_S = 0.5
WARMUP_FRACTION = 0.25
#: a stream without a new stamp for longer than this (and SILENCE_PERIODS periods), between
#: its first arrival and the window's end, stalled or stopped: ``rate`` (the slope of
#: _Listener.rate_hz alone would not see a stream that stops; ~0.15 s stalls were measured
#: on a loaded 2-core machine)
SILENCE_S = 0.5
SILENCE_PERIODS = 5
#: median step of the distinct header stamps off the period by more than this fraction: ``rate``
STAMP_STEP_TOL = 0.2
#: what the command gate reads of its tick besides the stamp: the speed, hypot(vx, vy), for
#: its safe command (ftc_controller/command_gate_node.py, CommandGateNode._on_tick); no stage
#: spec declares it, so it is listed here (bounds: plausibility.BOUNDS["nav_msgs/msg/Odometry"])
GATE_READS: dict[str, tuple[str, ...]] = {
    topics.SENSED_ODOM: ("twist.twist.linear.x", "twist.twist.linear.y"),
}
STATUSES = ("ok", "missing", "wrong type", "out of range", "rate")


@dataclass(frozen=True)
class TopicResult:
    """One topic's verdict: ``status`` one of :data:`STATUSES`; ``rate_hz`` the measured wall
    rate of distinct stamps (None when fewer than two arrived); ``detail`` the reason (field,
    value and range; publishers' types; counts)."""

    topic: str
    type: str
    status: str
    rate_hz: float | None
    detail: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# --- what a configuration reads ----------------------------------------------------------------

def _stage_reads(configuration: str):
    """(spec, params) of every stage of ``configuration``; params: the stage's config-YAML
    defaults with the configuration's overrides (scenario parameters do not decide inputs)."""
    from ftc_common.node_config import config_defaults

    from ftc_tools.configurations import configuration as get_configuration, stage_specs

    config = get_configuration(configuration)       # ValueError naming the available ones
    specs = stage_specs()
    out = []
    for node in config.nodes:
        spec = specs.get(node.name)
        if spec is None:
            continue
        params = {**config_defaults(spec.package, spec.config_file, spec.name), **node.params}
        out.append((spec, params))
    return out


def required_topics(configuration: str) -> dict[str, str]:
    """Topic -> ROS type of the vehicle's topics (``vehicle_sim.sim_io.SENSOR_TOPICS``) that
    ``configuration``'s stages and the command gate read, in SENSOR_TOPICS order
    (ValueError: unknown configuration)."""
    from vehicle_sim.sim_io import SENSOR_TOPICS

    read = set(GATE_READS)
    latched: dict[str, None] = {}
    for spec, params in _stage_reads(configuration):
        read.update(i.topic for i in (*spec.current(params), *spec.previous(params)))
        latched.update((i.topic, None) for i in spec.latched(params))
    return {**{t: topics.TOPIC_TYPES[t] for t in SENSOR_TOPICS if t in read},
            **{t: topics.TOPIC_TYPES[t] for t in latched}}


def plausibility_checks(configuration: str) -> dict[str, Any]:
    """Topic -> :data:`ftc_common.plausibility.Checks` of the fields ``configuration``'s
    stages (:func:`~ftc_common.plausibility.compile_checks`) and the gate (:data:`GATE_READS`)
    read of each required topic, every field once; run with ``violations(checks, {topic: msg})``."""
    from ftc_common.plausibility import BOUNDS, compile_checks

    required = required_topics(configuration)
    fields: dict[str, dict[str, tuple]] = {t: {} for t in required}
    for spec, params in _stage_reads(configuration):
        for _key, topic, checks in compile_checks(spec, params):
            if topic in fields:
                for check in checks:
                    fields[topic].setdefault(check[0], check)
    for topic, paths in GATE_READS.items():
        for path in paths:
            b = BOUNDS[topics.TOPIC_TYPES[topic]][path]
            fields[topic].setdefault(path, (path, operator.attrgetter(path), b.lo, b.hi, b.size, b))
    return {t: ((t, t, tuple(f.values())),) for t, f in fields.items()}


# --- listening -----------------------------------------------------------------------------

class _Listener:
    """Counts one topic's messages and their distinct stamps, and keeps its first refusal."""

    def __init__(self, topic: str, checks: Any, clock=time.monotonic) -> None:
        from ftc_common.plausibility import violations

        self.topic, self.checks, self._violations, self._clock = topic, checks, violations, clock
        self.count = 0
        self.stamps: list[int] = []            # distinct stamps [ns], in arrival order
        self.arrivals: list[float] = []        # their monotonic arrival times [s]
        self._seen: set[int] = set()
        self.n_bad = 0
        self.first_bad = None                  # plausibility.Violation
        self.last = None                       # a latched topic's newest message

    def __call__(self, msg: Any) -> None:
        now = self._clock()
        self.count += 1
        if self.topic in topics.LATCHED:     # published once: judged whole (_latched_verdict)
            self.last = msg
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp not in self._seen:
            self._seen.add(stamp)
            self.stamps.append(stamp)
            self.arrivals.append(now)
        bad = self._violations(self.checks, {self.topic: msg})
        if bad:
            self.n_bad += 1
            if self.first_bad is None:
                self.first_bad = bad[0]

    def rate_hz(self, warmup_s: float = 0.0) -> float | None:
        """Distinct stamps per wall second: the least-squares slope of their count against
        their arrival times, from the first arrival ``warmup_s`` after the first one (all
        arrivals when fewer than three are that late); None with fewer than two.

        A slope, not (count - 1) / (last - first): that quotient is off by the delivery
        jitter at the two ends of the span (measured here: ~0.14 s with both cores busy, so
        +-11 % on a 1.5 s window), where the slope over every arrival was within 2.2 %."""
        late = [t for t in self.arrivals if t >= self.arrivals[0] + warmup_s] if self.arrivals else []
        times = late if len(late) >= 3 else self.arrivals
        n = len(times)
        if n < 2:
            return None
        mean_t, mean_i = sum(times) / n, (n - 1) / 2
        var = sum((t - mean_t) ** 2 for t in times)
        if var <= 0.0:
            return None
        return sum((t - mean_t) * (i - mean_i) for i, t in enumerate(times)) / var

    def longest_silence(self, window_end: float) -> tuple[float, bool]:
        """The longest wall time without a new stamp from the first arrival to ``window_end``
        [s], and whether it is the window's tail (the stream stopped)."""
        times = [*self.arrivals, window_end]
        gaps = [b - a for a, b in zip(times, times[1:])]
        if not gaps:
            return 0.0, False
        longest = max(gaps)
        return longest, gaps[-1] == longest

    def stamp_step_s(self) -> float | None:
        ordered = sorted(self.stamps)
        steps = [b - a for a, b in zip(ordered, ordered[1:])]
        return statistics.median(steps) * 1e-9 if steps else None


def _qos_mismatch(topic: str, infos: Sequence[Any]) -> str:
    """Why the publishers' QoS cannot match the stack's subscription of ``topic`` ('' if it can)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from ftc_common.ros_io import qos_for

    want = qos_for(topic)
    said = []
    for info in infos:
        q = info.qos_profile
        if want.reliability == ReliabilityPolicy.RELIABLE and q.reliability == ReliabilityPolicy.BEST_EFFORT:
            said.append("a publisher is BEST_EFFORT, the stack subscribes RELIABLE")
        if (want.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and q.durability == DurabilityPolicy.VOLATILE):
            said.append("a publisher is VOLATILE, the stack subscribes TRANSIENT_LOCAL")
    return "; ".join(dict.fromkeys(said))


def _verdict(topic: str, type_name: str, listener: _Listener, infos: dict[str, Any],
             duration_s: float, period_s: float, window_end: float) -> TopicResult:
    """The :class:`TopicResult` of one topic from what was heard and the publishers seen
    (endpoint gid -> TopicEndpointInfo) in the window ending at ``window_end`` (monotonic)."""
    rate = listener.rate_hz(min(WARMUP_S, WARMUP_FRACTION * duration_s))
    pub_types = [i.topic_type for i in infos.values()]
    wrong = sorted({t for t in pub_types if t != type_name})
    if wrong:
        right = sum(t == type_name for t in pub_types)
        also = f"; {right} publisher(s) of the right type too" if right else ""
        return TopicResult(topic, type_name, "wrong type", rate,
                           f"published as {', '.join(wrong)}, expected {type_name}{also}")
    if listener.count == 0:
        if not infos:
            return TopicResult(topic, type_name, "missing", None, "no publisher")
        why = _qos_mismatch(topic, list(infos.values()))
        return TopicResult(topic, type_name, "missing", None,
                           f"{len(infos)} publisher(s), no message in {duration_s:g} s"
                           + (f" ({why})" if why else ""))
    if topic in topics.LATCHED:
        return _latched_verdict(topic, type_name, listener)
    expected = 1.0 / period_s
    problems = []
    if rate is None:
        problems.append(f"{len(listener.stamps)} distinct stamp(s) in {listener.count} message(s)"
                        if len(listener.stamps) < 2 else
                        f"all {len(listener.stamps)} distinct stamps arrived at once")
    else:
        if rate < RATE_LOW * expected:
            problems.append(f"{rate:.1f} Hz < {RATE_LOW:g} x {expected:g} Hz")
        elif rate > RATE_HIGH * expected:
            problems.append(f"{rate:.1f} Hz > {RATE_HIGH:g} x {expected:g} Hz")
        silence, tail = listener.longest_silence(window_end)
        if silence > max(SILENCE_S, SILENCE_PERIODS * period_s):
            problems.append(f"silent for the last {silence:.2f} s" if tail else
                            f"a {silence:.2f} s gap")
        step = listener.stamp_step_s()
        if step is not None and abs(step - period_s) > STAMP_STEP_TOL * period_s:
            problems.append(f"stamps step {step:.4g} s, period {period_s:g} s")
    notes = []
    if listener.count > len(listener.stamps):
        notes.append(f"{listener.count - len(listener.stamps)} of {listener.count} messages "
                     "repeat a stamp")
    if listener.first_bad is not None:
        bad = listener.first_bad
        detail = (f"{bad.field}={bad.value!r} outside {bad.bound.text()} "
                  f"({listener.n_bad} of {listener.count} messages)")
        return TopicResult(topic, type_name, "out of range", rate, "; ".join([detail, *problems, *notes]))
    if problems:
        return TopicResult(topic, type_name, "rate", rate, "; ".join([*problems, *notes]))
    return TopicResult(topic, type_name, "ok", rate,
                       "; ".join([f"{listener.count} messages", *notes]))


def _latched_verdict(topic: str, type_name: str, listener: _Listener) -> TopicResult:
    """A once-published topic (the reference path): ok when its newest message can be
    followed (ftc_common.reference_path: the stages rebuild the path from it); no rate."""
    from ftc_common.reference_path import PathFromPosesError, path_from_message

    msg = listener.last
    if topic != topics.REFERENCE_PATH:
        return TopicResult(topic, type_name, "ok", None, f"{listener.count} message(s)")
    try:
        path = path_from_message(msg)
    except PathFromPosesError as err:
        return TopicResult(topic, type_name, "out of range", None, f"cannot be followed: {err}")
    frame = msg.header.frame_id
    return TopicResult(topic, type_name, "ok", None,
                       f"{len(msg.poses)} poses, {path.length:.1f} m, frame {frame or '(empty)'}; "
                       "published once (transient local): no rate")


def check(configuration: str, duration_s: float = 5.0, period_s: float = 0.01, context=None,
          domain_id: int | None = None) -> list[TopicResult]:
    """Listen ``duration_s`` wall seconds to :func:`required_topics` of ``configuration`` and
    judge each (module docstring), expecting one message per ``period_s``.

    ``context``: an initialised rclpy Context to use (left running); None: an own one on
    ``domain_id`` (None: ``ROS_DOMAIN_ID``, else 0), shut down before returning. ValueError
    on an unknown configuration or a non-positive duration/period."""
    for name, value in (("duration", duration_s), ("period", period_s)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
    required = required_topics(configuration)
    checks = plausibility_checks(configuration)

    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from ftc_common.ros_io import make_executor, message_class, qos_for

    own = context is None
    ctx = Context() if own else context
    if own:
        kwargs = {} if domain_id is None else {"domain_id": int(domain_id)}
        rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO, **kwargs)
    node = executor = None
    try:
        node = rclpy.create_node(f"ftc_check_interface_{os.getpid()}", context=ctx,
                                 start_parameter_services=False)
        listeners = {t: _Listener(t, checks[t]) for t in required}
        for topic, type_name in required.items():
            node.create_subscription(message_class(type_name), topic, listeners[topic], qos_for(topic))
        publishers: dict[str, dict[Any, Any]] = {t: {} for t in required}

        def look() -> None:        # publishers seen at any point of the window count
            for topic in required:
                for info in node.get_publishers_info_by_topic(topic):
                    publishers[topic][bytes(info.endpoint_gid)] = info

        executor = make_executor(ctx)
        executor.add_node(node)
        start = time.monotonic()
        deadline, next_look = start + duration_s, start + 0.25
        while (now := time.monotonic()) < deadline:
            executor.spin_once(timeout_sec=min(0.05, max(deadline - now, 0.0)))
            if time.monotonic() >= next_look:
                look()
                next_look += 0.25
        look()
        end = time.monotonic()
        return [_verdict(t, ty, listeners[t], publishers[t], duration_s, period_s, end)
                for t, ty in required.items()]
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if own and ctx.ok():
            rclpy.shutdown(context=ctx)


def format_results(results: Sequence[TopicResult]) -> str:
    """One aligned line per topic: topic, type, status, rate, detail."""
    rows = [(r.topic, r.type, r.status, "-" if r.rate_hz is None else f"{r.rate_hz:.1f} Hz", r.detail)
            for r in results]
    if not rows:
        return ""
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    return "\n".join(
        "  ".join([row[0].ljust(widths[0]), row[1].ljust(widths[1]), row[2].ljust(widths[2]),
                   row[3].rjust(widths[3]), row[4]]).rstrip()
        for row in rows)


#: what ``scripts/ftc check-interface --help`` says it does
DESCRIPTION = ("Listen to a live ROS graph (a vehicle's, or another simulator's) for --duration "
               "seconds and print one line per topic the controller configuration reads from the "
               "vehicle: ok, missing, wrong type, rate (1/period) or out of range (the physical "
               "ranges the stages enforce, ftc_common.plausibility); docs/vehicle-interface.md. "
               "Exit 0 when every topic is ok, 1 otherwise.")


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The command's options (``scripts/ftc check-interface`` and :func:`main` share them)."""
    parser.add_argument("--duration", type=float, default=5.0, metavar="S",
                        help="seconds to listen (default 5)")
    parser.add_argument("--config", default="passive_ftc", metavar="C",
                        help="controller configuration whose inputs to check (default passive_ftc)")
    parser.add_argument("--period", type=float, default=0.01, metavar="T",
                        help="expected sample period in seconds (default 0.01: 100 Hz)")
    parser.add_argument("--domain", type=int, metavar="N",
                        help="ROS domain id of the graph, 0-101 (default: ROS_DOMAIN_ID, else 0); "
                             "another host: export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET")
    return parser


def build_parser(prog: str = "scripts/ftc check-interface") -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(prog=prog, description=DESCRIPTION))


def _argument_problem(args: argparse.Namespace) -> str | None:
    from ftc_common.domains import domain_problem

    from ftc_tools.configurations import configuration

    if not (math.isfinite(args.duration) and args.duration > 0):
        return f"--duration must be > 0 seconds, got {args.duration:g}"
    if not (math.isfinite(args.period) and args.period > 0):
        return f"--period must be > 0 seconds, got {args.period:g}"
    if args.domain is not None:
        problem = domain_problem(args.domain)
        if problem:
            return problem
    else:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if text:
            try:
                problem = domain_problem(int(text))
            except ValueError:
                problem = f"ROS_DOMAIN_ID={text!r} is not a domain id; unset it or pass --domain N (0-101)"
            if problem:
                return problem
    try:
        configuration(args.config)
    except ValueError as err:
        return str(err)
    return None


def run(duration_s: float = 5.0, configuration: str = "passive_ftc", period_s: float = 0.01,
        domain_id: int | None = None, prog: str = "scripts/ftc check-interface") -> int:
    """Check, print :func:`format_results` to stdout, return the exit code: 0 every topic ok,
    1 otherwise, 2 on a bad argument (one line on stderr), 130 on Ctrl-C."""
    args = argparse.Namespace(duration=duration_s, config=configuration, period=period_s,
                              domain=domain_id)
    problem = _argument_problem(args)
    if problem:
        print(f"{prog}: {problem}", file=sys.stderr)
        return 2
    where = f"domain {domain_id}" if domain_id is not None else \
        f"domain {os.environ.get('ROS_DOMAIN_ID', '').strip() or 0}"
    print(f"listening {duration_s:g} s on ROS {where} for the vehicle inputs of {configuration} "
          f"(period {period_s:g} s)", file=sys.stderr)
    try:
        results = check(configuration, duration_s, period_s, domain_id=domain_id)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    print(format_results(results))
    bad = [r for r in results if not r.ok]
    if results and discovery.is_local() and \
            all(r.status == "missing" and r.detail == "no publisher" for r in results):
        print(f"{prog}: discovery is limited to this machine (scripts/env.sh's default); for a "
              "vehicle on another host export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET", file=sys.stderr)
    return 1 if bad else 0


def main(argv: Sequence[str] | None = None) -> int:
    """``scripts/ftc check-interface [--duration S] [--domain N] [--config C] [--period T]``;
    the exit code of :func:`run` (argparse's own usage errors exit 2 as well)."""
    args = build_parser().parse_args(argv)
    return run(args.duration, args.config, args.period, args.domain)


if __name__ == "__main__":
    sys.exit(main())
