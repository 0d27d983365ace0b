"""Plausibility bounds (issue 10 item 6): one table, every read field bounded, checks cheap;
the headless executor holds on implausible input and on any exception of a step, and a
campaign counts a run whose stage held on an exception as crashed."""
from __future__ import annotations

import dataclasses
import math
import timeit
from types import SimpleNamespace

import pytest

from ftc_common import plausibility
from ftc_common.plausibility import BOUNDS, READS, compile_checks, violations


def _specs():
    from ftc_tools.configurations import stage_specs
    return stage_specs()


def _param_variants(spec):
    """Parameter sets that change what a spec reads (its ``when`` and READS callables)."""
    if spec.name == "smc_controller":
        return [{"use_fault_estimate": True}, {"use_fault_estimate": False}]
    if spec.name == "fault_monitor":
        return [{"fault_estimate_threshold": 0.0}, {"fault_estimate_threshold": 3.0}]
    return [{}]


def test_every_input_of_every_stage_has_its_reads_declared_and_bounded():
    for spec in _specs().values():
        assert spec.name in READS, f"{spec.name} has no READS entry"
        for p in _param_variants(spec):
            for inp in spec.current(p) + spec.previous(p):
                assert inp.key in READS[spec.name], f"{spec.name}.{inp.key}: reads not declared"
                for path in plausibility.reads(spec.name, inp.key, p):
                    assert path in BOUNDS.get(inp.type_name, {}), \
                        f"{spec.name}.{inp.key} reads {inp.type_name} {path}: no bound"
            compile_checks(spec, p)     # builds (KeyError on an unbounded field)


def test_every_bound_is_ordered_and_explained():
    for type_name, fields in BOUNDS.items():
        for path, b in fields.items():
            assert b.lo < b.hi and b.why and len(b.why) > 20, (type_name, path)


class _Tracer:
    """A message stand-in that records the attribute paths read (leaves returned as they are)."""

    def __init__(self, obj, prefix: str, seen: set) -> None:
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_prefix", prefix)
        object.__setattr__(self, "_seen", seen)

    def __getattr__(self, name):
        value = getattr(self._obj, name)
        path = f"{self._prefix}{name}"
        if isinstance(value, SimpleNamespace):
            return _Tracer(value, path + ".", self._seen)
        self._seen.add(path)
        return value


@pytest.mark.parametrize("configuration", ["nominal", "passive_ftc", "no_ftc", "active_ftc",
                                           "combined_ftc"])
def test_the_fields_each_step_reads_are_the_declared_ones(configuration, monkeypatch):
    """Run every stage of the configuration with tracing stand-ins (a fault scenario, so the
    monitor alarms and rear steering runs too): what a step reads is what READS says."""
    from ftc_tools import headless

    seen: dict[tuple[str, str], set] = {}

    def traced(spec):
        # a latched input (the reference path) is checked whole when it is rebuilt, and the
        # stage keeps what it derived from it while the message object is the same one
        latched = {i.key for i in spec.inputs if i.latched}

        def step(algorithm, p, inputs):
            wrapped = {k: (m if m is None or k in latched else
                           _Tracer(m, "", seen.setdefault((spec.name, k), set())))
                       for k, m in inputs.items()}
            return spec.step(algorithm, p, wrapped)
        return dataclasses.replace(spec, step=step)

    original = headless.HeadlessStage.__init__

    def init(self, spec, p):
        original(self, traced(spec), p)
    monkeypatch.setattr(headless.HeadlessStage, "__init__", init)
    # the generic loop: its stages run the traced steps (the compiled loop of passive_ftc and
    # no_ftc runs the same kernels without them)
    run = headless.run_headless("chen2019_case1_lane_change", configuration, duration_s=3.0,
                                record=False, fused=False)
    for (stage, key), paths in seen.items():
        read = {p for p in paths if not p.startswith("header.")}
        declared = set(plausibility.reads(stage, key, run.params[stage]))
        assert read <= declared, f"{stage}.{key} reads {sorted(read - declared)} unchecked"
    specs = _specs()
    for node in run.params:
        for inp in specs[node].current(run.params[node]) + specs[node].previous(run.params[node]):
            assert (node, inp.key) in seen or not plausibility.reads(node, inp.key, run.params[node])


# --- the check --------------------------------------------------------------------------------

def _spec():
    from ftc_observer.stages import OBSERVER
    return OBSERVER


def _path(**kw):
    f = dict(lateral_offset=0.1, heading_error=0.0, curvature=0.01, longitudinal_speed=20.0,
             reference_speed=20.0)
    f.update(kw)
    return SimpleNamespace(**f)


def _inputs(path=None, yaw=0.1, dr=0.0, cmd=None):
    return {"path": path or _path(),
            "imu": SimpleNamespace(angular_velocity=SimpleNamespace(z=yaw)),
            "actuators": SimpleNamespace(rear_steer_angle=dr), "cmd": cmd}


CHECKS = None


def _checks():
    global CHECKS
    if CHECKS is None:
        CHECKS = compile_checks(_spec(), {})
    return CHECKS


@pytest.mark.parametrize("value, ok", [(0.0, True), (99.999, True), (-100.0, True),
                                       (100.001, False), (-100.5, False), (1e30, False),
                                       (-1e30, False), (math.nan, False), (math.inf, False),
                                       (-math.inf, False), ("1.0", False), (None, False)])
def test_a_value_outside_its_range_is_refused_naming_topic_field_value_and_range(value, ok):
    bad = violations(_checks(), _inputs(_path(lateral_offset=value)))
    assert (bad == []) == ok
    if not ok:
        text = plausibility.describe(bad)
        assert "/sensors/path_measurement" in text and "lateral_offset" in text
        assert "[-100, 100] m" in text and repr(value)[:4] in text


def test_every_bad_field_is_named_once_and_absent_inputs_are_skipped():
    bad = violations(_checks(), _inputs(_path(curvature=2.0, longitudinal_speed=1e30), yaw=math.nan,
                                        cmd=SimpleNamespace(front_steer=5.0, yaw_moment=0.0)))
    assert [v.field for v in bad] == ["curvature", "longitudinal_speed", "angular_velocity.z",
                                      "front_steer"]
    assert violations(_checks(), _inputs(cmd=None)) == []    # the first period has no command
    # reversing a little is allowed, fast reversing is not
    assert violations(_checks(), _inputs(_path(longitudinal_speed=-4.9))) == []
    assert violations(_checks(), _inputs(_path(longitudinal_speed=-5.1)))


def test_arrays_are_checked_element_by_element_and_by_length():
    from ftc_observer.stages import FAULT_ESTIMATOR
    checks = compile_checks(FAULT_ESTIMATOR, {})
    state = SimpleNamespace(sideslip=0.0, yaw_rate=0.0, heading_error=0.0, lateral_offset=0.0,
                            longitudinal_speed=20.0, injection=[0.0, 0.0, 0.0, 0.0])
    rest = {"path": _path(), "actuators": SimpleNamespace(rear_steer_angle=0.0), "cmd": None}
    assert violations(checks, {"state": state, **rest}) == []
    for injection, word in (([0.0, 1e30, 0.0, 0.0], "injection[1]"), ([0.0] * 3, "length 3"),
                            ([0.0] * 100000, "length 100000"), ([0.0, "x", 0.0, 0.0], "malformed"),
                            (3.0, "malformed")):
        bad = violations(checks, {"state": SimpleNamespace(**{**vars(state), "injection": injection}),
                                  **rest})
        assert len(bad) == 1 and word in bad[0].field, (injection, bad)


def test_the_check_costs_microseconds_per_period():
    """Timed on real rclpy messages of one period of combined_ftc (every stage's inputs)."""
    from ftc_tools import headless
    from ftc_tools.configurations import configuration as find
    from ftc_common.ros_io import message_class

    run = headless.run_headless("chen2019_case1_lane_change", "combined_ftc", duration_s=0.2)
    rows = run.recorded.rows
    specs = _specs()

    def rcl(topic, stand_in):
        from ftc_common.topics import TOPIC_TYPES
        cls = message_class(TOPIC_TYPES[topic])
        return _to_rcl(cls, stand_in)

    total = 0.0
    for node in find("combined_ftc").nodes:
        spec, p = specs[node.name], run.params[node.name]
        checks = compile_checks(spec, p)
        at = {topic: sorted(rows[topic]) for topic in rows}
        inputs = {i.key: rcl(i.topic, rows[i.topic][at[i.topic][10]]) for i in spec.current(p)}
        inputs.update({i.key: rcl(i.topic, rows[i.topic][at[i.topic][9]]) for i in spec.previous(p)})
        assert violations(checks, inputs) == []
        n = 2000
        per = timeit.timeit(lambda c=checks, i=inputs: violations(c, i), number=n) / n
        total += per
        print(f"{node.name}: {per * 1e6:.2f} us")
    print(f"combined_ftc, all six stages: {total * 1e6:.1f} us per period")
    assert total < 1e-3     # < 1 ms of a 10 ms period even on a slow machine (measured ~10 us)


def _to_rcl(cls, stand_in):
    """The rclpy message of a headless stand-in (nested namespaces filled recursively)."""
    msg = cls()
    for name, value in vars(stand_in).items():
        if name == "header":
            continue
        if isinstance(value, SimpleNamespace):
            setattr(msg, name, _to_rcl(type(getattr(msg, name)), value))
        else:
            setattr(msg, name, value)
    return msg


# --- the headless executor ---------------------------------------------------------------------

def _toy_spec(step):
    from ftc_common import topics
    from ftc_common.stage_spec import In, StageSpec
    from ftc_controller.stages import BASELINE
    return StageSpec(name="baseline_controller", package="ftc_controller",
                     config_file="baseline_controller.yaml", params={},
                     inputs=(In("path", topics.PATH_MEASUREMENT), In("imu", topics.IMU)),
                     outputs=BASELINE.outputs, build=lambda p: None, step=step,
                     initial=lambda p: {"steer": {"angle": 0.0},
                                        "torques": {"total_force_demand": 0.0}})


def test_headless_stage_holds_on_implausible_input_and_on_any_exception():
    from ftc_common import topics
    from ftc_tools.headless import HeadlessStage, time_stamp

    calls = []

    def step(algorithm, p, i):
        calls.append(i["path"].lateral_offset)
        if i["path"].lateral_offset == 7.0:
            raise ZeroDivisionError("boom")
        return {"steer": {"angle": i["path"].lateral_offset / 100}, "torques": {"total_force_demand": 1.0}}

    stage = HeadlessStage(_toy_spec(step), {})
    imu = SimpleNamespace(angular_velocity=SimpleNamespace(z=0.0))
    outs = []
    for k, e in enumerate([1.0, 1e30, math.nan, 7.0, 7.0, 2.0]):
        bus = {topics.PATH_MEASUREMENT: _path(lateral_offset=e), topics.IMU: imu}
        outs.append(stage.run(time_stamp(0.01 * k), bus, {})[topics.FRONT_STEER_CMD].angle)
    assert calls == [1.0, 7.0, 7.0, 2.0]           # implausible values never reach the step
    assert outs == [0.01, 0.01, 0.01, 0.01, 0.01, 0.02]
    assert stage.counters == {"steps": 2, "held": 4, "invalid": 2, "exceptions": 2}
    record = stage.exception_record()
    assert record["count"] == 2 and record["messages"] == {"ZeroDivisionError: boom": 2}
    assert "ZeroDivisionError: boom" in record["traceback"] and "Traceback" in record["traceback"]


def test_a_run_whose_stage_held_on_an_exception_is_a_crashed_campaign_run(monkeypatch):
    from ftc_tools import campaign, headless

    def run_headless(*args, **kwargs):
        return SimpleNamespace(stage_exceptions={"observer": {
            "count": 3, "messages": {"ValueError: The poles you've chosen can't be placed": 3},
            "traceback": "Traceback (most recent call last):\n  ...place_poles\nValueError: x\n"}})
    monkeypatch.setattr(headless, "run_headless", run_headless)
    config = campaign.load_campaign()
    spec = campaign.draw_runs(config, 1, seed=1)[0]
    result = campaign.run_or_crash(spec, config)
    assert campaign.is_crashed(result)
    assert "observer x3" in result["error"] and "poles" in result["error"]
    assert "place_poles" in result["traceback"]
