"""The ROS executor of a :class:`ftc_common.stage_spec.StageSpec`: one generic node per stage.

``stage_node_class(SPEC)`` is the node class of a stage (a node module is then two lines);
``StageNode`` creates the subscriptions and publishers the spec declares, declares its
parameters from the package's config YAML with the spec's descriptors, and runs ``step``.

A stage computes one output per lockstep period from inputs that all carry the stamp t_k of
that period's measurement (``current`` inputs) plus, optionally, inputs stamped t_k-1 that
the previous period produced (``previous`` inputs, e.g. the command the observer needs).
The base class does what every such node must do the same way:

* collect the inputs of one stamp, in any arrival order and across processes, and keep the
  newest message of each latched input (published once, e.g. the reference path: no period
  is computed before it has arrived; ERROR on /diagnostics while a complete period waits);
* refuse a stale input (older than ``STALE_PERIODS`` periods behind the newest stamp seen),
  and stop waiting for a previous period's output once it would be stale (resync: the newest
  complete period is computed with the newest earlier one; ``previous_missed`` counts every
  period computed without its previous output: a resync, a late join, a missed input),
  and an input with a NaN/inf where a number is read: the stage then holds its last valid
  output, republished with the new stamp so the loop keeps stepping, and reports ERROR on
  /diagnostics until valid input returns (then OK again);
* refuse an implausible input: every field the step reads is checked first against its
  physical range (:mod:`ftc_common.plausibility`, precompiled getters); a value outside it
  (NaN, +-inf, 1e30, a wrong-length array) is held and reported like a NaN, naming the
  topic, field, value and range; ``invalid`` counts the refused values (one per field);
* survive the algorithm: any exception of the step (scipy's included) holds the last output
  too, reported as ERROR with its type and message once per distinct message (then only
  counted: ``exceptions``), and the node keeps spinning;
* declare the node's parameters from its package's config YAML with descriptors and ranges;
* count what it publishes (the tests compare the counts with the recorded bag).

Before its first valid period a holding stage republishes the spec's ``initial`` outputs
(None: it publishes nothing until its inputs are valid).

Timed execution (parameter ``execution: timed``, :class:`ftc_common.stage_spec.StageExecution`,
for a vehicle whose sensors do not share stamps, and for real-time runs): the stage computes
every ``timed_period_s`` of node time (sim time under ``use_sim_time``; the first tick when
its first input arrives) with the newest message of each input, stamps its outputs with the
tick's time, refuses an input older than ``max_input_age_s`` at the tick (hold + ERROR, counted
as ``stale``), and publishes the stamps of the inputs it used on /ftc/stage_inputs
(ftc_msgs/StageInputs) before its outputs, so ``scripts/ftc reprocess`` feeds the same
messages. Previous-period inputs are then the newest message too (None before the first).

Run-time parameter changes (``ros2 param set``, ``Node.set_parameters``): the spec's
``read_only`` parameters (vehicle, period, scenario: what the run is built on) are refused
by rclpy with the reason; any other change that passes the descriptor's type and range and
with which the algorithm builds is accepted and applied from the next computed period by
rebuilding the algorithm from the new parameters, its state reset (estimates, integrators,
filters and latches start afresh, as at t = 0). The switch is reported on /diagnostics with
the changed values and the stamp of the first period it computes, so the recorded bag says
when it happened and ``scripts/ftc reprocess`` reproduces the run.
"""
from __future__ import annotations

import copy
from collections.abc import Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from ftc_common import plausibility, topics
from ftc_common.ros_io import (LogThrottle, build_message, declare_from_config, message_class,
                               nanoseconds_from_time, qos_for)
from ftc_common.stage_node_keys import APPLIED_FROM_KEY, PARAMS_CHANGED_KEY
from ftc_common.stage_spec import Report, StageSpec
from ftc_common.validation import InvalidInput

#: An input this many periods behind the newest stamp seen is stale (refused). In lockstep
#: nothing lags; fed by a vehicle or a replay (``scripts/ftc run --no-sim``) a chain of stages
#: falls behind the sensors for a while after a stall (first calls, a loaded machine: 120 ms
#: seen) and catches up by computing every period in order, so only a lag beyond 0.25 s at
#: 10 ms (an input that old is no longer about the present) is refused.
STALE_PERIODS = 25


def _plain(values: dict) -> dict:
    """JSON-able copy (rclpy gives arrays as array.array or lists)."""
    return {k: list(v) if not isinstance(v, (str, bool, int, float)) else v for k, v in values.items()}


def _warm_kernels(algorithm) -> None:
    """Compile (or load from numba's cache) the kernels a stage will call, before the node
    subscribes to anything: numba compiles a kernel at its first call (seconds on a fresh
    clone, 0.5 s of start-up even from the cache), which inside the first period's callback
    stalls it past its inputs' queues (a timed stage or a replayed bag then loses periods).
    The algorithm's ``warm()`` runs its kernels on a scratch copy; the path projection is
    warmed once per process for every stage."""
    global _PATHS_WARM
    if not _PATHS_WARM:
        from ftc_common.paths import warm_kernels
        warm_kernels()
        _PATHS_WARM = True
    warm = getattr(algorithm, "warm", None)
    if callable(warm):
        warm()


_PATHS_WARM = False


class StageNode(Node):
    """Lockstep input collection, hold-last-output on bad input, diagnostics (see module doc)."""

    #: the stage this node runs (set by stage_node_class)
    spec: StageSpec

    def __init__(self, **kwargs) -> None:
        spec = self.spec
        super().__init__(spec.name, **kwargs)
        self.package = spec.package
        self.p = declare_from_config(self, spec.package, spec.config_file, dict(spec.params),
                                     spec.read_only & set(spec.params))
        from ftc_common.params import param_specs
        from ftc_common.stage_spec import StageExecution
        execution = param_specs(StageExecution)
        #: lockstep or timed, and the timed parameters (module docstring; read-only)
        self.execution = declare_from_config(self, "ftc_common", "stage_execution.yaml", execution,
                                             frozenset(execution), section="stage_execution")
        self.timed = self.execution["execution"] == "timed"
        self.published: dict[str, int] = {}
        self._pubs = {}
        self._diag_pub = self._publisher(DiagnosticArray, topics.DIAGNOSTICS)
        self._current: dict[str, type] = {}
        self._previous: dict[str, type] = {}
        self._slots: dict[int, dict[str, object]] = {}
        self._prev_msgs: dict[str, dict[int, object]] = {}
        self._newest_ns = -1
        self._stale_said_ns = -(1 << 62)
        self._period_ns: int | None = (round(self.execution["timed_period_s"] * 1e9)
                                       if self.timed else None)
        #: timed: the newest message of each input (key -> message), the tick timer
        self._newest: dict[str, object] = {}
        self._ticks = None
        self._old_said_ns = -(1 << 62)
        self._last_tick_ns = -(1 << 62)
        self._max_age_ns = round(self.execution["max_input_age_s"] * 1e9)
        self._done_ns = -1
        self._ok_since_ns = 0
        self.problem = ""
        self._period_problem = False
        self.counters = {"steps": 0, "held": 0, "stale": 0, "invalid": 0, "exceptions": 0,
                         "previous_missed": 0}
        self._log = LogThrottle(self.get_logger())
        #: distinct exception message -> times seen (the first one is reported, the rest counted)
        self.exceptions: dict[str, int] = {}
        self._checks = plausibility.compile_checks(spec, self.p)
        self.algorithm = spec.build(self.p)
        _warm_kernels(self.algorithm)
        self._out_classes = {}
        for out in spec.outputs:
            self._out_classes[out.key] = message_class(out.type_name)
            self._publisher(self._out_classes[out.key], out.topic)
        for inp in spec.current(self.p) + spec.previous(self.p):
            self.add_input(inp.key, message_class(inp.type_name), inp.topic, inp.previous)
        #: latched inputs (key -> topic) and the newest message of each
        self._latched_topics = {inp.key: inp.topic for inp in spec.latched(self.p)}
        self._latched_msgs: dict[str, object] = {}
        self._waiting_said_ns = -(1 << 62)
        for inp in spec.latched(self.p):
            self.create_subscription(message_class(inp.type_name), inp.topic,
                                     lambda msg, k=inp.key: self._on_latched(k, msg), qos_for(inp.topic))
        #: the messages a hold republishes (output key -> message); None before the first
        #: valid period, when the spec's initial outputs (if any) stand in
        self._last: dict[str, object] | None = None
        self._events_said: set[str] = set()
        self._latched = ""
        self._report_values: tuple = ()
        #: a parameter change accepted by _on_set_parameters, applied at the next period
        self._pending: tuple[dict, object, dict] | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.timed:
            from ftc_msgs.msg import StageInputs
            self._inputs_cls = StageInputs
            self._publisher(StageInputs, topics.STAGE_INPUTS)
        from ftc_common.ros_io import MatchReporter
        #: the start-up handshake with the simulator, until the first period
        self._matches = MatchReporter(self)

    # ---- wiring ------------------------------------------------------------------------
    def _publisher(self, cls, topic: str):
        pub = self.create_publisher(cls, topic, qos_for(topic))
        self._pubs[topic] = pub
        self.published[topic] = 0
        return pub

    def publish(self, topic: str, msg) -> None:
        self._pubs[topic].publish(msg)
        self.published[topic] += 1

    def add_output(self, cls, topic: str) -> None:
        self._publisher(cls, topic)

    def add_input(self, key: str, cls, topic: str, previous: bool = False) -> None:
        """Subscribe ``topic``; ``previous`` inputs are matched with stamp t_k-1 (zero at k=0)."""
        (self._previous if previous else self._current)[key] = cls
        if previous:
            self._prev_msgs[key] = {}
        self.create_subscription(cls, topic, lambda msg, k=key: self._on_input(k, msg), qos_for(topic))

    # ---- run-time parameter changes ------------------------------------------------------
    def _on_set_parameters(self, params):
        """Accept a change (rclpy has checked types, ranges and read-only already) if the
        algorithm builds with it; it is applied from the next computed period."""
        from rcl_interfaces.msg import SetParametersResult

        changed = {prm.name: prm.value for prm in params if prm.name in self.spec.params}
        if not changed:
            return SetParametersResult(successful=True)
        new = {**self.p, **(self._pending[0] if self._pending else {}), **changed}
        for name, value in changed.items():
            choices = self.spec.params[name].choices
            if choices and value not in choices:
                return SetParametersResult(successful=False, reason=(
                    f"parameter {name}={value!r}: allowed values are {', '.join(choices)}"))
        try:
            algorithm = self.spec.build(new)
            checks = plausibility.compile_checks(self.spec, new)
        except Exception as err:   # noqa: BLE001 - any build failure refuses the change
            return SetParametersResult(successful=False, reason=f"{self.get_name()}: "
                                       f"{'' if isinstance(err, (ValueError, TypeError)) else type(err).__name__ + ': '}{err}")
        previous_changes = self._pending[2] if self._pending else {}
        self._pending = (new, (algorithm, checks), {**previous_changes, **changed})
        return SetParametersResult(successful=True)

    def _apply_pending(self, stamp) -> None:
        """Switch to the rebuilt algorithm and say so on /diagnostics, with the stamp of the
        first period it computes (reprocess reads it to reproduce the run)."""
        import json

        new, (algorithm, checks), changed = self._pending
        self._pending = None
        self.p, self.algorithm, self._checks = new, algorithm, checks
        stamp_ns = nanoseconds_from_time(stamp)
        text = ", ".join(f"{k}={v!r}" for k, v in changed.items())
        self._diagnose(DiagnosticStatus.OK, f"parameters changed ({text}); applied from "
                       f"t={stamp_ns * 1e-9:.3f} s, state reset", stamp,
                       ((PARAMS_CHANGED_KEY, json.dumps(_plain(changed))),
                        (APPLIED_FROM_KEY, stamp_ns)))

    # ---- the stage ---------------------------------------------------------------------
    def compute(self, stamp, current: dict, previous: dict) -> None:
        """Run the spec's step on this period's inputs and publish its outputs stamped t_k
        (InvalidInput or any other exception from the step: raised before anything is
        published, the caller holds instead)."""
        spec = self.spec
        if self._pending is not None:
            self._apply_pending(stamp)
        fields = spec.step(self.algorithm, self.p, {**current, **previous})
        msgs = {}
        for out in spec.outputs:
            msg = build_message(self._out_classes[out.key], fields[out.key])
            msg.header.stamp, msg.header.frame_id = stamp, out.frame_id
            msgs[out.key] = msg
        report = spec.report(self.algorithm) if spec.report is not None else None
        self._last = msgs
        for out in spec.outputs:
            self.publish(out.topic, msgs[out.key])
        if report is not None:
            self._say(report, stamp)

    def hold(self, stamp) -> None:
        """Republish the last valid outputs with ``stamp`` (the initial ones before the first
        valid period; nothing if the spec has none)."""
        if self._last is None:
            if self.spec.initial is None:
                return
            initial = self.spec.initial(self.p)
            self._last = {}
            for out in self.spec.outputs:
                msg = build_message(self._out_classes[out.key], initial[out.key])
                msg.header.frame_id = out.frame_id
                self._last[out.key] = msg
        for out in self.spec.outputs:
            # a copy with its own header: a published message is never changed afterwards
            # (local subscribers hold the object itself, ftc_common.local_delivery)
            msg = copy.copy(self._last[out.key])
            msg.header = copy.copy(msg.header)
            msg.header.stamp = stamp
            self.publish(out.topic, msg)

    def _say(self, report: Report, stamp) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus as Status
        self._latched, self._report_values = report.latched, report.values
        if report.problem:
            self._report_error(f"input not used: {report.problem}", stamp)
        if report.event and report.event not in self._events_said:
            self._events_said.add(report.event)
            self._diagnose(Status.ERROR, report.event, stamp, report.event_values)

    # ---- machinery ---------------------------------------------------------------------
    def _on_input(self, key: str, msg) -> None:
        if self.timed:
            self._on_timed_input(key, msg)
            return
        stamp_ns = nanoseconds_from_time(msg.header.stamp)
        if self._period_ns and stamp_ns < self._newest_ns - STALE_PERIODS * self._period_ns:
            self.counters["stale"] += 1
            # reported once a simulated second at most (a backlog is thousands of them)
            if stamp_ns - self._stale_said_ns >= 100 * self._period_ns or stamp_ns < self._stale_said_ns:
                self._stale_said_ns = stamp_ns
                self._report_error(f"stale {key} input (stamp {stamp_ns * 1e-9:.3f} s, newest "
                                   f"{self._newest_ns * 1e-9:.3f} s) ignored ({self.counters['stale']} "
                                   "so far)", msg.header.stamp)
            return
        if stamp_ns > self._newest_ns:
            if self._newest_ns >= 0 and self._period_ns is None:
                self._period_ns = stamp_ns - self._newest_ns
            self._newest_ns = stamp_ns
        if key in self._previous:
            self._prev_msgs[key][stamp_ns] = msg
            for old in [s for s in self._prev_msgs[key] if s < stamp_ns - 8 * (self._period_ns or 1)]:
                del self._prev_msgs[key][old]
            if self._period_ns is not None:      # the period it completes, if any
                self._try_compute(stamp_ns + self._period_ns)
        else:
            self._slots.setdefault(stamp_ns, {})[key] = msg
            self._try_compute(stamp_ns)
            if self._previous and self._slots:
                self._resync_if_overdue()

    def _overdue(self, stamp_ns: int) -> bool:
        """Whether the period ``stamp_ns`` waits in vain for the previous period's output: that
        output would now be refused as stale (more than STALE_PERIODS behind the newest)."""
        return self._period_ns is not None and \
            stamp_ns - self._period_ns < self._newest_ns - STALE_PERIODS * self._period_ns

    def _resync_if_overdue(self) -> None:
        """When the oldest waiting period is overdue (:meth:`_overdue`: its previous output
        cannot come any more, e.g. downstream dropped that period as stale after a late
        reference path or a stall), compute the newest complete period now, with the newest
        earlier previous output, and drop the ones before it. Its output is fresh, so the
        chain answers it and the next period is in lockstep again. Waiting instead (as before
        2026-12-25) stalled the chain for good, collecting periods."""
        oldest = min(self._slots)
        if not self._overdue(oldest):
            return
        complete = [s for s, slot in self._slots.items() if len(slot) >= len(self._current)]
        if complete:
            self._try_compute(max(complete), wait=False)
        for old in [s for s in self._slots if self._overdue(s)]:
            del self._slots[old]

    def _on_latched(self, key: str, msg) -> None:
        """A once-published input (the newest one is used from the next period on); periods
        that waited for it are computed now, in order."""
        self._latched_msgs[key] = msg
        if self.timed:
            return              # used from the next tick on
        for stamp_ns in sorted(self._slots):
            self._try_compute(stamp_ns)

    # ---- timed execution -------------------------------------------------------------------
    def _on_timed_input(self, key: str, msg) -> None:
        """Keep the newest message of each input; the first one starts the ticks (one at
        once, then every ``timed_period_s`` of node time)."""
        old = self._newest.get(key)
        if old is None or nanoseconds_from_time(msg.header.stamp) >= nanoseconds_from_time(old.header.stamp):
            self._newest[key] = msg
        if self._ticks is None:
            self._ticks = self.create_timer(self.execution["timed_period_s"], self._on_tick)
            self._on_tick()

    def _on_tick(self) -> None:
        """One timed period at the node's time: the newest message of every input, each at
        most ``max_input_age_s`` old (else hold + ERROR), outputs stamped now; the stamps of
        the inputs used go out on /ftc/stage_inputs first. Until every current and latched
        input has come the stage holds its initial outputs (if it has any), silently."""
        now = self.get_clock().now()
        stamp, now_ns = now.to_msg(), now.nanoseconds
        if now_ns <= self._last_tick_ns:
            # a timer on sim time fires once per missed period when the clock jumps several
            # periods at once (seen with a replayed /clock): one tick per node time
            return
        self._last_tick_ns = now_ns
        if any(k not in self._newest for k in self._current) or \
                len(self._latched_msgs) < len(self._latched_topics):
            self.hold(stamp)
            return
        used = {k: self._newest[k] for k in (*self._current, *self._previous) if k in self._newest}
        ages = {k: now_ns - nanoseconds_from_time(m.header.stamp) for k, m in used.items()}
        old = [(k, age) for k, age in ages.items() if age > self._max_age_ns]
        if old:
            self.counters["stale"] += 1
            self.counters["held"] += 1
            # said once a second of node time at most (a stalled input is one per tick)
            if now_ns - self._old_said_ns >= 100 * self._period_ns or now_ns < self._old_said_ns:
                self._old_said_ns = now_ns
                listed = ", ".join(f"{k} {age * 1e-9:.3f} s" for k, age in old)
                self._report_error(f"input too old at t={now_ns * 1e-9:.3f} s ({listed}; max_input_age_s "
                                   f"{self.execution['max_input_age_s']:g}); holding the last output "
                                   f"({self.counters['stale']} so far)", stamp)
            else:
                self.problem, self._period_problem = "input too old", True
            self.hold(stamp)
            return
        record = self._inputs_cls(node=self.get_name(), keys=list(used),
                                  stamps=[m.header.stamp for m in used.values()])
        record.header.stamp = stamp
        self.publish(topics.STAGE_INPUTS, record)
        current = {k: used[k] for k in self._current}
        previous = {k: used.get(k) for k in self._previous}
        previous.update(self._latched_msgs)
        self._run(current, previous, stamp)

    def _wait_for_latched(self, stamp_ns: int) -> None:
        """A complete period before every latched input has arrived: kept (computed once they
        are here) while it is not stale; ERROR on /diagnostics once a simulated second."""
        if self._period_ns:
            for old in [s for s in self._slots if s < self._newest_ns - STALE_PERIODS * self._period_ns]:
                del self._slots[old]
        if stamp_ns not in self._slots:
            return
        if stamp_ns - self._waiting_said_ns >= 100 * (self._period_ns or 10_000_000):
            self._waiting_said_ns = stamp_ns
            missing = [t for k, t in self._latched_topics.items() if k not in self._latched_msgs]
            stamp = next(iter(self._slots[stamp_ns].values())).header.stamp
            self._report_error(f"waiting for {', '.join(missing)} (published once, transient "
                               "local): nothing is computed before it arrives", stamp)

    def _try_compute(self, stamp_ns: int, wait: bool = True) -> None:
        """Compute the period ``stamp_ns`` if it is complete (every current input, and the
        previous period's outputs it needs); periods older than it that are still incomplete
        are dropped then (lockstep: they will not be completed). Only the period an input
        belongs to can complete on its arrival, so a backlog costs no rescan of every slot."""
        slot = self._slots.get(stamp_ns)
        if slot is None:
            return
        if stamp_ns <= self._done_ns:
            del self._slots[stamp_ns]
            return
        if len(slot) < len(self._current):
            return
        previous = self._previous_for(stamp_ns, wait)
        if previous is None:
            return   # the previous period's output is still on its way
        if len(self._latched_msgs) < len(self._latched_topics):
            self._wait_for_latched(stamp_ns)
            return
        if self._latched_msgs:
            previous = {**previous, **self._latched_msgs}
        del self._slots[stamp_ns]
        for older in [s for s in self._slots if s < stamp_ns]:
            del self._slots[older]
        self._done_ns = stamp_ns
        self._run(slot, previous)

    def _previous_for(self, stamp_ns: int, wait: bool = True) -> dict | None:
        """The previous outputs period ``stamp_ns`` uses, or None while one is on its way
        (``wait=False``: never None, the newest earlier one is used)."""
        if not self._previous:
            return {}
        if self._done_ns < 0 and stamp_ns == 0:
            return {key: None for key in self._previous}     # first period: nothing before it
        out = {}
        for key, msgs in self._prev_msgs.items():
            if self._period_ns is not None and stamp_ns - self._period_ns in msgs:
                out[key] = msgs[stamp_ns - self._period_ns]
            elif wait and self._period_ns is not None and self._done_ns >= stamp_ns - self._period_ns:
                return None   # this node answered t_k-1, so the output of t_k-1 is on its way
            elif wait and self._period_ns is not None and len(
                    self._slots.get(stamp_ns - self._period_ns, ())) >= len(self._current):
                # t_k-1 has all its inputs and waits for its own previous input (a backlog:
                # fed faster than it answers): it is computed first, then this one
                return None
            else:
                # This node did not answer t_k-1 (it joined late, or an input of that period
                # was missed), or its output of t_k-1 can no longer come (a resync), so none
                # will: use the newest earlier one (none: as at the first period) rather than
                # wait for ever.
                if self._done_ns >= 0:
                    self.counters["previous_missed"] += 1
                earlier = [s for s in msgs if s < stamp_ns]
                out[key] = msgs[max(earlier)] if earlier else None
        return out

    def _run(self, current: dict, previous: dict, stamp=None) -> None:
        if stamp is None:       # lockstep: the period's stamp; timed: the tick's
            stamp = next(iter(current.values())).header.stamp
        if self._matches is not None:
            self._matches.stop()
            self._matches = None
        self._period_problem = False
        bad = plausibility.violations(self._checks, {**current, **previous})
        if bad:
            self.counters["invalid"] += len(bad)
            self.counters["held"] += 1
            self._report_error(f"invalid input: {plausibility.describe(bad)}; input not used, "
                               "holding the last output", stamp,
                               (("rejected", ", ".join(f"{v.topic} {v.field}" for v in bad)),))
            self.hold(stamp)
            return
        try:
            self.compute(stamp, current, previous)
        except InvalidInput as err:
            self.counters["invalid"] += 1
            self.counters["held"] += 1
            self._report_error(f"invalid input ({err}); holding the last output", stamp)
            self.hold(stamp)
            return
        except Exception as err:   # noqa: BLE001 - no algorithm failure ends the node
            self._on_exception(err, stamp)
            self.hold(stamp)
            return
        self.counters["steps"] += 1
        stamp_ns = nanoseconds_from_time(stamp)
        if self.problem and not self._period_problem:
            self.problem = ""
            self._ok_since_ns = stamp_ns
            self._diagnose(DiagnosticStatus.OK, "valid input again", stamp)
        elif self._period_ns and stamp_ns - self._ok_since_ns >= 100 * self._period_ns:
            self._ok_since_ns = stamp_ns
            self._diagnose(*self.periodic_status(), stamp)

    def _on_exception(self, err: Exception, stamp) -> None:
        """Count an exception of the step; ERROR on /diagnostics (type, message) and the
        traceback in the log the first time its message is seen, counted afterwards."""
        import traceback

        self.counters["exceptions"] += 1
        self.counters["held"] += 1
        text = f"{type(err).__name__}: {err}"
        seen = self.exceptions.get(text, 0)
        self.exceptions[text] = seen + 1
        message = f"exception in the step ({text}); holding the last output"
        if seen:
            self.problem, self._period_problem = message, True
            return
        self.get_logger().error("".join(traceback.format_exception(type(err), err, err.__traceback__)))
        self._report_error(message, stamp, (("exception_type", type(err).__name__),
                                            ("exception_message", str(err))))

    def periodic_status(self) -> tuple[bytes, str]:
        """Level and message of the once-a-second status (ERROR while the spec's report
        latches a message, e.g. the monitor's alarm)."""
        if self._latched:
            return DiagnosticStatus.ERROR, self._latched
        return DiagnosticStatus.OK, "running"

    def _report_error(self, message: str, stamp, values: Iterable[tuple[str, object]] = ()) -> None:
        self.problem = message
        self._period_problem = True
        self._log("error", message)
        self._diagnose(DiagnosticStatus.ERROR, message, stamp, values)

    def _diagnose(self, level: bytes, message: str, stamp, values: Iterable[tuple[str, object]] = ()) -> None:
        status = DiagnosticStatus(level=level, name=f"{self.package}: {self.get_name()}",
                                  message=message, hardware_id=self.get_name())
        status.values = [KeyValue(key=k, value=str(v))
                         for k, v in (*self.counters.items(), *self.diagnostic_values(), *values)]
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp
        self.publish(topics.DIAGNOSTICS, array)

    def diagnostic_values(self) -> Iterable[tuple[str, object]]:
        """Extra key/values for the node's diagnostics (the spec's report values)."""
        return self._report_values


def stage_node_class(spec: StageSpec, class_name: str) -> type[StageNode]:
    """The node class that runs ``spec`` (named for the launcher and the tests)."""
    return type(class_name, (StageNode,), {"spec": spec, "__doc__": f"The {spec.name} stage "
                                           f"on ROS ({spec.summary})."})


def run_stage(factory: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """``main()`` of a stage node process: build it, spin it, report bad parameters in one line.

    Started by ``scripts/ftc run`` (``FTC_PARENT_PID`` in the environment), the process stops
    as on SIGTERM once that parent has gone, however it died: the kernel's parent-death
    signal where there is one (Linux), and a check of the parent pid twice a second."""
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from ftc_common.ros_io import spin_until

    from ftc_common.parent_watch import follow_parent, watch_parent
    if not follow_parent(name):
        return 1
    rclpy.init(args=args)
    watch_parent()
    node = None
    try:
        node = factory()
        spin_until(node)
        return 0
    except ValueError as err:
        print(f"{name}: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
