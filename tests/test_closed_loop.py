"""In-process closed loop: simulator + baseline controller + recorder on the real middleware."""
from __future__ import annotations

import json
import math

import pytest


@pytest.fixture(scope="module")
def lane_change_run(tmp_path_factory):
    """One fault-free lane change through the graph, in process (shared by the tests below)."""
    from vehicle_sim.scenario import load_scenario

    from ftc_tools.configurations import configuration
    from ftc_tools.launcher import run_in_process, write_params
    from ftc_tools.run_metrics import metrics_from_bag

    out = tmp_path_factory.mktemp("lane_change")
    scenario = load_scenario("chen2019_case1_lane_change_nofault")
    config = configuration("nominal")
    params = write_params(out, scenario, config, out / "bag")
    result = run_in_process(config, params, scenario.duration_s, "test")
    metrics = metrics_from_bag(out / "bag", scenario, config.name, result.wall_time_s)
    return scenario, result, metrics, out


def test_baseline_follows_the_fault_free_lane_change(lane_change_run):
    scenario, result, metrics, _ = lane_change_run
    assert result.status == "complete", result.message
    # Issue 3's acceptance figure: the nominal follower keeps the CG within 0.3 m of a
    # drivable (80 m, 2.5 m/s^2 peak) lane change at 20 m/s, mu 0.5.
    assert metrics["max_abs_lateral_offset_m"] < 0.3
    assert not metrics["left_lane"]
    # the run covered the whole scenario (the last sample is t = duration)
    assert metrics["duration_s"] == pytest.approx(scenario.duration_s, abs=scenario.control_period_s)
    json.dumps(metrics)


def test_bag_holds_every_published_message(lane_change_run):
    from ftc_common import topics
    from ftc_tools.bag_io import bag_counts

    _, result, _, out = lane_change_run
    counts = bag_counts(out / "bag")
    published: dict[str, int] = {}
    for per_topic in result.published.values():
        for topic, n in per_topic.items():
            published[topic] = published.get(topic, 0) + n
    steps = published[topics.PATH_MEASUREMENT]
    assert steps > 1000      # 20 s at 10 ms: the run really stepped
    for topic, n in published.items():
        assert counts.get(topic, 0) == n, topic
    assert (out / "bag" / "metadata.yaml").exists()


def test_bag_reads_back_with_mcap_ros2(lane_change_run):
    """The bag is readable by plain mcap + mcap-ros2-support (as Foxglove reads it)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, _, _, out = lane_change_run
    mcap_file = next((out / "bag").glob("*.mcap"))
    seen = set()
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            seen.add(channel.topic)
            if channel.topic == "/sensors/path_measurement":
                assert math.isfinite(decoded.lateral_offset)
    assert {"/clock", "/sensors/path_measurement", "/cmd/front_steer", "/ground_truth/odom"} <= seen
