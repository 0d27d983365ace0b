"""Re-run one stage's pure algorithm over a recorded bag and compare with what was recorded.

``scripts/ftc reprocess BAG --stage S [--params FILE] [--out BAG2]`` feeds the recorded inputs
of stage S, period by period (a timed run's: the messages the node used, by the stamps it
recorded on /ftc/stage_inputs), to the same stage function its node runs
(``<package>/stages.py``), built from the same parameters (the package's config defaults,
the run's ``DIR/params/<node>.yaml``, then ``--params``). It reports the largest absolute
difference per output field between the recomputed and the recorded outputs: zero (to
1e-9) with unchanged parameters, which shows the pure code and the nodes agree. With
``--out`` it writes a copy of the bag whose stage outputs are the recomputed ones, so another
tuning can be tried on yesterday's drive. Pure: no rclpy (messages are rosbags' own).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftc_common import topics
from ftc_common.node_config import config_defaults, read_ros_parameters
from ftc_common.stage_spec import StageSpec
from ftc_common.validation import InvalidInput


#: The stages reprocess accepts: CLI name -> node name (every spec's name and aliases work too).
STAGES: dict[str, str] = {"tracker": "path_tracker", "observer": "observer",
                          "fault_estimator": "fault_estimator",
                          "controller": "smc_controller", "allocator": "torque_allocator",
                          "monitor": "fault_monitor"}


def _spec(stage_name: str) -> StageSpec:
    from ftc_tools.configurations import stage_spec
    if stage_name not in STAGES:
        raise ValueError(f"unknown stage {stage_name!r}; choose one of {', '.join(STAGES)}")
    return stage_spec(STAGES[stage_name])


def stage_parameters(stage: StageSpec, bag: Path, params_file: Path | None) -> dict:
    """Config defaults, then the run's own ``params/<node>.yaml``, then ``params_file``."""
    p = config_defaults(stage.package, stage.config_file, stage.name)
    run_params = bag.parent / "params" / f"{stage.name}.yaml"
    if run_params.exists():
        p.update(read_ros_parameters(run_params, stage.name, required=False))
    if params_file is not None:
        p.update(_checked_params_file(stage, Path(params_file)))
    p.pop("use_sim_time", None)
    from ftc_common.stage_spec import without_execution
    return without_execution(p)


def _checked_params_file(stage: StageSpec, params_file: Path) -> dict:
    """``--params``: the node's ``ros__parameters`` (or a flat mapping name -> value), each
    value checked against the node's descriptors as a scenario's ``controller.params`` are
    (unknown name, type of the default, range, choices): ValueError in one sentence naming
    the file, the parameter and the allowed values, instead of a traceback from the stage."""
    import yaml

    from ftc_tools.configurations import check_node_params
    try:
        data = yaml.safe_load(params_file.read_text()) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ValueError(f"{params_file}: not a readable YAML file "
                         f"({' '.join(str(err).split())})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{params_file}: expected '{stage.name}: ros__parameters: "
                         f"{{name: value}}' or a mapping name: value, got {type(data).__name__}")
    extra = read_ros_parameters(params_file, stage.name, required=False)
    if not extra:   # a flat mapping name -> value is accepted too
        extra = data
    extra = {k: v for k, v in extra.items() if k != "use_sim_time"}
    where = str(params_file)
    try:
        check_node_params({stage.name: extra}, where)
    except ValueError as err:   # the key as the file spells it, not as a scenario would
        raise ValueError(str(err).replace(f"{where}: controller.params.", f"{where}: ", 1)) from None
    return extra


@dataclass
class ReprocessResult:
    stage: str
    periods: int
    held: int
    max_abs_diff: dict[str, float]          # "<topic>.<field>" -> max |recomputed - recorded|
    recomputed: dict[str, dict[int, dict]]   # output name -> stamp ns -> fields

    @property
    def max_diff(self) -> float:
        return max(self.max_abs_diff.values(), default=0.0)


def _parameter_changes(msg, node: str) -> dict[int, dict]:
    """Run-time parameter changes of ``node`` a /diagnostics message reports (StageNode):
    stamp ns of the first period computed with them -> the changed values."""
    import json

    from ftc_common.stage_node_keys import APPLIED_FROM_KEY, PARAMS_CHANGED_KEY
    out = {}
    for status in msg.status:
        if status.hardware_id != node:
            continue
        values = {kv.key: kv.value for kv in status.values}
        if APPLIED_FROM_KEY in values and PARAMS_CHANGED_KEY in values:
            out[int(values[APPLIED_FROM_KEY])] = json.loads(values[PARAMS_CHANGED_KEY])
    return out


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _numbers(value) -> np.ndarray | None:
    """Numeric content of a field (scalars, arrays, WheelValues, Time in s); None if not numeric."""
    if isinstance(value, dict):       # a nested message's fields (stage_spec)
        if "nanosec" in value:
            return np.array([value["sec"] + value["nanosec"] * 1e-9])
        if "front_left" in value:
            return np.array([value["front_left"], value["front_right"], value["rear_left"],
                             value["rear_right"]], float)
        return None
    if hasattr(value, "nanosec"):
        return np.array([value.sec + value.nanosec * 1e-9])
    if hasattr(value, "front_left"):
        return np.array([value.front_left, value.front_right, value.rear_left, value.rear_right], float)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    return arr.reshape(-1)


def _configurations_with(node: str) -> list[str]:
    from ftc_tools.configurations import CONFIGURATIONS
    return [c.name for c in CONFIGURATIONS.values() if any(n.name == node for n in c.nodes)]


def reprocess(bag: str | Path, stage_name: str, params_file: str | Path | None = None) -> ReprocessResult:
    """Recompute ``stage_name``'s outputs over ``bag`` (see the module docstring).

    ValueError (one sentence) for an unknown stage or parameter, and a bag that lacks the
    stage's outputs (its configuration had no such node) or one of its inputs; BadBag
    (:mod:`ftc_tools.bag_io`) for a bag that cannot be read whole.
    """
    from ftc_tools.bag_io import BadBag, read_bag

    stage = _spec(stage_name)
    bag = Path(bag)
    params = stage_parameters(stage, bag, Path(params_file) if params_file else None)
    algorithm = stage.build(params)
    current = {i.key: i.topic for i in stage.current(params)}
    previous_in = {i.key: i.topic for i in stage.previous(params)}
    latched_in = {i.key: i.topic for i in stage.latched(params)}
    outputs = {o.key: o.topic for o in stage.outputs}
    wanted = {*current.values(), *previous_in.values(), *outputs.values()}
    by_topic: dict[str, dict[int, object]] = {t: {} for t in wanted}
    #: latched topic -> [(receive time ns, message)] in bag order (a new path replaces the old)
    latched: dict[str, list] = {t: [] for t in latched_in.values()}
    changes: dict[int, dict] = {}       # stamp ns -> parameters changed from that period on
    #: timed execution: output stamp -> input key -> stamp of the message the node used
    used: dict[int, dict[str, int]] = {}
    for topic, t_ns, msg in read_bag(bag, wanted | set(latched) | {topics.DIAGNOSTICS, topics.STAGE_INPUTS},
                                     needs="reprocess needs the whole run"):
        if topic == topics.DIAGNOSTICS:
            changes.update(_parameter_changes(msg, stage.name))
        elif topic == topics.STAGE_INPUTS:
            if msg.node == stage.name:
                used[_stamp_ns(msg)] = {k: t.sec * 1_000_000_000 + t.nanosec
                                        for k, t in zip(msg.keys, msg.stamps)}
        elif topic in latched:
            latched[topic].append((t_ns, msg))
        else:
            by_topic[topic][_stamp_ns(msg)] = msg
    recorded_out = {name: by_topic[t] for name, t in outputs.items()}
    if not any(recorded_out.values()):
        raise ValueError(f"{bag} has no {', '.join(outputs.values())} messages, so its run had no "
                         f"{stage.name} node to compare with; only the configurations "
                         f"{', '.join(_configurations_with(stage.name))} have one")
    absent = sorted({*(t for t in {*current.values(), *previous_in.values()} if not by_topic[t]),
                     *(t for t, msgs in latched.items() if not msgs)})
    if absent:
        raise BadBag(f"{bag} has no {', '.join(absent)} messages, an input of stage {stage_name}")
    if used:        # a timed run: the periods the node computed, with the inputs it used
        stamps = sorted(used)
    else:           # lockstep: every stamp all current inputs have
        stamps = sorted(set.intersection(*(set(by_topic[t]) for t in current.values())))
    period = int(np.median(np.diff(stamps))) if len(stamps) > 1 else 0
    diffs: dict[str, float] = {}
    recomputed: dict[str, dict[int, dict]] = {name: {} for name in outputs}
    last = None
    held = 0
    for i, ts in enumerate(stamps):
        if ts in changes:       # a run-time parameter change, applied as the node did
            params = {**params, **changes[ts]}
            algorithm = stage.build(params)
        if used:
            stamp_of = used[ts]
            inputs = {k: by_topic[t].get(stamp_of.get(k, -1)) for k, t in current.items()}
            if any(v is None for v in inputs.values()):
                continue   # a message the node used is not in the bag
        else:
            inputs = {k: by_topic[t][ts] for k, t in current.items()}
        for k, t in latched_in.items():
            # the newest one received by the period's time (the first: published before it)
            received = [m for t_ns, m in latched[t] if t_ns <= ts] or [latched[t][0][1]]
            inputs[k] = received[-1]
        previous = {}
        for k, t in previous_in.items():
            if used:      # the newest one the node had (None before the first)
                previous[k] = by_topic[t].get(used[ts][k]) if k in used[ts] else None
            else:
                previous[k] = None if i == 0 else by_topic[t].get(ts - period)
        if not used and i > 0 and any(v is None for v in previous.values()):
            continue   # the node waits for the previous command too
        try:
            last = stage.step(algorithm, params, {**inputs, **previous})
        except InvalidInput:
            held += 1   # the node republishes its last output
            if last is None:
                continue
        for name, fields in last.items():
            recomputed[name][ts] = fields
            rec = recorded_out[name].get(ts)
            if rec is None:
                continue
            for field, value in fields.items():
                new, old = _numbers(value), _numbers(getattr(rec, field))
                if new is None or old is None or new.shape != old.shape:
                    continue
                key = f"{outputs[name]}.{field}"
                d = float(np.max(np.abs(new - old))) if new.size else 0.0
                if math.isnan(d):
                    d = 0.0 if np.array_equal(np.isnan(new), np.isnan(old)) else math.inf
                diffs[key] = max(diffs.get(key, 0.0), d)
    return ReprocessResult(stage_name, len(stamps), held, diffs, recomputed)


def write_reprocessed_bag(src: str | Path, dst: str | Path, result: ReprocessResult) -> int:
    """Copy ``src`` to a new bag ``dst`` with the stage's outputs replaced by the recomputed ones.

    Returns the number of messages replaced. Timestamps and every other message are kept.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ftc_tools.bag_io import make_typestore, open_reader

    stage = _spec(result.stage)
    out_topics = {o.topic: o.key for o in stage.outputs}
    dst = Path(dst)
    if dst.exists():
        raise ValueError(f"{dst} already exists; choose another --out")
    store = make_typestore()
    replaced = 0
    reader = open_reader(src, needs="reprocess needs the whole run", typestore=store)
    try:
        writer = Writer(dst, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        try:
            conns = {}
            for c in reader.connections:
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, typestore=store,
                                                    offered_qos_profiles=c.ext.offered_qos_profiles)
            for conn, t_ns, raw in reader.messages():
                if conn.topic in out_topics:
                    msg = reader.deserialize(raw, conn.msgtype)
                    fields = result.recomputed[out_topics[conn.topic]].get(_stamp_ns(msg))
                    if fields is not None:
                        _apply(msg, fields)
                        raw = store.serialize_cdr(msg, conn.msgtype)
                        replaced += 1
                writer.write(conns[conn.id], t_ns, raw)
        finally:
            writer.close()
    finally:
        reader.close()
    return replaced


def _apply(msg, fields: dict) -> None:
    for field, value in fields.items():
        current = getattr(msg, field)
        if isinstance(value, dict):         # a nested message (WheelValues, Time): its fields
            for name, v in value.items():
                setattr(current, name, type(getattr(current, name))(v))
        elif isinstance(current, np.ndarray):
            setattr(msg, field, np.asarray(value, dtype=current.dtype).copy())
        else:
            setattr(msg, field, type(current)(value))


def format_result(result: ReprocessResult) -> str:
    lines = [f"stage {result.stage}: {result.periods} periods recomputed"
             f"{f', {result.held} held on invalid input' if result.held else ''}",
             f"{'field':<52} {'max |recomputed - recorded|':>28}"]
    for key, d in sorted(result.max_abs_diff.items()):
        lines.append(f"{key:<52} {d:>28.3e}")
    lines.append(f"largest difference: {result.max_diff:.3e}"
                 f" ({'identical to 1e-9' if result.max_diff <= 1e-9 else 'differs'})")
    return "\n".join(lines)
