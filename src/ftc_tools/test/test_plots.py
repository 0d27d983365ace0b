"""ftc_tools.plots and ``scripts/ftc plot`` on small synthesised run directories.

The bags are written with ftc_tools.bag_io.BagWriter from rclpy-serialised messages whose
values are known closed forms, so the plotted data can be checked against them.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ftc_common import topics

SCENARIOS = Path(__file__).resolve().parents[2] / "vehicle_sim" / "scenarios"
DT = 0.01
DURATION = 3.0
ONSET = 2.0           # the case-2 scenario's dynamic_input: 2000 N m at 0.5 Hz from 2 s
E_AMP = 0.25          # lateral offset amplitude [m]


def _stamp(msg_time, t: float) -> None:
    msg_time.sec = int(math.floor(t))
    msg_time.nanosec = int(round((t - math.floor(t)) * 1e9))


def _write_bag(bag: Path, full: bool) -> None:
    """DURATION s of a run at 100 Hz; ``full=False`` leaves out the seed-000 chain's topics (as nominal)."""
    from ftc_msgs.msg import (ActuatorState, FaultEstimate, FaultEvent, PathMeasurement,
                              StateEstimate, SteeringCommand, UpperLayerCommand, WheelTorques)
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rclpy.serialization import serialize_message

    from ftc_tools.bag_io import BagWriter

    writer = BagWriter(bag)
    try:
        for topic, msgtype in topics.TOPIC_TYPES.items():
            writer.add_topic(topic, msgtype, latched=topic in topics.LATCHED)

        def put(topic, msg, t):
            writer.write(topic, int(round(t * 1e9)), serialize_message(msg))

        ref = PathMsg()
        ref.header.frame_id = "map"
        for x in np.linspace(0.0, 100.0, 51):
            pose = PoseStamped()
            pose.pose.position.x = float(x)
            ref.poses.append(pose)
        put(topics.REFERENCE_PATH, ref, 0.0)
        event = FaultEvent(kind="dynamic_input", target="body", magnitude=2000.0, frequency=0.5,
                           active=False)
        _stamp(event.onset, ONSET)
        put(topics.FAULT_EVENTS, event, 0.0)

        for k in range(int(round(DURATION / DT)) + 1):
            t = k * DT
            if abs(t - ONSET) < DT / 2:
                event.active = True
                _stamp(event.header.stamp, t)
                put(topics.FAULT_EVENTS, event, t)
            e = E_AMP * math.sin(math.pi * t)
            beta = 0.01 * math.sin(2.0 * t)
            odom = Odometry()
            _stamp(odom.header.stamp, t)
            odom.pose.pose.position.x = 20.0 * t
            odom.pose.pose.position.y = e
            odom.twist.twist.linear.x = 20.0
            odom.twist.twist.linear.y = 20.0 * math.tan(beta)
            odom.twist.twist.angular.z = 0.05 * math.sin(t)
            put(topics.GROUND_TRUTH_ODOM, odom, t)
            pm = PathMeasurement(lateral_offset=e, heading_error=0.02 * math.cos(t), curvature=0.0,
                                 longitudinal_speed=20.0)
            _stamp(pm.header.stamp, t)
            put(topics.GROUND_TRUTH_PATH_MEASUREMENT, pm, t)
            act = ActuatorState(front_steer_angle=0.03 * math.sin(t))
            act.applied_torque.front_left = 30.0
            _stamp(act.header.stamp, t)
            put(topics.ACTUATOR_STATE, act, t)
            steer = SteeringCommand(angle=0.03 * math.sin(t))
            _stamp(steer.header.stamp, t)
            put(topics.FRONT_STEER_CMD, steer, t)
            wheels = WheelTorques(yaw_moment_achieved=100.0 * math.sin(t))
            wheels.torque.front_left = 30.0
            _stamp(wheels.header.stamp, t)
            put(topics.WHEEL_TORQUE_CMD, wheels, t)
            if full:
                est = StateEstimate(sideslip=0.9 * beta)
                _stamp(est.header.stamp, t)
                put(topics.STATE_ESTIMATE, est, t)
                g = 2.0 * math.sin(math.pi * (t - ONSET)) if t >= ONSET else 0.0
                fe = FaultEstimate(g_hat=[0.0, g, 0.0, 0.0])
                _stamp(fe.header.stamp, t)
                put(topics.FAULT_ESTIMATE, fe, t)
                up = UpperLayerCommand(front_steer=steer.angle, yaw_moment=110.0 * math.sin(t),
                                       reference_yaw_rate=0.04 * math.sin(t))
                _stamp(up.header.stamp, t)
                put(topics.UPPER_COMMAND, up, t)
    finally:
        writer.close()


def _make_run(root: Path, name: str, configuration: str, full: bool, scenario_file: Path) -> Path:
    run = root / name
    run.mkdir()
    _write_bag(run / "bag", full)
    (run / "metrics.json").write_text(json.dumps({
        "scenario": "chen2019_case2_circle", "configuration": configuration,
        "scenario_file": str(scenario_file), "lane_margin_m": 0.9}))
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("plot_runs")
    data = yaml.safe_load((SCENARIOS / "chen2019_case2_circle.yaml").read_text())
    data["duration_s"] = DURATION
    scenario_file = root / "short_circle.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    return {"passive": _make_run(root, "passive", "passive_ftc", True, scenario_file),
            "nominal": _make_run(root, "nominal", "nominal", False, scenario_file),
            "passive_again": _make_run(root, "passive_again", "passive_ftc", True, scenario_file)}


@pytest.fixture(scope="module")
def figures(runs):
    """The figures of passive + nominal, built once (not saved) for the data checks."""
    from ftc_tools.plots import load_run, make_figures

    return make_figures([load_run(runs["passive"]), load_run(runs["nominal"])])


def test_plot_runs_writes_every_figure(runs, tmp_path):
    from ftc_tools.plots import FIGURES, plot_runs

    out = tmp_path / "plots"
    written = plot_runs([runs["passive"], runs["nominal"]], out)
    assert [p.name for p in written] == [f"{name}.png" for name in FIGURES]
    for path in written:
        assert path.parent == out
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 20_000, path      # real content, not an empty canvas
    assert (out / "summary.png").stat().st_size > 100_000


def test_panels_show_the_bag_data(figures):
    ax = figures["lateral_offset"].axes[0]
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert len(lines) == 2                              # one curve per run
    t, e = np.asarray(lines[0].get_xdata()), np.asarray(lines[0].get_ydata())
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(DURATION)
    assert e.max() == pytest.approx(E_AMP, rel=1e-3) and e.min() == pytest.approx(-E_AMP, rel=1e-3)
    lo, hi = ax.get_ylim()
    assert lo < -E_AMP and hi > E_AMP and hi - lo < 4 * E_AMP
    # the fault onset is a vertical line at 2 s
    onsets = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2
              and np.ptp(ln.get_xdata()) == 0 and ln.get_xdata()[0] == pytest.approx(ONSET)]
    assert onsets
    # heading error in degrees
    psi = np.asarray(figures["heading_error"].axes[0].get_lines()[0].get_ydata())
    assert np.abs(psi).max() == pytest.approx(math.degrees(0.02), rel=1e-3)
    # sideslip from the odometry's body velocities, atan2(vy, vx), in degrees
    beta = np.asarray(figures["sideslip"].axes[0].get_lines()[0].get_ydata())
    assert np.abs(beta).max() == pytest.approx(math.degrees(0.01), rel=1e-2)


def test_fault_panel_overlays_the_injected_disturbance(figures):
    yaw = figures["fault_estimate"].axes[0]             # the yaw-rate channel comes first
    assert "yaw-rate" in yaw.get_ylabel() and "deg/s²" in yaw.get_ylabel()
    injected = [ln for ln in yaw.get_lines() if ln.get_linestyle() == "-."]
    assert len(injected) == 1
    t, y = np.asarray(injected[0].get_xdata()), np.asarray(injected[0].get_ydata())
    # 2000 N m / Iz 1000 kg m^2 = 2 rad/s^2, sin(2 pi 0.5 (t - 2)), zero before the onset
    assert np.all(y[t < ONSET] == 0.0)
    assert y.max() == pytest.approx(math.degrees(2.0), rel=1e-3)
    assert t[np.argmax(y)] == pytest.approx(2.5, abs=DT)
    estimate = np.asarray(yaw.get_lines()[0].get_ydata())    # the synthetic g_hat equals it
    assert estimate == pytest.approx(y, abs=1e-6)


def test_runs_without_estimates_skip_those_figures(runs):
    from ftc_tools.plots import load_run, make_figures

    names = set(make_figures([load_run(runs["nominal"])]))
    assert "fault_estimate" not in names               # nominal has no /ftc/fault_estimate
    assert {"summary", "path", "lateral_offset", "sideslip", "wheel_torques", "yaw_rate"} <= names


def test_legend_uses_configuration_or_run_name(runs, figures):
    from ftc_tools.plots import label_runs, load_run

    legend = [t.get_text() for t in figures["summary"].legends[0].get_texts()]
    assert legend == ["passive_ftc", "nominal", "fault onset"]
    repeated = [load_run(runs["passive"]), load_run(runs["passive_again"])]
    label_runs(repeated)          # the same configuration twice: the run directories' names
    assert [r.label for r in repeated] == ["passive", "passive_again"]
    assert repeated[0].color != repeated[1].color


def test_cli_plot(runs, tmp_path, capsys):
    from ftc_tools.cli import main

    assert main(["plot", str(runs["passive"]), str(runs["nominal"])]) == 0
    printed = capsys.readouterr().out.split()
    assert printed and all(Path(p).is_file() for p in printed)
    assert Path(printed[0]).parent == runs["passive"] / "plots"     # default --out

    assert main(["plot", str(runs["passive"]), str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path) in err and "not a run directory" in err
    assert not (tmp_path / "x").exists()                # refused before writing anything
    assert main(["plot", str(tmp_path / "missing")]) == 2
    assert "missing" in capsys.readouterr().err


def test_a_run_without_metrics_json_still_plots(runs, tmp_path):
    """A bare bag (no metrics.json): labelled by its directory, no injected curve, no failure."""
    import shutil

    from ftc_tools.plots import load_run, make_figures

    bare = tmp_path / "bare_run"
    shutil.copytree(runs["passive"] / "bag", bare / "bag")
    run = load_run(bare / "bag")                       # a bag directory is accepted too
    assert run.run_dir == bare and run.scenario is None and run.iz is None
    figures = make_figures([run])
    assert run.label == "bare_run"
    yaw = figures["fault_estimate"].axes[0]
    assert not [ln for ln in yaw.get_lines() if ln.get_linestyle() == "-."]
    assert any("not drawn" in t.get_text() for t in yaw.texts)
