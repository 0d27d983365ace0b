"""``scripts/ftc check-interface`` (ftc_tools.check_interface_node) against a fake vehicle.

The fake vehicle is a node on its own rclpy Context whose publishers are fed from a thread on
the steady clock (absolute deadlines, so a late wake-up is caught up and the average rate over
any window is the set one); the checker runs in the test's thread with its own Context and
executor, both on a ROS domain held for the test alone.
"""
from __future__ import annotations

import math
import threading
import time

import pytest

from ftc_common import topics
from ftc_tools import check_interface_node as check_interface

#: listening window per check: long enough that the rate span (first to last arrival, >= 1 s
#: after discovery, ~0.1-0.3 s on localhost) holds ~100 periods at 100 Hz
DURATION_S = 2.0
PERIOD_S = 0.01
PASSIVE = ("/sensors/odom", "/sensors/imu", "/sensors/actuator_state", "/reference/path")


@pytest.fixture
def domain():
    """A ROS domain no other participant on this machine uses, held for the test."""
    from ftc_common.domains import hold_free_domain

    lock = hold_free_domain()
    try:
        yield lock.domain
    finally:
        lock.release()


def _plausible(topic: str, cls):
    """A message of ``topic`` with values a car following its path at 10 m/s could have
    (a default one when ``cls`` is not the topic's type)."""
    msg = cls()
    if cls.__name__ != topics.TOPIC_TYPES[topic].rsplit("/", 1)[1]:
        return msg
    if topic == topics.REFERENCE_PATH:       # a straight 100 m road along x, headings unset
        from geometry_msgs.msg import PoseStamped
        msg.header.frame_id = "map"
        for x in (0.0, 50.0, 100.0):
            pose = PoseStamped()
            pose.pose.position.x, pose.pose.orientation.w = x, 1.0
            msg.poses.append(pose)
    elif topic == topics.IMU:
        msg.angular_velocity.z, msg.linear_acceleration.y = 0.02, 0.2
    elif topic == topics.SENSED_ODOM:
        msg.pose.pose.orientation.w = 1.0
        msg.twist.twist.linear.x = 10.0
    elif topic == topics.ACTUATOR_STATE:
        msg.front_steer_angle = 0.01
    return msg


class FakeVehicle:
    """Publishes ``rates`` (topic -> Hz, a divisor of 100 Hz; a latched topic, the reference
    path, is published once whatever its rate) with plausible values stamped
    with the sample time k * 0.01 s; ``fields``: topic -> {attribute: value} set on every
    message; ``types``: topic -> ROS type to publish instead (a wrong one); ``qos``: topic ->
    QoS profile instead of the stack's; ``stop_after_s``: stop publishing that long after
    the start (the node stays)."""

    def __init__(self, domain_id: int, rates: dict[str, float], fields=None, types=None, qos=None,
                 stop_after_s: float = math.inf) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        from ftc_common.ros_io import message_class, qos_for, time_from_seconds

        self._time = time_from_seconds
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("fake_vehicle", context=self.context)
        self.streams = []
        for topic, hz in rates.items():
            every = round(1.0 / (hz * PERIOD_S))
            assert math.isclose(every * hz * PERIOD_S, 1.0), f"{hz} Hz is not 100 Hz / an integer"
            cls = message_class((types or {}).get(topic, topics.TOPIC_TYPES[topic]))
            pub = self.node.create_publisher(cls, topic, (qos or {}).get(topic, qos_for(topic)))
            msg = _plausible(topic, cls)
            for path, value in (fields or {}).get(topic, {}).items():
                setattr(msg, path, value)
            if topic in topics.LATCHED:
                pub.publish(msg)          # once, kept for late joiners (transient local)
                continue
            self.streams.append((every, pub, msg))
        self.sent = 0
        self._stop_after_s = stop_after_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        k, start = 0, time.monotonic()
        while not self._stop.is_set() and time.monotonic() - start < self._stop_after_s:
            k += 1
            delay = start + k * PERIOD_S - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            for every, pub, msg in self.streams:
                if k % every == 0:
                    if hasattr(msg, "header"):
                        msg.header.stamp = self._time(k * PERIOD_S)
                    pub.publish(msg)
                    self.sent += 1

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def warm_discovery():
    """One short check against a fake vehicle before the live tests: on a loaded machine the
    first pair of participants of a process was seen to find each other only after Fast DDS's
    3 s periodic announcement (~3.2 s, in 2 of 4 fresh processes with both cores busy, 0 of 3 idle; the
    later pairs 0.1-0.4 s), longer than a test's window."""
    from ftc_common.domains import hold_free_domain

    lock = hold_free_domain()
    try:
        fake = FakeVehicle(lock.domain, dict.fromkeys(PASSIVE, 100.0))
        try:
            check_interface.check("passive_ftc", 0.5, PERIOD_S, domain_id=lock.domain)
        finally:
            fake.close()
    finally:
        lock.release()


@pytest.fixture
def vehicle(domain, warm_discovery):
    """``vehicle(rates, ...)`` -> a running FakeVehicle on the test's domain, closed afterwards."""
    made = []

    def make(rates, **kwargs) -> FakeVehicle:
        made.append(FakeVehicle(domain, rates, **kwargs))
        return made[-1]

    yield make
    for v in made:
        v.close()


def statuses(results) -> dict[str, str]:
    return {r.topic: r.status for r in results}


def by_topic(results):
    return {r.topic: r for r in results}


# --- pure --------------------------------------------------------------------------------------

def test_required_topics_are_the_vehicle_inputs_each_configuration_reads():
    # the nominal LQR reads the path tracker's measurement (odometry + reference path) and the
    # IMU; /sensors/odom is also the command gate's tick
    assert check_interface.required_topics("nominal") == {
        "/sensors/odom": "nav_msgs/msg/Odometry",
        "/sensors/imu": "sensor_msgs/msg/Imu",
        "/reference/path": "nav_msgs/msg/Path"}
    assert tuple(check_interface.required_topics("passive_ftc")) == PASSIVE
    assert check_interface.required_topics("passive_ftc")["/sensors/actuator_state"] == \
        "ftc_msgs/msg/ActuatorState"
    with pytest.raises(ValueError, match="unknown configuration"):
        check_interface.required_topics("bogus")


def test_plausibility_checks_are_the_fields_read():
    checks = check_interface.plausibility_checks("passive_ftc")
    fields = {topic: [f[0] for f in c[0][2]] for topic, c in checks.items()}
    assert "angular_velocity.z" in fields["/sensors/imu"]
    # the path tracker's pose and velocity (the gate's speed among them)
    assert {"pose.pose.position.x", "twist.twist.linear.x", "twist.twist.linear.y"} <= \
        set(fields["/sensors/odom"])
    assert fields["/reference/path"] == []         # judged whole, by the rebuild


def test_format_results_aligns_columns():
    r = check_interface.TopicResult
    text = check_interface.format_results([
        r("/sensors/imu", "sensor_msgs/msg/Imu", "ok", 100.04, "150 messages"),
        r("/sensors/path_measurement", "ftc_msgs/msg/PathMeasurement", "missing", None, "no publisher")])
    a, b = text.splitlines()
    assert a.index("ok") == b.index("missing")
    assert a.index("150 messages") == b.index("no publisher")
    assert "100.0 Hz" in a and " - " in b


def test_rate_skips_the_start_burst_and_averages_out_jitter():
    from types import SimpleNamespace

    def stamped(k):
        return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=k // 100,
                                                                           nanosec=k % 100 * 10_000_000)))

    # what a loaded machine delivers: 15 repaired samples at once, then 100 Hz with every
    # 10th sample 0.1 s late, each stamp twice; the arrival times come from a fake clock
    t0 = 1000.0
    arrivals = [t0] * 15 + [t0 + 0.01 * k + (0.1 if k % 10 == 0 else 0.0) for k in range(1, 151)]
    now = [t0]
    listener = check_interface._Listener(topics.IMU, (), clock=lambda: now[0])
    for k, t in enumerate(arrivals):
        now[0] = t
        listener(stamped(k))
        listener(stamped(k))
    assert listener.count == 330 and len(listener.stamps) == 165
    # (count - 1) / (last - first) would say 164 / 1.5 = 109 Hz; the slope after the warm-up
    # is within 2 % of 100 Hz with this jitter (exact: 100 Hz without it)
    assert listener.rate_hz(0.375) == pytest.approx(100.0, rel=0.02)
    assert listener.stamp_step_s() == pytest.approx(0.01)
    assert listener.longest_silence(arrivals[-1] + 0.7) == (pytest.approx(0.7), True)


@pytest.mark.parametrize("argv, says", [
    (["--duration", "0"], "--duration must be > 0"),
    (["--period", "-0.01"], "--period must be > 0"),
    (["--config", "bogus"], "unknown configuration 'bogus'"),
    (["--domain", "500"], "ROS domain 500 is out of range"),
])
def test_bad_arguments_are_one_line_and_exit_2(argv, says, capfd):
    assert check_interface.main(argv) == 2
    err = capfd.readouterr().err
    assert says in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# --- against a live fake vehicle -----------------------------------------------------------------

# capfd, not capsys: rclpy's EventsExecutor calls faulthandler.enable(), which needs a real
# sys.stderr file descriptor
def test_every_topic_at_100_hz_is_ok_exit_0(vehicle, domain, capfd):
    vehicle(dict.fromkeys(PASSIVE, 100.0))
    code = check_interface.main(["--duration", str(DURATION_S), "--domain", str(domain)])
    out = capfd.readouterr().out
    assert code == 0, out
    lines = out.splitlines()
    assert [line.split()[0] for line in lines] == list(PASSIVE)
    for line in lines:
        assert line.split()[2] == "ok", line
        if line.startswith(topics.REFERENCE_PATH):       # published once: no rate
            assert "3 poses, 100.0 m" in line and "no rate" in line, line
            continue
        # the publisher keeps 100 Hz on average (absolute deadlines) and the checker skips the
        # start-up repair burst (check_interface.WARMUP_S), so only the span's ends are off, by a
        # delivery delay (~0.1-1 ms) each over ~0.9 s: measured 99.9-100.1 Hz; +-10 % is margin
        rate = float(line.split()[3])
        assert 90.0 <= rate <= 110.0, line


def test_a_topic_nobody_publishes_is_missing_exit_1(vehicle, domain, capfd):
    vehicle({t: 100.0 for t in PASSIVE if t != topics.IMU})
    code = check_interface.main(["--duration", str(DURATION_S), "--domain", str(domain)])
    out = capfd.readouterr().out
    assert code == 1
    status = {line.split()[0]: line for line in out.splitlines()}
    assert "  missing  " in status[topics.IMU] and status[topics.IMU].endswith("no publisher")
    for topic in PASSIVE:
        if topic != topics.IMU:
            assert "  ok  " in status[topic], status[topic]


def test_a_slow_topic_is_rate(vehicle, domain):
    vehicle({**dict.fromkeys(PASSIVE, 100.0), topics.ACTUATOR_STATE: 20.0})
    results = check_interface.check("passive_ftc", DURATION_S, PERIOD_S, domain_id=domain)
    assert statuses(results) == {**dict.fromkeys(PASSIVE, "ok"), topics.ACTUATOR_STATE: "rate"}
    slow = by_topic(results)[topics.ACTUATOR_STATE]
    # 20 Hz set; ~18 samples after the warm-up, each span end off by ~1 ms: measured
    # 19.9-20.1 Hz; +-10 % is margin (the verdict only needs < 80 Hz)
    assert 18.0 <= slow.rate_hz <= 22.0, slow
    assert "< 0.8 x 100 Hz" in slow.detail and "stamps step 0.05 s" in slow.detail


def test_a_stream_that_stops_is_rate(vehicle, domain):
    # stops ~1.0 s into the 2 s window (discovery ~0.1-0.4 s): silent for the last ~1 s,
    # twice check_interface.SILENCE_S, while its rate before the stop is 100 Hz
    vehicle({t: 100.0 for t in PASSIVE if t != topics.IMU})
    vehicle({topics.IMU: 100.0}, stop_after_s=1.0)
    results = check_interface.check("nominal", DURATION_S, PERIOD_S, domain_id=domain)
    assert statuses(results) == {topics.SENSED_ODOM: "ok", topics.IMU: "rate", topics.REFERENCE_PATH: "ok"}
    assert "silent for the last" in by_topic(results)[topics.IMU].detail


def test_an_implausible_value_is_out_of_range_naming_the_field(vehicle, domain):
    vehicle(dict.fromkeys(PASSIVE, 100.0), fields={topics.IMU: {"linear_acceleration": _accel(1e3)}})
    results = check_interface.check("passive_ftc", DURATION_S, PERIOD_S, domain_id=domain)
    assert statuses(results) == {**dict.fromkeys(PASSIVE, "ok"), topics.IMU: "out of range"}
    detail = by_topic(results)[topics.IMU].detail
    # the range and its unit from ftc_common.plausibility.BOUNDS; every message was refused
    assert detail.startswith("linear_acceleration.x=1000.0 outside [-50, 50] m/s^2 ("), detail
    n_bad, _, rest = detail.partition("(")[2].partition(" of ")
    assert n_bad == rest.split()[0], detail


def _accel(x: float):
    from geometry_msgs.msg import Vector3
    return Vector3(x=x, y=0.2, z=9.81)


def test_a_path_that_cannot_be_followed_is_out_of_range_naming_the_pose(vehicle, domain):
    from nav_msgs.msg import Path

    from ftc_common.ros_io import qos_for

    fake = vehicle({t: 100.0 for t in PASSIVE if t != topics.REFERENCE_PATH})
    path = _plausible(topics.REFERENCE_PATH, Path)
    for pose in path.poses:                       # every pose heading back along the road
        pose.pose.orientation.z, pose.pose.orientation.w = 1.0, 0.0
    fake.node.create_publisher(Path, topics.REFERENCE_PATH, qos_for(topics.REFERENCE_PATH)).publish(path)
    results = check_interface.check("passive_ftc", DURATION_S, PERIOD_S, domain_id=domain)
    assert statuses(results) == {**dict.fromkeys(PASSIVE, "ok"), topics.REFERENCE_PATH: "out of range"}
    assert "cannot be followed: pose 0 of the path heads 180 deg away" in \
        by_topic(results)[topics.REFERENCE_PATH].detail


def test_a_publisher_of_another_type_is_wrong_type(vehicle, domain):
    vehicle(dict.fromkeys(PASSIVE, 100.0), types={topics.IMU: "std_msgs/msg/String"})
    results = check_interface.check("passive_ftc", DURATION_S, PERIOD_S, domain_id=domain)
    assert statuses(results) == {**dict.fromkeys(PASSIVE, "ok"), topics.IMU: "wrong type"}
    assert by_topic(results)[topics.IMU].detail == \
        "published as std_msgs/msg/String, expected sensor_msgs/msg/Imu"


def test_a_best_effort_publisher_is_missing_and_says_why(vehicle, domain):
    from rclpy.qos import qos_profile_sensor_data   # BEST_EFFORT, as many sensor drivers publish

    vehicle(dict.fromkeys(PASSIVE, 100.0), qos={topics.IMU: qos_profile_sensor_data})
    results = check_interface.check("passive_ftc", DURATION_S, PERIOD_S, domain_id=domain)
    assert statuses(results) == {**dict.fromkeys(PASSIVE, "ok"), topics.IMU: "missing"}
    assert by_topic(results)[topics.IMU].detail == (
        f"1 publisher(s), no message in {DURATION_S:g} s "
        "(a publisher is BEST_EFFORT, the stack subscribes RELIABLE)")
