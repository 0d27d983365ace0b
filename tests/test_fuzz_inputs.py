"""Fuzz the inputs of a live graph (issue 10 item 6): >= 10,000 random, extreme and malformed
values on every input topic of combined_ftc (every stage runs), read by the stages.

Method: the corrupted message *replaces* the real one of a chosen period at its source, so
it carries the live period's stamp and is the one the stages read (nothing is stale or
dropped, and no real copy races it): the simulator's ``_publish`` (its sensor topics) and the
producing stage node's ``publish`` (state estimate, fault estimate, upper-layer command,
monitor status) are wrapped; on a chosen period the wrapper publishes a deep copy with every
number of the message replaced (the node's own message, which a hold republishes, is never
touched). One topic per period, round robin (every period from k = 3 on carries one
corrupted message; ~460 periods give the 10,000 values: the harness steps ~16 periods per
second). Values per float field: NaN, +-inf, +-1e30, 0, the bound itself and the next float
inside and outside it (``nextafter``), a uniform draw inside, a random huge magnitude;
float arrays: the right length with such values, a wrong length (one short, one long) or a
huge array (rclpy serialises fixed-size arrays at their declared length, so what a stage
reads is taken from the message as the test's listener received it, same bytes); the uint8
``mode``: 0, 1, 2, 3, 255 (a float in a uint8 field aborts rclpy's C conversion: not sent).

The expected rejections are counted per field: for every stage input on the corrupted
topic (period k; k+1 for a previous-period input), the read fields (plausibility.READS) of
the received message outside their bound. Asserted: the graph stepped every period and every
stage answered every period (no node died, the simulator never timed out), no exception in
any stage, every command the simulator received and every PlantInputs it integrated are
finite and within the command bounds, and the ``invalid`` counters on /diagnostics equal the
injected bad values the stages read plus the rejections of derived values (an extreme but
plausible injected value integrated by the observer can drive its estimate out of range; the
downstream stage refuses it: attributed by topic and stamp from the ``rejected`` key/value of
the ERROR statuses).
"""
from __future__ import annotations

import copy
import math
import operator
import time

import numpy as np
from ftc_common import plausibility, topics
from ftc_common.ros_io import nanoseconds_from_time

SCENARIO = "chen2019_case1_lane_change"
CONFIGURATION = "combined_ftc"
MIN_VALUES = 10_000
#: topic -> the node that publishes it (None: the simulator)
TARGETS = {topics.PATH_MEASUREMENT: "path_tracker", topics.IMU: None, topics.ACTUATOR_STATE: None,
           topics.SENSED_ODOM: None, topics.STATE_ESTIMATE: "observer",
           topics.FAULT_ESTIMATE: "fault_estimator", topics.UPPER_COMMAND: "smc_controller",
           topics.MONITOR_STATUS: "fault_monitor"}
#: what the plant receives: the vehicle's command topics (the command gate's output) -> type
COMMANDS = {topics.GATED[t]: topics.TOPIC_TYPES[t] for t in (
    topics.FRONT_STEER_CMD, topics.REAR_STEER_CMD, topics.WHEEL_TORQUE_CMD)}
FIRST_K = 3            # corrupt from this sample on (the first ones start the chain)


class Corrupter:
    """Replaces every number of a message copy with a fuzz value; counts what it wrote."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.values = 0          # numbers written into published messages
        self.kinds: dict[str, int] = {}

    def _pool(self, b: plausibility.Bound | None) -> list[float]:
        lo, hi = (b.lo, b.hi) if b is not None else (-1.0, 1.0)
        r = self.rng
        return [math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0, float(lo), float(hi),
                float(np.nextafter(lo, -np.inf)), float(np.nextafter(hi, np.inf)),
                float(np.nextafter(lo, np.inf)), float(np.nextafter(hi, -np.inf)),
                float(r.uniform(lo, hi)),
                float(r.choice([-1, 1]) * 10.0 ** r.uniform(3, 300))]

    def value(self, b: plausibility.Bound | None) -> float:
        pool = self._pool(b)
        i = int(self.rng.integers(len(pool)))
        self.kinds[str(i)] = self.kinds.get(str(i), 0) + 1
        self.values += 1
        return pool[i]


def _corrupt_message(c: Corrupter, msg, topic: str):
    out = copy.deepcopy(msg)
    type_name = topics.TOPIC_TYPES[topic]
    _walk(c, out, type_name, plausibility.BOUNDS.get(type_name, {}), "")
    return out


def _walk(c: Corrupter, msg, type_name: str, bounds: dict, prefix: str) -> None:
    for name, kind in type(msg).get_fields_and_field_types().items():
        path = f"{prefix}{name}"
        if name == "header" or kind.startswith("builtin_interfaces"):
            continue
        b = bounds.get(path)
        if kind == "double":
            setattr(msg, name, c.value(b))
        elif kind.startswith("double[") and kind.endswith("]"):
            n = int(kind[7:-1])
            choice = c.rng.random()
            if choice < 0.7:
                setattr(msg, name, [c.value(b) for _ in range(n)])
            elif choice < 0.97:
                m = n - 1 if c.rng.random() < 0.5 else n + 1
                setattr(msg, name, [c.value(b) for _ in range(m)])
            else:
                setattr(msg, name, np.full(100_000, 1e30))
                c.values += 1
        elif kind == "uint8" and name == "mode":
            setattr(msg, name, int(c.rng.choice([0, 1, 2, 3, 255])))
            c.values += 1
        elif "/" in kind and "[" not in kind and "sequence" not in kind:
            _walk(c, getattr(msg, name), type_name, bounds, f"{path}.")


def _bad(value, b: plausibility.Bound) -> bool:
    """Outside the bound (independent of plausibility.violations: the test's own reading)."""
    if b.size is None:
        return not (isinstance(value, (int, float)) and b.lo <= value <= b.hi)
    values = [float(x) for x in value]
    return len(values) != b.size or not all(b.lo <= x <= b.hi for x in values)


def _base_field(field: str) -> str:
    return field.split("[")[0].split(" (")[0]


def test_fuzzed_inputs_are_refused_and_nothing_implausible_reaches_the_plant(tmp_path):
    from ftc_tools.configurations import stage_specs
    from ftc_tools.testing import start_graph

    t0 = time.monotonic()
    graph = start_graph(SCENARIO, CONFIGURATION, tmp_path / "fuzz", history=100_000)
    try:
        period_ns = round(graph.period * 1e9)
        specs = stage_specs()
        stages = [n.name for n in graph.configuration.nodes]
        params = {name: graph.nodes[name].p for name in stages}
        corrupter = Corrupter(seed=20261217)
        order = list(TARGETS)
        schedule: dict[int, str] = {}          # sample k -> topic corrupted at k
        injected: dict[tuple[str, int], int] = {}   # (topic, k) -> values written
        n_steps = graph.sim.sim.n_steps
        stop: list[bool] = []                  # non-empty: enough values, no more corruption
        k = FIRST_K
        while k < n_steps - 2:
            schedule[k] = order[len(schedule) % len(order)]
            k += 1

        def corrupting(publish, only: str | None):
            def wrapper(topic, msg):
                if (only is None or topic == only) and topic in TARGETS and hasattr(msg, "header"):
                    kk = round(nanoseconds_from_time(msg.header.stamp) / period_ns)
                    if not stop and schedule.get(kk) == topic and (topic, kk) not in injected:
                        before = corrupter.values
                        msg = _corrupt_message(corrupter, msg, topic)
                        injected[(topic, kk)] = corrupter.values - before
                publish(topic, msg)
            return wrapper

        sim = graph.sim
        sim._publish = corrupting(sim._publish, None)
        for topic, node in TARGETS.items():
            if node is not None:
                graph.nodes[node].publish = corrupting(graph.nodes[node].publish, topic)

        received: list[tuple[str, tuple[float, ...]]] = []
        on_command = sim._on_command

        def record_command(topic, msg):
            received.append((topic, msg))
            on_command(topic, msg)
        # the subscriptions call sim._on_command through their lambdas: wrap the method
        sim._on_command = record_command

        plant_inputs = []
        periods = 0
        after = 0
        while not graph.done and graph.sim.sim.k < n_steps - 1 and after < 3:
            graph.step()
            periods += 1
            i = sim.inputs
            plant_inputs.append((float(i.front_steer), float(i.rear_steer),
                                 float(i.rear_steer_torque), *map(float, i.wheel_torque)))
            if corrupter.values >= MIN_VALUES:
                stop.append(True)
                after += 1
        last_k = graph.sim.sim.k
        wall = time.monotonic() - t0

        # ---- nobody died: every period stepped and answered by every stage ---------------
        assert sim.counters["timeouts"] == 0 and sim.counters["late_commands"] == 0
        for name in stages:
            node = graph.nodes[name]
            assert node.context.ok()
            for out in specs[name].outputs:
                assert node.published[out.topic] == last_k + 1, (name, out.topic)
            assert node.counters["exceptions"] == 0, (name, node.exceptions)

        # ---- nothing implausible reached the plant -----------------------------------------
        assert len(received) >= 3 * last_k
        for topic, msg in received:
            for path, b in plausibility.BOUNDS[COMMANDS[topic]].items():
                v = operator.attrgetter(path)(msg)
                assert math.isfinite(v) and b.lo <= v <= b.hi, (topic, path, v)
        arr = np.array(plant_inputs)
        assert np.all(np.isfinite(arr))
        assert np.all(np.abs(arr[:, :2]) <= 1.0) and np.all(np.abs(arr[:, 2:]) <= 5000.0)
        assert sim.counters["nan_commands"] == 0

        # ---- the rejections ------------------------------------------------------------------
        msgs_at = {topic: {nanoseconds_from_time(m.header.stamp): m for m in graph.messages(topic)}
                   for topic in TARGETS}
        expected = {name: 0 for name in stages}
        read_values = 0
        for (topic, kk) in injected:
            msg = msgs_at[topic].get(kk * period_ns)
            assert msg is not None, f"the listener did not receive the corrupted {topic} at k={kk}"
            for name in stages:
                for inp in specs[name].inputs:
                    if inp.topic != topic or inp not in (specs[name].current(params[name])
                                                         + specs[name].previous(params[name])):
                        continue
                    if inp.previous and kk + 1 > last_k:
                        continue
                    bounds = plausibility.BOUNDS[inp.type_name]
                    for path in plausibility.reads(name, inp.key, params[name]):
                        read_values += 1
                        if _bad(operator.attrgetter(path)(msg), bounds[path]):
                            expected[name] += 1
        # what /diagnostics says: the counters, and each refusal's topic and field by stamp
        statuses = [(nanoseconds_from_time(a.header.stamp), s) for a in graph.messages(topics.DIAGNOSTICS)
                    for s in a.status]
        counted = {name: max([int(kv.value) for _, s in statuses if s.hardware_id == name
                              for kv in s.values if kv.key == "invalid"] or [0]) for name in stages}
        attributed = {name: 0 for name in stages}
        derived: list[str] = []
        for stamp, s in statuses:
            if s.hardware_id not in attributed:
                continue
            rejected = next((kv.value for kv in s.values if kv.key == "rejected"), "")
            for entry in filter(None, rejected.split(", ")):
                topic, _, field = entry.partition(" ")
                kk = round(stamp / period_ns)
                spec = specs[s.hardware_id]
                previous = any(i.topic == topic and i.previous for i in spec.inputs)
                if (topic, kk - 1 if previous else kk) in injected:
                    attributed[s.hardware_id] += 1
                else:
                    derived.append(f"{s.hardware_id} k={kk} {topic} {_base_field(field)}")
        for name in stages:
            assert graph.nodes[name].counters["invalid"] == counted[name], name
        print(f"\nfuzz: {corrupter.values} values in {len(injected)} corrupted messages over "
              f"{periods} periods ({wall:.1f} s wall); {read_values} of them read by a stage, "
              f"{sum(expected.values())} of those out of range; rejections on /diagnostics "
              f"{counted} (injected {attributed}, derived {len(derived)}); "
              f"commands checked {len(received)}")
        if derived:
            print("derived rejections (first 10):", derived[:10])
        assert corrupter.values >= MIN_VALUES
        assert attributed == expected
        assert {n: counted[n] - attributed[n] for n in stages} == \
            {n: sum(1 for d in derived if d.startswith(n + " ")) for n in stages}
        # derived rejections come from stage outputs only, never from the simulator's topics
        assert all(d.split()[2] not in {t for t, node in TARGETS.items() if node is None}
                   for d in derived)
    finally:
        graph.close()


def test_an_exception_of_a_stage_holds_its_output_is_reported_once_and_counted(tmp_path):
    """scipy's pole placement failing in the observer (as 1e30 m/s once made it) no longer
    ends the node: it holds, says ERROR with the exception's type and message once per
    distinct message, counts every one (``exceptions``), and computes again afterwards."""
    from ftc_tools.testing import start_graph

    graph = start_graph(SCENARIO, "passive_ftc", tmp_path / "exc", history=10_000)
    try:
        observer = graph.nodes["observer"]
        step = observer.algorithm.step
        failing = {"on": False}

        def broken(*args, **kwargs):
            if failing["on"]:
                raise ValueError("The poles you've chosen can't be placed.")
            return step(*args, **kwargs)
        observer.algorithm.step = broken
        graph.step(5)
        before = graph.latest(topics.STATE_ESTIMATE)
        failing["on"] = True
        graph.step(10)
        held = graph.messages(topics.STATE_ESTIMATE)[-10:]
        assert all(m.sideslip == before.sideslip and m.yaw_rate == before.yaw_rate for m in held)
        assert nanoseconds_from_time(held[-1].header.stamp) == graph.time_ns
        failing["on"] = False
        steps = observer.counters["steps"]
        graph.step(3)
        assert observer.counters["steps"] == steps + 3                 # computing again
        assert observer.counters["exceptions"] == 10 and observer.counters["held"] == 10
        assert observer.exceptions == {"ValueError: The poles you've chosen can't be placed.": 10}
        statuses = [s for a in graph.messages(topics.DIAGNOSTICS) for s in a.status
                    if s.hardware_id == "observer"]
        errors = [s for s in statuses if s.level == b"\x02"]
        assert len(errors) == 1 and "ValueError" in errors[0].message and "poles" in errors[0].message
        values = {kv.key: kv.value for kv in errors[0].values}
        assert values["exception_type"] == "ValueError" and values["exceptions"] == "1"
        assert statuses[-1].level == b"\x00" and "valid input again" in statuses[-1].message
        assert graph.sim.counters["timeouts"] == 0
    finally:
        graph.close()
