"""docs/foxglove/ftc_layout.json shows what a recorded run has (issue 12 item 4).

The layout (Foxglove Studio / Lichtblick layout JSON: ``configById`` keyed by panel id
``Type!name``, a react-mosaic ``layout`` tree, ``Tab`` panels holding their own trees, user
scripts in ``userNodes``) is read as Foxglove reads it: every message path its Plot and State
Transitions panels name (``/topic.field.sub[0]``) must decode to a number in every message of a
real bag, read with plain ``mcap`` + ``mcap_ros2`` as Foxglove reads it; the topics of its 3D
panel must be in the bag; a user script's output topic must be the script's and the script's
input fields must exist. The bag also has to carry the TF the 3D panel follows: map -> odom ->
base_link and map -> base_link_truth, every sample, stamped like the sample.

The bag: ``combined_ftc`` (every FTC topic: estimates, fault estimate, monitor, rear steer) on
a 2 s copy of steady_state_circle (200 samples on a 50 m circle; the path is 314 m long).
"""
from __future__ import annotations

import json
import math
import re
from collections import defaultdict
from pathlib import Path

import pytest
import yaml

from ftc_common import topics

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "docs" / "foxglove" / "ftc_layout.json"
PANEL_TYPES = {"3D", "Plot", "StateTransitions", "Tab"}
#: A Foxglove message path: topic (no dots), then .field and [index] steps (no filters, slices
#: or math modifiers: nothing here uses them, and a step this test cannot read is refused).
MESSAGE_PATH = re.compile(r"(/[A-Za-z0-9_/]+)((?:\.[A-Za-z_]\w*|\[\d+\])*)")
STEP = re.compile(r"\.([A-Za-z_]\w*)|\[(\d+)\]")


def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def panel_type(panel_id: str) -> str:
    return panel_id.split("!", 1)[0]


def mosaic_ids(node) -> list[str]:
    """Panel ids of a react-mosaic tree (a panel id, or {first, second, direction, ...})."""
    if node is None:
        return []
    if isinstance(node, str):
        return [node]
    return mosaic_ids(node["first"]) + mosaic_ids(node["second"])


def placed_panels(data: dict) -> list[str]:
    """Every panel the layout shows: its tree, and the trees of the Tab panels in it."""
    out, todo = [], mosaic_ids(data["layout"])
    while todo:
        panel = todo.pop(0)
        out.append(panel)
        if panel_type(panel) == "Tab":
            for tab in data["configById"][panel]["tabs"]:
                todo += mosaic_ids(tab.get("layout"))
    return out


def series(data: dict) -> list[tuple[str, dict]]:
    """(panel id, path entry) of every Plot and State Transitions series."""
    return [(panel, entry) for panel, config in data["configById"].items()
            if panel_type(panel) in ("Plot", "StateTransitions") for entry in config["paths"]]


def parse(path: str) -> tuple[str, list[str | int]]:
    """(topic, steps) of a message path; AssertionError naming it when it is not one."""
    m = MESSAGE_PATH.fullmatch(path)
    assert m, f"{path!r} is not a message path /topic.field[index]... this test can read"
    steps = [name if name else int(index) for name, index in STEP.findall(m.group(2))]
    assert steps, f"{path!r} names a topic, not a field"
    return m.group(1), steps


def scripts(data: dict) -> dict[str, dict]:
    """Output topic -> {inputs, fields (message paths each input's event reads), returns} of
    every user script."""
    out = {}
    for script in data["userNodes"].values():
        source = script["sourceCode"]
        inputs = json.loads(re.search(r"export const inputs = (\[.*?\]);", source).group(1))
        output = re.search(r'export const output = "([^"]+)";', source).group(1)
        read = sorted(set(re.findall(r"event\.message\.([A-Za-z_][\w.]*)", source)))
        returned = re.search(r"return \{(.*?)\};", source, re.S).group(1)
        out[output] = {"inputs": inputs, "fields": read,
                       "returns": set(re.findall(r"(\w+):", returned))}
    return out


def resolve(message, steps):
    value = message
    for step in steps:
        value = value[step] if isinstance(step, int) else getattr(value, step)
    return value


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


# ---- the layout on its own ---------------------------------------------------------------

def test_the_layout_is_a_foxglove_layout_whose_panels_are_all_placed():
    data = layout()
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(data)
    placed = placed_panels(data)
    assert sorted(placed) == sorted(data["configById"]), (
        "every panel of configById is placed once in the layout (or a tab), and only those")
    assert {panel_type(p) for p in placed} <= PANEL_TYPES
    assert {"3D", "Plot", "StateTransitions"} <= {panel_type(p) for p in placed}


def test_every_series_names_a_recorded_topic_or_a_user_script():
    data = layout()
    produced = scripts(data)
    for output, script in produced.items():
        assert output.startswith("/studio_script/"), output
        assert set(script["inputs"]) <= set(topics.TOPIC_TYPES), script["inputs"]
    for panel, entry in series(data):
        topic, _ = parse(entry["value"])
        assert topic in topics.TOPIC_TYPES or topic in produced, (
            f"{panel}: {entry['value']} names {topic}, which neither the graph records "
            "(ftc_common.topics.TOPIC_TYPES) nor a user script of the layout produces")
        if topic in produced:
            assert parse(entry["value"])[1][0] in produced[topic]["returns"], entry["value"]
        assert entry["timestampMethod"] in ("headerStamp", "receiveTime"), entry


def test_the_3d_panel_follows_the_vehicle_frame_and_shows_recorded_topics():
    from vehicle_sim import sim_io

    data = layout()
    [panel] = [p for p in data["configById"] if panel_type(p) == "3D"]
    config = data["configById"][panel]
    assert config["followTf"] == sim_io.BASE_LINK
    assert config["followMode"] in ("follow-pose", "follow-position")
    assert topics.REFERENCE_PATH in config["topics"]
    assert set(config["topics"]) <= set(topics.TOPIC_TYPES)
    grid_frames = {layer.get("frameId") for layer in config["layers"].values()}
    assert grid_frames <= {sim_io.MAP, None}


def test_the_plots_that_matter_are_there():
    """The series issue 12 item 4 asks for (each may have company)."""
    values = {entry["value"] for _, entry in series(layout())}
    wanted = {
        "/ground_truth/path_measurement.lateral_offset", "/sensors/path_measurement.lateral_offset",
        "/ground_truth/path_measurement.heading_error", "/sensors/path_measurement.heading_error",
        "/sensors/imu.angular_velocity.z", "/ftc/upper_command.reference_yaw_rate",
        "/ftc/state_estimate.sideslip", "/studio_script/ground_truth_sideslip.sideslip",
        *(f"/ftc/fault_estimate.g_hat[{i}]" for i in range(4)),
        *(f"/cmd/wheel_torques.torque.{w}" for w in ("front_left", "front_right", "rear_left", "rear_right")),
        *(f"/sensors/actuator_state.applied_torque.{w}"
          for w in ("front_left", "front_right", "rear_left", "rear_right")),
        "/ftc/monitor_status.mode", "/cmd/rear_steer.reference_angle",
        "/sensors/actuator_state.rear_steer_angle"}
    assert wanted <= values, sorted(wanted - values)


# ---- against a recorded bag --------------------------------------------------------------

@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """{topic: [(schema name, decoded message), ...]} of a 2 s combined_ftc run's bag."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from vehicle_sim.scenario import resolve_scenario_file

    from ftc_tools.testing import start_graph

    out = tmp_path_factory.mktemp("foxglove")
    data = yaml.safe_load(resolve_scenario_file("steady_state_circle").read_text())
    data["duration_s"] = 2.0
    scenario = out / "steady_state_circle_2s.yaml"
    scenario.write_text(yaml.safe_dump(data))
    with start_graph(scenario, "combined_ftc", out / "run") as graph:
        metrics = graph.metrics()
        assert metrics["samples"] == 201 and metrics["missing_samples"] == 0
        directory = graph.bag
    messages: dict[str, list] = defaultdict(list)
    with open(next(directory.glob("*.mcap")), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            messages[channel.topic].append((schema.name, decoded))
    return dict(messages)


def test_every_series_decodes_to_a_number_in_every_message(bag):
    data = layout()
    produced = scripts(data)
    for panel, entry in series(data):
        topic, steps = parse(entry["value"])
        if topic in produced:
            continue   # checked through the script's inputs below
        assert bag.get(topic), f"{panel}: {topic} is not in the recorded bag"
        for _, message in bag[topic]:
            value = resolve(message, steps)
            if panel_type(panel) == "Plot":
                assert isinstance(value, (int, float)) and not isinstance(value, bool), (
                    f"{panel}: {entry['value']} is {value!r}, not a number")
                assert math.isfinite(value), f"{panel}: {entry['value']} = {value}"
            else:   # a State Transitions panel also shows bools and strings
                assert isinstance(value, (int, float, bool, str)), f"{entry['value']}: {value!r}"
            if entry["timestampMethod"] == "headerStamp":
                stamp_ns(message)   # plotted against its header stamp: it has one


def test_the_user_script_reads_fields_the_bag_has(bag):
    for output, script in scripts(layout()).items():
        [topic] = script["inputs"]
        assert bag.get(topic), f"{output}: input {topic} is not in the bag"
        for _, message in bag[topic]:
            for field in script["fields"]:
                value = resolve(message, field.split("."))
                if field == "header":
                    stamp_ns(message)   # copied to the output, which is plotted by header stamp
                else:
                    assert isinstance(value, float) and math.isfinite(value), (output, field, value)


def test_the_3d_panel_topics_are_in_the_bag(bag):
    data = layout()
    [panel] = [p for p in data["configById"] if panel_type(p) == "3D"]
    for topic in data["configById"][panel]["topics"]:
        assert bag.get(topic), f"{panel}: {topic} is not in the bag"
    [(_, path)] = bag[topics.REFERENCE_PATH]
    assert path.header.frame_id == "map" and len(path.poses) > 100


def test_tf_is_map_odom_base_link_and_the_truth_at_the_tf_rate(bag):
    from ftc_common.vehicle import vehicle_params, wheel_positions
    from vehicle_sim import sim_io

    for topic in (topics.TF, topics.TF_STATIC):   # the schema Foxglove takes as transforms
        assert {schema for schema, _ in bag[topic]} == {"geometry_msgs/msg/TransformStamped"}
    static = {(m.header.frame_id, m.child_frame_id): m for _, m in bag[topics.TF_STATIC]}
    assert list(static) == list(sim_io.TF_STATIC_FRAMES)
    identity = static[("map", "odom")].transform
    assert (identity.translation.x, identity.translation.y, identity.translation.z) == (0, 0, 0)
    assert (identity.rotation.z, identity.rotation.w) == (0.0, 1.0)
    xs, ys = wheel_positions(vehicle_params("chen2019"))
    for wheel, x, y in zip(sim_io.WHEEL_FRAMES, xs, ys):
        t = static[("base_link", wheel)].transform.translation
        assert (t.x, t.y) == (x, y)

    samples = [stamp_ns(m) for _, m in bag[topics.PATH_MEASUREMENT]]
    assert len(samples) == 201 and samples == sorted(set(samples))
    dynamic: dict[tuple[str, str], dict[int, object]] = defaultdict(dict)
    for _, m in bag[topics.TF]:
        frames = (m.header.frame_id, m.child_frame_id)
        assert stamp_ns(m) not in dynamic[frames], f"{frames} twice at {stamp_ns(m)} ns"
        dynamic[frames][stamp_ns(m)] = m.transform
    assert set(dynamic) == {("odom", "base_link"), ("map", "base_link_truth")}
    # the simulator's default tf_rate_hz (20) at the scenario's 10 ms period: every 5th
    # sample, starting with the first
    every = 5
    for frames, by_stamp in dynamic.items():
        assert sorted(by_stamp) == samples[::every], f"{frames}: not every {every}th sample"

    # a tree rooted at map: every frame has one parent, and map -> odom -> base_link
    parent = {}
    for p, c in [*static, *dynamic]:
        assert parent.setdefault(c, p) == p, f"{c} has two parents"
    assert parent["base_link"] == "odom" and parent["odom"] == "map"
    assert parent["base_link_truth"] == "map" and "map" not in parent

    # odom -> base_link is /sensors/odom's pose, map -> base_link_truth /ground_truth/odom's
    for topic, frames in ((topics.SENSED_ODOM, ("odom", "base_link")),
                          (topics.GROUND_TRUTH_ODOM, ("map", "base_link_truth"))):
        for _, odom in bag[topic]:
            assert (odom.header.frame_id, odom.child_frame_id) == frames
            if stamp_ns(odom) not in dynamic[frames]:
                continue
            tf = dynamic[frames][stamp_ns(odom)]
            pose = odom.pose.pose
            assert (tf.translation.x, tf.translation.y) == (pose.position.x, pose.position.y)
            assert (tf.rotation.z, tf.rotation.w) == (pose.orientation.z, pose.orientation.w)
