"""One declaration per stage: what it reads, writes, takes as parameters and computes.

A :class:`StageSpec` is data written once beside its algorithm (``<package>/stages.py``).
Three executors run it unchanged:

* :class:`ftc_common.stage_node.StageNode` on ROS (subscriptions, publishers, parameters with
  descriptors, lockstep stamp collection, hold-last-output, diagnostics);
* the headless runner (:mod:`ftc_tools.headless`), which orders the specs of a configuration
  by the topics they read and write and passes plain stand-ins of the messages;
* offline reprocessing (:mod:`ftc_tools.reprocess`), which feeds a recorded bag's inputs.

Pure: no rclpy. Message types are named by their topic (:data:`ftc_common.topics.TOPIC_TYPES`).

A stage's ``step(algorithm, params, inputs)`` gets the messages of one period by input key
(``previous`` inputs: the message of period k-1, None at the first period; ``latched`` inputs:
the newest message of a once-published topic, the same object until a new one arrives, so a
step can keep what it derives from it) and returns the
fields of each output by output key. Fields are plain values; a nested message (WheelValues,
Time) is a dict of its fields (:func:`ftc_common.wheels.wheel_fields`, :func:`time_fields`).
The executors add the header (stamp t_k, the output's frame). A step raises
:class:`ftc_common.validation.InvalidInput` to hold the last output instead.

Before the step, the ROS and headless executors check every field the step reads (declared
per stage and input key in :data:`ftc_common.plausibility.READS`, a test traces the steps to
keep it complete) against its physical range (:data:`ftc_common.plausibility.BOUNDS`): a
value outside it is held like InvalidInput, and so is any other exception of the step
(counted apart: ``exceptions``). A new stage (or a step reading a new field) declares its
reads there.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from ftc_common import topics
from ftc_common.params import ParamSpec, param

Fields = dict[str, Any]


@dataclass(frozen=True)
class In:
    """An input: ``key`` (the name ``step`` reads it by), its topic, and when it is read.

    ``previous``: matched with stamp t_k-1 (the output of the previous period, e.g. the
    command the observer needs); ``latched``: a message published once (transient local, e.g.
    the reference path), not per period: the newest one received is given to every period,
    and no period is computed before the first one has arrived; ``when``: read only when this
    holds for the parameters (e.g. the monitor's fault estimate when its threshold is on)."""

    key: str
    topic: str
    previous: bool = False
    when: Callable[[Mapping[str, Any]], bool] | None = None
    latched: bool = False

    @property
    def type_name(self) -> str:
        return topics.TOPIC_TYPES[self.topic]


@dataclass(frozen=True)
class Out:
    """An output: ``key`` (the name ``step`` returns its fields under), topic, header frame."""

    key: str
    topic: str
    frame_id: str = "base_link"

    @property
    def type_name(self) -> str:
        return topics.TOPIC_TYPES[self.topic]


@dataclass(frozen=True)
class Report:
    """What a period has to say on /diagnostics besides hold and recovery (see ``report``).

    ``problem``: an input was not used this period (ERROR, OK again once it is gone);
    ``event``: said once, as ERROR, the first period it appears (e.g. an alarm), with
    ``event_values``; ``latched``: while non-empty, the once-a-second status is ERROR with
    this message; ``values``: extra key/values of every status."""

    problem: str = ""
    event: str = ""
    event_values: tuple[tuple[str, str], ...] = ()
    latched: str = ""
    values: tuple[tuple[str, object], ...] = ()


@dataclass(frozen=True)
class StageSpec:
    """A stage of the graph, declared once (module docstring)."""

    name: str                                   # ROS node name and config-YAML section
    package: str                                # holds config/<config_file>
    config_file: str
    params: Mapping[str, ParamSpec]             # descriptors; defaults live in the YAML
    inputs: tuple[In, ...]
    outputs: tuple[Out, ...]
    build: Callable[[Mapping[str, Any]], Any]   # parameters -> the algorithm (its state)
    step: Callable[[Any, Mapping[str, Any], Mapping[str, Any]], Mapping[str, Fields]]
    #: what a hold republishes before the first valid period (None: nothing, the stage
    #: stays silent until its inputs are valid)
    initial: Callable[[Mapping[str, Any]], Mapping[str, Fields]] | None = None
    #: called after each computed period with the algorithm (None: nothing to report)
    report: Callable[[Any], Report] | None = None
    summary: str = ""                           # one line for docs/architecture.md
    aliases: tuple[str, ...] = field(default=())
    #: parameters a running node refuses to change (the rest: applied from the next period
    #: by rebuilding the algorithm, its state reset; see ftc_common.stage_node)
    read_only: frozenset[str] = frozenset({"vehicle", "period", "scenario"})

    def current(self, params: Mapping[str, Any]) -> tuple[In, ...]:
        """The inputs of stamp t_k a stage run with ``params`` reads."""
        return tuple(i for i in self.inputs if not i.previous and not i.latched
                     and (i.when is None or i.when(params)))

    def latched(self, params: Mapping[str, Any]) -> tuple[In, ...]:
        """The once-published inputs (the newest message each) a stage run with ``params`` reads."""
        return tuple(i for i in self.inputs if i.latched and (i.when is None or i.when(params)))

    def previous(self, params: Mapping[str, Any]) -> tuple[In, ...]:
        """The inputs of stamp t_k-1 a stage run with ``params`` reads."""
        return tuple(i for i in self.inputs if i.previous and (i.when is None or i.when(params)))

    def output(self, key: str) -> Out:
        for out in self.outputs:
            if out.key == key:
                return out
        raise KeyError(f"{self.name} has no output {key!r}; outputs: {[o.key for o in self.outputs]}")


@dataclass(frozen=True)
class StageExecution:
    """How a stage node runs (every stage; :class:`ftc_common.stage_node.StageNode`), the
    parameters of section ``stage_execution`` of ``ftc_common/config/stage_execution.yaml``
    (``scripts/ftc run`` sets them per run; read-only at run time).

    ``lockstep``: a period is computed once every current input of one stamp has arrived
    (and the previous period's outputs it needs); outputs carry that stamp. ``timed``: every
    ``timed_period_s`` of node time (sim time under use_sim_time) the stage computes with the
    newest message of each input, outputs stamped with the tick's time; an input older than
    ``max_input_age_s`` then is refused (hold + ERROR), and the stamps of the inputs used go
    out on /ftc/stage_inputs so that reprocess feeds the same messages."""

    execution: str = param("lockstep", "lockstep (inputs of one stamp) | timed (own period, "
                           "newest inputs)", choices=("lockstep", "timed"))
    timed_period_s: float = param(0.01, "[s] timed execution: the period of the stage's ticks "
                                  "(node time)", 1e-4, 1.0)
    max_input_age_s: float = param(0.05, "[s] timed execution: an input older than this at a "
                                   "tick is refused (hold + ERROR)", 0.0, 10.0)


#: the execution parameters' names (not the stage's own: build and step never see them)
EXECUTION_PARAMS: frozenset[str] = frozenset(f.name for f in fields(StageExecution))


def without_execution(p: Mapping[str, Any]) -> dict[str, Any]:
    """A node's parameters less the execution ones (what its stage spec is built from)."""
    return {k: v for k, v in p.items() if k not in EXECUTION_PARAMS}


def time_fields(t: float) -> Fields:
    """builtin_interfaces/Time fields of ``t`` seconds, rounded to the nanosecond."""
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def stamp_seconds(stamp: Any) -> float:
    """Seconds of a builtin_interfaces/Time (or a stand-in with sec and nanosec)."""
    return stamp.sec + stamp.nanosec * 1e-9


def order_stages(specs: list[StageSpec], params: Mapping[str, Mapping[str, Any]],
                 provided: set[str]) -> list[StageSpec]:
    """The specs in an order where each stage's current inputs are published before it runs:
    by ``provided`` (the simulator's topics) or by a stage earlier in the list. Stages that
    do not depend on each other keep their given order. ValueError on an input nobody
    publishes or a cycle."""
    done = set(provided)
    pending = list(specs)
    ordered: list[StageSpec] = []
    while pending:
        for spec in pending:
            if all(i.topic in done for i in spec.current(params[spec.name])):
                ordered.append(spec)
                done.update(o.topic for o in spec.outputs)
                pending.remove(spec)
                break
        else:
            missing = {s.name: sorted(i.topic for i in s.current(params[s.name]) if i.topic not in done)
                       for s in pending}
            raise ValueError(f"stages whose inputs nothing publishes first: {missing}")
    return ordered
