"""The recorder closes the bag only once every per-period topic has delivered the run's last
sample (a lagging delivery under load must not be cut off by a short silence)."""
from __future__ import annotations

import time
from types import SimpleNamespace

from ftc_common import topics


def test_the_stamp_is_read_from_the_serialized_header():
    from ftc_msgs.msg import PathMeasurement
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from ftc_tools.bag_io import cdr_stamp_ns
    m = PathMeasurement()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 340_000_000
    c = Clock()
    c.clock.sec, c.clock.nanosec = 3, 5
    assert cdr_stamp_ns(serialize_message(m)) == 12_340_000_000
    assert cdr_stamp_ns(serialize_message(c)) == 3_000_000_005
    assert cdr_stamp_ns(b'\x00\x00') is None


def test_a_lagging_topic_keeps_the_bag_open_until_it_arrives_or_stays_silent():
    from ftc_tools.recorder import LAGGING_WAIT_S, Recorder
    rec = SimpleNamespace(done_seen=True, done_ns=2_000_000_000, idle_after_done_s=0.3,
                          newest_ns={topics.IMU: 2_000_000_000, topics.CLOCK: 1_800_000_000},
                          last_message_wall=time.monotonic() - 1.0)
    rec.lagging = lambda: Recorder.lagging(rec)
    finished = Recorder.finished.fget
    assert rec.lagging() == [topics.CLOCK]
    assert not finished(rec)                     # 1 s quiet, but /clock is short of t = 2 s
    rec.last_message_wall = time.monotonic() - LAGGING_WAIT_S - 0.1
    assert finished(rec)                         # its node died: stop waiting
    rec.newest_ns[topics.CLOCK] = 2_000_000_000
    rec.last_message_wall = time.monotonic() - 0.4
    assert finished(rec)                         # complete and 0.4 s quiet
    rec.done_seen = False
    assert not finished(rec)
