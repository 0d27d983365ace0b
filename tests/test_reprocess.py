"""Offline reprocessing of a recorded case-1 run: the pure stages reproduce the nodes exactly."""
from __future__ import annotations

import subprocess
from pathlib import Path
import sys

import pytest
import yaml

STAGES = ["observer", "fault_estimator", "controller", "allocator"]


@pytest.fixture(scope="module")
def case1(recorded_run):
    run_dir, _, _ = recorded_run("chen2019_case1_lane_change", "passive_ftc")
    return run_dir


@pytest.mark.parametrize("stage", STAGES)
def test_recomputed_outputs_equal_the_recorded_ones(case1, stage):
    from ftc_tools.reprocess import reprocess

    result = reprocess(case1 / "bag", stage)
    assert result.periods >= 2000          # 20 s at 10 ms, every period recomputed
    assert result.max_abs_diff, "no field was compared"
    # the figure: recorded and recomputed agree to 1e-9
    assert result.max_diff <= 1e-9, {k: v for k, v in result.max_abs_diff.items() if v > 1e-9}


def test_changed_gain_differs_and_the_new_bag_reads_back(case1, tmp_path):
    from ftc_tools.bag_io import bag_counts, read_bag
    from ftc_tools.reprocess import reprocess, write_reprocessed_bag

    params = tmp_path / "smc.yaml"
    params.write_text(yaml.safe_dump({"smc_controller": {"ros__parameters": {"wn": 2.0}}}))
    result = reprocess(case1 / "bag", "controller", params)
    assert result.max_abs_diff["/ftc/upper_command.yaw_moment"] > 1.0   # N m: another tuning
    out = tmp_path / "bag2"
    replaced = write_reprocessed_bag(case1 / "bag", out, result)
    assert replaced == 2 * result.periods          # upper command + front steer per period
    assert bag_counts(out) == bag_counts(case1 / "bag")
    new = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m.yaw_moment
           for _, _, m in read_bag(out, {"/ftc/upper_command"})}
    recomputed = result.recomputed["upper"]
    assert all(new[t] == f["yaw_moment"] for t, f in recomputed.items())


def test_cli_reports_and_refuses_bad_input(case1, tmp_path):
    ok = subprocess.run([sys.executable, "-m", "ftc_tools.cli", "reprocess", str(case1),
                         "--stage", "observer"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "identical to 1e-9" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "ftc_tools.cli", "reprocess", str(tmp_path),
                          "--stage", "observer"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


@pytest.fixture(scope="module")
def combined(recorded_run):
    """A double lane change with combined_ftc: its monitor uses both residuals (||g_hat|| > 3)."""
    run_dir, _, _ = recorded_run("haddad2014_double_lane_change", "combined_ftc")
    return run_dir


def test_monitor_recomputed_equals_recorded(combined):
    from ftc_tools.reprocess import reprocess

    result = reprocess(combined / "bag", "monitor")
    assert result.periods >= 1400          # 14 s at 10 ms
    fields = {"mode", "residual", "threshold", "fault_estimate_residual", "fault_estimate_threshold",
              "alarm", "alarm_time"}
    assert {k.split(".")[-1] for k in result.max_abs_diff} == fields
    assert result.max_diff <= 1e-9, {k: v for k, v in result.max_abs_diff.items() if v > 1e-9}
    assert any(f["alarm"] for f in result.recomputed["status"].values())   # the fault trips it


def test_monitor_with_a_higher_threshold_differs_and_the_new_bag_reads_back(combined, tmp_path):
    from ftc_tools.bag_io import read_bag
    from ftc_tools.reprocess import reprocess, write_reprocessed_bag

    params = tmp_path / "monitor.yaml"
    params.write_text(yaml.safe_dump({"fault_monitor": {"ros__parameters": {"fault_estimate_threshold": 1000.0}}}))
    result = reprocess(combined / "bag", "monitor", params)
    assert result.max_abs_diff["/ftc/monitor_status.alarm"] == 1.0
    assert result.max_abs_diff["/ftc/monitor_status.residual"] <= 1e-9     # same inputs
    assert not any(f["alarm"] for f in result.recomputed["status"].values())
    out = tmp_path / "bag2"
    assert write_reprocessed_bag(combined / "bag", out, result) == result.periods
    alarms = [m.alarm for _, _, m in read_bag(out, {"/ftc/monitor_status"})]
    assert len(alarms) == result.periods and not any(alarms)


def test_monitor_of_a_run_without_one_is_refused(case1):
    result = subprocess.run([sys.executable, "-m", "ftc_tools.cli", "reprocess", str(case1),
                             "--stage", "monitor"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "had no fault_monitor node" in lines[0], result.stderr
    assert "active_ftc, combined_ftc" in lines[0]


@pytest.mark.parametrize("content, words", [
    ({"smc_controller": {"ros__parameters": {"wn": "fast"}}}, ["smc_controller.wn", "'fast'", "wrong type"]),
    ({"wn": "fast"}, ["smc_controller.wn", "'fast'", "wrong type"]),           # the flat form
    ({"wn": 50.0}, ["smc_controller.wn", "50.0", "[0.1, 20.0]"]),
    ({"wnn": 2.0}, ["smc_controller.wnn", "unknown parameter", "wn"]),
    ([1, 2], ["expected", "list"]),
    ("wn: [unclosed\n", ["not a readable YAML file"]),
])
def test_bad_params_file_is_refused_in_one_sentence(tmp_path, content, words):
    """--params values are checked against the node's descriptors (as a scenario's
    controller.params are) before anything is read: a non-number gain was a TypeError."""
    run = tmp_path / "run"
    (run / "bag").mkdir(parents=True)
    (run / "bag" / "metadata.yaml").write_text("x: 1\n")    # never read: the params come first
    params = tmp_path / "gains.yaml"
    params.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    result = subprocess.run([sys.executable, "-m", "ftc_tools.cli", "reprocess", str(run), "--stage",
                             "controller", "--params", str(params)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "gains.yaml" in result.stderr and "controller.params" not in result.stderr
    for word in words:
        assert word in result.stderr, result.stderr


def test_a_run_time_parameter_change_is_reproduced(tmp_path, monkeypatch):
    """A gain changed on the live SMC at t = 1.0 s (ros2 param set) is recorded on
    /diagnostics with the stamp it applied from; reprocess replays it, so the recomputed
    commands equal the recorded ones exactly (and would not without the change)."""
    import yaml
    from rclpy.parameter import Parameter

    from ftc_tools.reprocess import reprocess
    from ftc_tools.testing import start_graph

    scenario = yaml.safe_load((Path(__file__).resolve().parents[1] / 'src' / 'vehicle_sim' /
                               'scenarios' / 'steady_state_circle.yaml').read_text())
    scenario['duration_s'] = 2.0       # on the circle: e and psi move, so wn matters
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(scenario))
    with start_graph(path, 'passive_ftc', tmp_path / 'run') as graph:
        graph.run_until(1.0)
        result = graph.nodes['smc_controller'].set_parameters([Parameter('wn', value=3.0)])[0]
        assert result.successful, result.reason
        graph.metrics()
        bag = graph.bag
    again = reprocess(bag, 'controller')
    assert again.max_diff <= 1e-9, again.max_abs_diff
    import ftc_tools.reprocess as module
    monkeypatch.setattr(module, '_parameter_changes', lambda msg, node: {})
    assert reprocess(bag, 'controller').max_diff > 1e-6     # the change did matter
