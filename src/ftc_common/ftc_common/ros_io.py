"""ROS glue shared by every node: QoS profiles, time and message conversions.

The one source of truth for how a topic's QoS is set and how arrays in WHEELS order become
named ftc_msgs/WheelValues fields. Needs rclpy; pure modules must not import this.
"""
from __future__ import annotations

import importlib
from pathlib import Path
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from ftc_msgs.msg import WheelValues
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ftc_common import topics
from ftc_common.wheels import WHEELS

#: Control and sensor streams: reliable, and deep enough that a subscriber that stalls for a
#: while (the recorder, sharing 2 cores with the whole graph) loses nothing: a KEEP_LAST writer
#: drops unacknowledged samples once its history is full, and depth 100 (1 s of sim time,
#: ~0.15 s of wall time at 7x) was seen to lose up to 9 of 2001 samples in a multi-process run.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Published-once data (topics.LATCHED: reference path, done marker, fault events, static TF,
#: match reports): late joiners get it.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Recorder subscriptions: deeper still, it takes bursts from every topic at once.
RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
RECORDER_LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                  reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_for(topic: str) -> QoSProfile:
    """The QoS every publisher and subscriber of ``topic`` uses."""
    return LATCHED_QOS if topic in topics.LATCHED else STREAM_QOS


def message_class(type_name: str) -> type:
    """Python class of a ROS type name such as ``ftc_msgs/msg/WheelTorques``."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


_NESTED: dict[type, dict[str, type]] = {}


def _nested_classes(cls: type) -> dict[str, type]:
    """Field name -> message class of ``cls``'s nested (non-sequence) message fields."""
    nested = _NESTED.get(cls)
    if nested is None:
        nested = {}
        for name, type_name in cls.get_fields_and_field_types().items():
            if "/" in type_name and not type_name.startswith("sequence<") and "[" not in type_name:
                pkg, _, short = type_name.partition("/")
                nested[name] = message_class(f"{pkg}/msg/{short}")
        _NESTED[cls] = nested
    return nested


def build_message(cls: type, fields: dict):
    """A ``cls`` message of a stage's output fields (:mod:`ftc_common.stage_spec`): a nested
    message (WheelValues, Time) given as a dict of its fields is built as one."""
    nested = _nested_classes(cls)
    values = {}
    for name, value in fields.items():
        if type(value) is dict:
            value = build_message(nested[name], value)
        values[name] = value
    return cls(**values)


def time_from_seconds(t: float) -> Time:
    """builtin_interfaces/Time of ``t`` seconds (rounded to the nanosecond)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds_from_time(stamp: Time) -> float:
    """Seconds of a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def nanoseconds_from_time(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (exact; the lockstep key)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def wheel_values(values: Sequence[float] | np.ndarray) -> WheelValues:
    """ftc_msgs/WheelValues from four values in WHEELS order."""
    if len(values) != len(WHEELS):
        raise ValueError(f"expected {len(WHEELS)} wheel values ({', '.join(WHEELS)}), got {len(values)}")
    return WheelValues(**{name: float(v) for name, v in zip(WHEELS, values)})


def wheel_array(msg: WheelValues) -> np.ndarray:
    """Four values in WHEELS order from an ftc_msgs/WheelValues."""
    return np.array([getattr(msg, name) for name in WHEELS], dtype=float)


# ---- parameters: defaults from the package's config YAML, descriptors from the node --------

from ftc_common.params import ParamSpec  # noqa: E402,F401 (re-exported: the nodes import it here)
from ftc_common.node_config import config_defaults, config_path  # noqa: E402 (used below)


def declare_from_config(node, package: str, filename: str, specs: dict[str, ParamSpec],
                        read_only: frozenset[str] | set[str] = frozenset(),
                        section: str | None = None) -> dict:
    """Declare every parameter of ``specs`` with its descriptor and the YAML default; return values.

    The config file is the one source of each default; a key missing from it or unknown to
    ``specs`` is an error (a typo in a config file must not pass silently). Values given at
    launch (``--params-file``, ``-p``, parameter_overrides) win over the defaults, and the
    descriptor ranges are enforced on them by rclpy. ``read_only`` parameters refuse a change
    at run time (rclpy answers the setter with the reason). ``section``: the YAML section of the
    defaults (default: the node's name).
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import InvalidParameterValueException

    defaults = config_defaults(package, filename, section or node.get_name())
    defaults.pop("use_sim_time", None)
    unknown, missing = set(defaults) - set(specs), set(specs) - set(defaults)
    if unknown or missing:
        raise ValueError(f"{config_path(package, filename)}: unknown parameters {sorted(unknown)}, "
                         f"missing {sorted(missing)}")
    values = {}
    for name, spec in specs.items():
        default = defaults[name]
        desc = ParameterDescriptor(description=spec.description, read_only=name in read_only)
        if spec.choices:
            desc.additional_constraints = f"one of {', '.join(spec.choices)}"
        if spec.lo is not None and isinstance(default, bool) is False:
            if isinstance(default, int):
                desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
            elif isinstance(default, float):
                desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                                to_value=float(spec.hi), step=0.0)]
        try:
            values[name] = node.declare_parameter(name, default, desc).value
        except InvalidParameterValueException as err:
            raise ValueError(f"parameter {name}: {err}; allowed range [{spec.lo}, {spec.hi}]") from None
        if spec.choices and values[name] not in spec.choices:
            raise ValueError(f"parameter {name}={values[name]!r}: allowed values are {', '.join(spec.choices)}")
    return values


def overrides_from_yaml(path: str | Path, node_name: str) -> list:
    """rclpy Parameters for ``Node(parameter_overrides=...)`` from a ``--params-file`` style YAML."""
    import yaml
    from rclpy.parameter import Parameter
    data = yaml.safe_load(Path(path).read_text()) or {}
    section = data.get(node_name, data.get("/**", {})).get("ros__parameters", {})
    return [Parameter(k, value=v) for k, v in section.items()]


def make_executor(context=None, kind: str = "events"):
    """The executor every node process uses: rclpy's EventsExecutor by default.

    EventsExecutor measured 5-10x lower per-message latency than SingleThreadedExecutor here
    (docs/ros-on-pip.md, "Executors and latency"). It is driven with bounded ``spin_once`` calls
    only: its unbounded ``spin()`` was seen never to release the GIL (signals, timers starve).
    """
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


#: topics a node's match report leaves out: rclpy's own, and the ones no period waits for
_UNREPORTED = frozenset({"/rosout", "/parameter_events", topics.DIAGNOSTICS, topics.GRAPH_MATCHES,
                         topics.CLOCK})


class MatchReporter:
    """A node's side of the start-up handshake: every 0.1 s (steady clock) until :meth:`stop`,
    how many endpoints each of its publishers and subscriptions has matched, as JSON on
    ``topics.GRAPH_MATCHES`` (latched: one message per node, sent when the counts change)::

        {"node": "observer", "publishers": {"/ftc/state_estimate": 3},
         "subscriptions": {"/sensors/imu": 1, ...}}

    The simulator starts once every node of the run has reported and every count covers the
    endpoints the ROS graph shows on that topic (simulator_node._graph_ready), so no stage
    misses the first sample or a neighbour's first output."""

    def __init__(self, node) -> None:
        from rclpy.clock import Clock, ClockType
        from std_msgs.msg import String

        self.node, self._said = node, ""
        self._msg_cls = String
        self._pub = node.create_publisher(String, topics.GRAPH_MATCHES, qos_for(topics.GRAPH_MATCHES))
        self._timer = node.create_timer(0.1, self.report, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def counts(self) -> dict:
        node = self.node
        return {"node": node.get_name(),
                "publishers": {p.topic_name: p.get_subscription_count() for p in node.publishers
                               if p.topic_name not in _UNREPORTED},
                "subscriptions": {s.topic_name: s.get_publisher_count() for s in node.subscriptions
                                  if s.topic_name not in _UNREPORTED}}

    def report(self) -> None:
        import json
        text = json.dumps(self.counts(), sort_keys=True)
        if text != self._said:
            self._said = text
            self._pub.publish(self._msg_cls(data=text))

    def stop(self) -> None:
        """No more reports (the run has started: the node has its first input)."""
        if self._timer is not None:
            self._timer.cancel()
            self.node.destroy_timer(self._timer)
            self._timer = None


def settle_heap() -> None:
    """Collect once, then freeze what survives (``gc.freeze``): everything built at start-up
    (modules, numpy/scipy, the node) leaves the collector's generations, so a full collection
    in the middle of a period walks only what the run allocates (such collections were
    millisecond latency spikes in realtime runs)."""
    import gc
    gc.collect()
    gc.freeze()


def spin_until(node, done=lambda: False, linger_s: float = 0.0, kind: str = "events") -> None:
    """Spin ``node`` on its own executor until ``done()`` is true (or the context shuts down),
    then ``linger_s`` more wall seconds so reliable messages still in flight are delivered."""
    import time

    import rclpy
    executor = make_executor(node.context, kind)
    executor.add_node(node)
    settle_heap()
    try:
        while rclpy.ok(context=node.context) and not done():
            executor.spin_once(timeout_sec=0.1)
        end = time.monotonic() + linger_s
        while rclpy.ok(context=node.context) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()


class LogThrottle:
    """At most one log line per ``period_s`` of steady time for a node's repeated events (a
    stale input every tick, a missed period every period), the ones in between counted and
    said with the next line; /diagnostics still gets every event.

    The throttle comes before rclpy's logger because that logger finds its caller on every
    call, throttled or not (``inspect.getframeinfo`` and ``os.path.realpath`` of each frame's
    file: 0.5-1 ms here). Measured with py-spy on a real-time run that fell behind: 29 % of
    the simulator's time and 8 % of the controllers' went into it, so falling behind made
    both fall further behind."""

    def __init__(self, logger, period_s: float = 1.0) -> None:
        import time
        self._logger, self.period_s, self._clock = logger, period_s, time.monotonic
        self._last = -float("inf")
        self.suppressed = 0

    def __call__(self, level: str, message: str) -> None:
        """Log ``message`` at ``level`` ("error", "warning", ...) unless one went out less
        than ``period_s`` ago."""
        now = self._clock()
        if now - self._last < self.period_s:
            self.suppressed += 1
            return
        self._last = now
        if self.suppressed:
            message = f"{message} ({self.suppressed} more such lines left out in the last " \
                      f"{self.period_s:g} s; /diagnostics has each)"
            self.suppressed = 0
        getattr(self._logger, level)(message)
