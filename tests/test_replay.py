"""``scripts/ftc replay``: recorded timing, rate, start offset, loop, topic selection, pacing by
the graph's answers (``--wait-for``)."""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

PERIOD_S = 0.05          # recorded spacing of the test messages
N = 20


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """A bag of N path measurements 50 ms apart (values = index) plus a second topic."""
    from ftc_msgs.msg import PathMeasurement
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    from ftc_tools.bag_io import BagWriter

    path = tmp_path_factory.mktemp("replay") / "bag"
    writer = BagWriter(path)
    writer.add_topic("/sensors/path_measurement", "ftc_msgs/msg/PathMeasurement")
    writer.add_topic("/other", "std_msgs/msg/Header")
    try:
        for i in range(N):
            t_ns = int(1e9 + i * PERIOD_S * 1e9)
            msg = PathMeasurement(arc_length=float(i))
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
            writer.write("/sensors/path_measurement", t_ns, serialize_message(msg))
            writer.write("/other", t_ns, serialize_message(Header(frame_id=str(i))))
    finally:
        writer.close()
    return path


def replay(ros_context, bag, *args, topic="/sensors/path_measurement", expect=N, timeout=20.0,
           answers: int = 0, stderr: list | None = None):
    """Run ``scripts/ftc replay`` in a subprocess; return (arc_length values, arrival times).
    ``answers``: the first so many messages are answered at once on /answer (as a graph's
    command answers a period); ``stderr`` gets the replay's."""
    from ftc_msgs.msg import PathMeasurement
    from rclpy.node import Node
    from std_msgs.msg import Header

    from ftc_common.ros_io import make_executor, qos_for

    node = Node("replay_listener", context=ros_context)
    got = []
    answer = node.create_publisher(Header, "/answer", qos_for("/answer"))

    def on_message(m) -> None:
        got.append((m.arc_length, time.monotonic()))
        if len(got) <= answers:
            answer.publish(Header(stamp=m.header.stamp, frame_id=str(len(got))))
    sub = node.create_subscription(PathMeasurement, topic, on_message, qos_for(topic))
    executor = make_executor(ros_context)
    executor.add_node(node)
    # paused until this listener has matched the replay's publisher (the replay itself waits
    # only 1 s for a subscriber, which a loaded machine's discovery can take longer than: two
    # runs received nothing in a loaded suite), or, for a replay that publishes nothing on
    # ``topic``, until its node has been seen for 2 s
    proc = subprocess.Popen([sys.executable, "-m", "ftc_tools.cli", "replay", str(bag), *args,
                             "--start-paused"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, seen = time.monotonic() + 30.0, None
        while time.monotonic() < deadline and proc.poll() is None and (
                sub.get_publisher_count() == 0 or (answers and answer.get_subscription_count() == 0)):
            executor.spin_once(timeout_sec=0.02)
            if seen is None and "ftc_replay" in node.get_node_names():
                seen = time.monotonic()
            if seen is not None and time.monotonic() - seen > 2.0:
                break
        # the writer's side of the match too: it can trail the reader's by a few hundred ms
        # when the other test worker loads both cores (0.3 s lost the first 86 ms once)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle and proc.poll() is None:
            executor.spin_once(timeout_sec=0.02)
        if proc.poll() is None:
            proc.stdin.write("\n")
            proc.stdin.flush()
        deadline = time.monotonic() + timeout
        while len(got) < expect and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.005)
        end = time.monotonic() + (20.0 if stderr is not None else 0.3)   # nothing more should come
        while time.monotonic() < end and proc.poll() is None:       # (or: let it end, to read it)
            executor.spin_once(timeout_sec=0.005)
    finally:
        if proc.poll() is None:
            proc.terminate()
        _, err = proc.communicate(timeout=20)
        if stderr is not None:
            stderr.append(err)
        executor.shutdown()
        node.destroy_node()
    return [v for v, _ in got], np.array([t for _, t in got])


def test_every_message_arrives_in_order_with_the_recorded_spacing(ros_context, bag):
    values, arrivals = replay(ros_context, bag)
    assert values == [float(i) for i in range(N)]
    gaps = np.diff(arrivals)
    # The replay keeps the recorded 50 ms spacing: over the whole run to 5 % (a replay that
    # ignored the timing would span ~0 s), and most single gaps within the 20 %. Not
    # every gap: on a loaded 2-core machine one delivery can be late and the next early
    # (reliable DDS delivers them back to back), which says nothing about the replay's schedule.
    span = (arrivals[-1] - arrivals[0]) / (N - 1)
    assert abs(span - PERIOD_S) <= 0.05 * PERIOD_S, (span, gaps)
    assert np.mean(np.abs(gaps - PERIOD_S) <= 0.2 * PERIOD_S) >= 0.8, gaps


def test_rate_two_halves_the_spacing(ros_context, bag):
    values, arrivals = replay(ros_context, bag, "--rate", "2")
    assert values == [float(i) for i in range(N)]
    assert np.median(np.diff(arrivals)) == pytest.approx(PERIOD_S / 2, rel=0.2)


def test_start_offset_skips_the_beginning(ros_context, bag):
    # 0.5 s into a bag of 50 ms steps skips the first 10 messages
    values, _ = replay(ros_context, bag, "--start-offset", "0.5", expect=N - 10)
    assert values == [float(i) for i in range(10, N)]


def test_loop_repeats(ros_context, bag):
    values, _ = replay(ros_context, bag, "--loop", "--rate", "4", expect=2 * N + 5)
    # a whole pass followed by the start of the next one (under load the subscriber may match
    # a few messages into the first pass, so the passes are looked for, not assumed at 0)
    one_pass = [float(i) for i in range(N)]
    assert any(values[j:j + N] == one_pass and values[j + N:j + N + 1] == [0.0]
               for j in range(len(values) - N)), values


def test_topic_selection(ros_context, bag):
    values, _ = replay(ros_context, bag, "--exclude", "/sensors/path_measurement", expect=1, timeout=3.0)
    assert values == []
    values, _ = replay(ros_context, bag, "--topics", "/sensors/path_measurement")
    assert len(values) == N, values


def test_wait_for_paces_the_replay_by_the_answers(ros_context, bag):
    # at --rate 0.01 the clock would space the messages 5 s apart; answered at once, the
    # replay goes on as each answer comes (20 messages well within the 20 s allowed)
    err = []
    values, arrivals = replay(ros_context, bag, "--rate", "0.01", "--wait-for", "/answer",
                              answers=N, stderr=err)
    assert values == [float(i) for i in range(N)], err
    assert arrivals[-1] - arrivals[0] < 10.0
    # every stamp waited for its answer (the last one too) and got it
    assert f"{N} answers on /answer, 0 stamps unanswered" in err[0]


def test_wait_for_goes_on_after_the_timeout_and_says_so(ros_context, bag):
    # all but the last 3 answered; each of those waits --wait-timeout, then the replay goes on
    err = []
    values, arrivals = replay(ros_context, bag, "--wait-for", "/answer", "--wait-timeout", "1",
                              answers=N - 3, stderr=err)
    assert values == [float(i) for i in range(N)]
    # a second of waiting before each message after an unanswered one (recorded spacing: 50 ms)
    assert np.min(np.diff(arrivals[N - 3:])) > 0.8
    assert "no answer on /answer within 1 s" in err[0] and "going on (said once)" in err[0]
    assert f"{N - 3} answers on /answer, 3 stamps unanswered" in err[0]


def test_wait_for_refuses_what_cannot_be_paced(bag):
    for extra, words in ((["--wait-for", "answer"], "--wait-for takes a topic name"),
                         (["--wait-for", "/answer", "--wait-timeout", "0"], "--wait-timeout must be > 0"),
                         (["--wait-for", "/other"], "the replay would answer itself"),
                         (["--wait-for", "/answer", "--loop"], "--wait-for cannot --loop")):
        result = subprocess.run([sys.executable, "-m", "ftc_tools.cli", "replay", str(bag), *extra],
                                capture_output=True, text=True, timeout=90)
        assert result.returncode == 2 and words in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_not_a_bag_is_refused(tmp_path):
    result = subprocess.run([sys.executable, "-m", "ftc_tools.cli", "replay", str(tmp_path)],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "not a rosbag2 bag" in result.stderr
    assert "Traceback" not in result.stderr
