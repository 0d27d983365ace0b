"""The public test harness (ftc_tools.testing) used as a user would: the ``ftc_graph`` fixture of
its pytest plugin and ``start_graph``, nothing private (issue 12 item 8)."""
from __future__ import annotations

import math

import pytest
import yaml

from ftc_common import topics
from ftc_common.ros_io import nanoseconds_from_time
from ftc_tools.testing import start_graph

CIRCLE = "steady_state_circle"


def stamp(msg) -> int:
    return nanoseconds_from_time(msg.header.stamp)


def test_stepping_reads_the_estimate_of_the_current_sample(ftc_graph):
    graph = ftc_graph(CIRCLE, "passive_ftc")
    assert graph.time == 0.0 and stamp(graph.latest(topics.STATE_ESTIMATE)) == 0
    for _ in range(50):
        graph.step()
    assert graph.time_ns == 500_000_000
    estimate, truth = graph.latest(topics.STATE_ESTIMATE), graph.truth()
    assert stamp(estimate) == graph.time_ns and truth.t == pytest.approx(0.5, abs=1e-12)
    # Tolerance 0.3 deg: the SMO's sideslip RMS error on this whole run is 0.147 deg
    # (tests/golden/metrics.json, steady_state_circle/passive_ftc) and its steady offset from
    # 0.75 s on 0.11 deg (design model vs plant tyres); at 0.5 s the entry transient has decayed
    # to 0.18 deg (measured; 0.54 deg at 0.26 s). The sideslip itself is only 0.2 deg here, so
    # the yaw rate (0.24 rad/s, gyro-fed: tracked to within 1e-3) is the sharper check.
    assert abs(estimate.sideslip - truth.sideslip) < math.radians(0.3)
    assert estimate.yaw_rate == pytest.approx(truth.yaw_rate, abs=1e-3)
    assert truth.yaw_rate == pytest.approx(12.0 / 50.0, rel=0.1)   # vx / R on the circle
    with pytest.raises(ValueError, match="unknown topic '/ftc/nope'"):
        graph.latest("/ftc/nope")


def test_injected_motor_fault_is_announced_and_applied(ftc_graph):
    graph = ftc_graph(CIRCLE, "passive_ftc")
    graph.run_until(1.0)
    assert graph.latest(topics.ACTUATOR_STATE).applied_torque.rear_left != 0.0
    answer = graph.inject_fault("motor_dead", "rear_left")
    assert answer == "motor_dead on rear_left from t=1.000 s"
    graph.step(2)
    events = [e for e in graph.messages(topics.FAULT_EVENTS) if e.kind == "motor_dead"]
    assert [(e.target, e.active) for e in events] == [("rear_left", False), ("rear_left", True)]
    assert stamp(events[1]) == 1_010_000_000 and nanoseconds_from_time(events[1].onset) == 10**9
    commanded = graph.latest(topics.WHEEL_TORQUE_CMD).torque
    applied = graph.latest(topics.ACTUATOR_STATE).applied_torque
    assert commanded.rear_left != 0.0 and applied.rear_left == 0.0   # delivers nothing
    assert applied.front_left != 0.0
    with pytest.raises(ValueError, match="fault refused: .*'motor_melted'"):
        graph.inject_fault("motor_melted", "rear_left")


def test_a_user_node_replaces_the_smc(ftc_graph):
    from ftc_msgs.msg import PathMeasurement, SteeringCommand, UpperLayerCommand
    from rclpy.node import Node

    from ftc_common.ros_io import qos_for

    class ConstantSteer(Node):
        """Steers 0.05 rad and demands no yaw moment, answering each sample with its stamp."""

        ANGLE = 0.05

        def __init__(self, **kwargs) -> None:   # context=..., parameter_overrides=[...]
            super().__init__("smc_controller", automatically_declare_parameters_from_overrides=True,
                             **kwargs)
            self.answered = 0
            self.upper = self.create_publisher(UpperLayerCommand, topics.UPPER_COMMAND,
                                               qos_for(topics.UPPER_COMMAND))
            self.steer = self.create_publisher(SteeringCommand, topics.FRONT_STEER_CMD,
                                               qos_for(topics.FRONT_STEER_CMD))
            self.create_subscription(PathMeasurement, topics.PATH_MEASUREMENT, self.on_path,
                                     qos_for(topics.PATH_MEASUREMENT))

        def on_path(self, msg) -> None:
            self.upper.publish(UpperLayerCommand(header=msg.header, front_steer=self.ANGLE))
            self.steer.publish(SteeringCommand(header=msg.header, angle=self.ANGLE))
            self.answered += 1

    graph = ftc_graph(CIRCLE, "passive_ftc", replace={"smc_controller": ConstantSteer})
    mine = graph.nodes["smc_controller"]
    assert isinstance(mine, ConstantSteer)
    assert mine.get_parameter("period").value == 0.01      # our SMC's parameters, passed on
    graph.step(30)
    assert graph.time_ns == 300_000_000 and mine.answered == 31   # t = 0 .. 0.3 s
    for topic in (topics.UPPER_COMMAND, topics.FRONT_STEER_CMD, topics.WHEEL_TORQUE_CMD):
        assert stamp(graph.latest(topic)) == graph.time_ns, topic
    assert graph.latest(topics.FRONT_STEER_CMD).angle == ConstantSteer.ANGLE
    # the servo (1 rad/s, 30 ms lag) has reached the constant command well within 0.3 s
    assert graph.latest(topics.ACTUATOR_STATE).front_steer_angle == pytest.approx(0.05, abs=1e-3)
    assert graph.sim.counters == {"timeouts": 0, "nan_commands": 0, "late_commands": 0, "missed_periods": 0}


def test_a_short_run_to_the_end_gives_its_metrics(ftc_graph, tmp_path):
    from vehicle_sim.scenario import resolve_scenario_file

    data = yaml.safe_load(resolve_scenario_file(CIRCLE).read_text())
    data["duration_s"] = 2.0
    short = tmp_path / "short_circle.yaml"
    short.write_text(yaml.safe_dump(data))
    graph = ftc_graph(short, "passive_ftc")
    graph.step(10)
    metrics = graph.metrics()
    assert graph.done and graph.time == pytest.approx(2.0)
    assert metrics["samples"] == 201 and metrics["missing_samples"] == 0
    assert 0.0 <= metrics["max_abs_lateral_offset_m"] < 0.5
    assert (graph.bag / "metadata.yaml").is_file()
    with pytest.raises(RuntimeError, match="the run is over"):
        graph.step()


def test_the_context_manager_cleans_up_when_the_test_fails(tmp_path):
    with pytest.raises(AssertionError), start_graph(CIRCLE, "passive_ftc", tmp_path / "run") as graph:
        graph.step()
        assert graph.time == 1.0, "a failing test"
    assert (tmp_path / "run" / "bag" / "metadata.yaml").is_file()   # the bag was closed
    with pytest.raises(RuntimeError, match="the graph is closed"):
        graph.step()


def test_unknown_names_are_refused_in_one_sentence(tmp_path):
    with pytest.raises(ValueError, match="unknown configuration 'pasive_ftc'; available: nominal"):
        start_graph(CIRCLE, "pasive_ftc", tmp_path)
    with pytest.raises(ValueError, match="no shipped scenario of that name"):
        start_graph("no_such_scenario", "passive_ftc", tmp_path)
    with pytest.raises(ValueError, match="replace: smc is not a node of passive_ftc; its nodes: "
                                         "path_tracker, observer, fault_estimator, smc_controller"):
        start_graph(CIRCLE, "passive_ftc", tmp_path, replace={"smc": object})
