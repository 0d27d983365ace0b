"""Replay a recorded rosbag2 bag into the live graph, as ``ros2 bag play`` would.

The recorded CDR bytes are published unchanged (rclpy publishes serialized bytes), each topic
with the QoS it was recorded with (``offered_qos_profiles`` of the bag's metadata), at the
recorded timing scaled by ``rate``. With ``clock`` the bag's time is published on /clock
(the recorded /clock, if any, is then not replayed), so nodes with ``use_sim_time`` follow the
replay. Works on any rosbag2 bag whose message types are importable here (ROS 2 Jazzy
standard types and ftc_msgs); topics of unknown types are skipped with a warning. A damaged
MCAP file (truncated by a crash, or with a corrupt chunk) is first scanned
(:mod:`ftc_tools.bag_salvage`): its readable chunks are replayed, after one sentence saying
what was lost; a bag that is empty or not readable at all is refused in one sentence.

With ``wait_for`` (``--wait-for TOPIC``) the replay is paced by the graph instead of the
clock: before the first message of a later header stamp it waits until TOPIC (the gate's
command, say) carries a message stamped with the earlier one or later, as the simulator waits
for the commands in lockstep; a controller graph fed this way loses no period however slow the
machine. The stamps are read from the serialized messages (streams that start with a header;
/clock and latched topics do not pace).

The pacing loop runs in the replay's own main thread, not in a ROS callback.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ftc_common import topics
from ftc_tools.bag_io import cdr_stamp_ns


@dataclass
class ReplayOptions:
    rate: float = 1.0                       # recorded seconds per wall second
    loop: bool = False
    topics: list[str] = field(default_factory=list)    # only these (empty: all)
    exclude: list[str] = field(default_factory=list)
    start_offset: float = 0.0               # [s] skip this much of the bag's start
    clock: bool = False
    clock_hz: float = 100.0
    start_paused: bool = False
    #: lockstep with the graph: after each recorded instant, wait for a message on this topic
    #: (e.g. the gate's /vehicle/cmd/wheel_torques) instead of pacing by ``rate``
    wait_for: str | None = None
    wait_timeout_s: float = 10.0            # [s] wall, per instant, then go on (said once)


def qos_from_bag(profiles) -> QoSProfile:
    """rclpy QoS of the first offered profile recorded for a topic (reliable, volatile if none)."""
    if not profiles:
        return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    q = profiles[0]
    name = lambda policy: getattr(policy, "name", str(policy)).upper()  # noqa: E731 (enum or str)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if name(q.history) == "KEEP_ALL" else HistoryPolicy.KEEP_LAST,
        depth=max(int(q.depth), 1),
        reliability=(ReliabilityPolicy.BEST_EFFORT if name(q.reliability) == "BEST_EFFORT"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if name(q.durability) == "TRANSIENT_LOCAL"
                    else DurabilityPolicy.VOLATILE))


def _starts_with_stamp(cls) -> bool:
    """Whether messages of ``cls`` start with a stamp (a std_msgs/Header, or are one), which
    :func:`ftc_tools.bag_io.cdr_stamp_ns` reads from their serialized bytes."""
    first = next(iter(cls.get_fields_and_field_types().values()), None)
    return first in ("std_msgs/Header", "builtin_interfaces/Time")


class BagPlayer:
    """Publish the messages of ``bag`` from ``node`` (an rclpy node of the caller's)."""

    def __init__(self, node, bag: str | Path, options: ReplayOptions) -> None:
        from ftc_common.ros_io import message_class
        from ftc_tools.bag_io import BadBag, open_reader, scan_damage
        from ftc_tools.bag_salvage import SalvageReader

        if options.rate <= 0.0:
            raise ValueError(f"--rate must be > 0, got {options.rate}")
        self.node, self.options = node, options
        self.bag = Path(bag)
        if not (self.bag / "metadata.yaml").exists():
            raise ValueError(f"{self.bag} is not a rosbag2 bag (no metadata.yaml)")
        scan, self.damage = scan_damage(self.bag)
        if self.damage is not None:
            self.reader = SalvageReader(scan)
            if not self.reader.message_count:
                self.reader.close()
                raise BadBag(f"{self.damage}; nothing to replay")
        else:
            self.reader = open_reader(self.bag)
        self.publishers = {}
        self.connections = []
        for conn in self.reader.connections:
            if options.topics and conn.topic not in options.topics:
                continue
            if conn.topic in options.exclude or (options.clock and conn.topic == topics.CLOCK):
                continue
            try:
                cls = message_class(conn.msgtype)
            except (ImportError, AttributeError, ValueError):
                print(f"replay: skipping {conn.topic} ({conn.msgcount} messages): type {conn.msgtype} "
                      "is not known here", file=sys.stderr)
                continue
            if conn.topic not in self.publishers:
                self.publishers[conn.topic] = node.create_publisher(
                    cls, conn.topic, qos_from_bag(conn.ext.offered_qos_profiles))
            self.connections.append(conn)
        missing = set(options.topics) - {c.topic for c in self.connections}
        if missing:
            self.reader.close()
            raise BadBag(f"{self.bag} has no {', '.join(sorted(missing))} to replay "
                         "(not recorded, or of a type not known here)")
        self.clock_pub = None
        if options.clock:
            from rosgraph_msgs.msg import Clock
            from ftc_common.ros_io import qos_for
            self.clock_pub = node.create_publisher(Clock, topics.CLOCK, qos_for(topics.CLOCK))
        self.published = 0
        self.answers = 0                    # messages received on options.wait_for
        self.unanswered = 0                 # stamps given up on after wait_timeout_s
        self._answered_ns = -1              # newest stamp answered on options.wait_for
        self._paced: set[str] = set()       # topics whose stamps wait for an answer
        self._executor = None
        if options.wait_for:
            try:
                self._set_up_waiting(node, options)
            except ValueError:
                self.reader.close()
                raise

    def _set_up_waiting(self, node, options: ReplayOptions) -> None:
        """The answer subscription (raw: only its header stamp is read) and the paced topics:
        the replayed streams whose messages start with a header, /clock left out."""
        from ftc_common.ros_io import make_executor, message_class, qos_for

        if options.loop:
            raise ValueError("--wait-for cannot --loop (the stamps start again from the bag's start)")
        if options.wait_for in self.publishers:
            raise ValueError(f"--wait-for {options.wait_for} is replayed too, so the replay would "
                             f"answer itself: leave it out (--exclude {options.wait_for})")
        for conn in self.connections:
            if conn.topic not in topics.LATCHED and conn.topic != topics.CLOCK and \
                    _starts_with_stamp(message_class(conn.msgtype)):
                self._paced.add(conn.topic)
        msgtype = next((c.msgtype for c in self.reader.connections if c.topic == options.wait_for),
                       None) or self._graph_type(options.wait_for)
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            raise ValueError(f"--wait-for {options.wait_for}: its type {msgtype} is not known here") from None
        if not _starts_with_stamp(cls):
            raise ValueError(f"--wait-for {options.wait_for}: its type {msgtype} has no header stamp "
                             "to answer a period with")
        self.answer_sub = node.create_subscription(cls, options.wait_for, self._on_answer,
                                                   qos_for(options.wait_for), raw=True)
        self._executor = make_executor(node.context, "single")
        self._executor.add_node(node)

    def _graph_type(self, topic: str) -> str:
        """The type of ``topic`` as the ROS graph shows it (a topic the bag did not record)."""
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            for name, types in self.node.get_topic_names_and_types():
                if name == topic and types:
                    return types[0]
            time.sleep(0.1)
        raise ValueError(f"--wait-for {topic}: the bag did not record it and no node publishes it")

    def _on_answer(self, data: bytes) -> None:
        self.answers += 1
        stamp = cdr_stamp_ns(data)
        if stamp is not None:
            self._answered_ns = max(self._answered_ns, stamp)

    def _wait_for_answer(self, stamp_ns: int, should_stop) -> None:
        """Until ``wait_for`` carries a message stamped ``stamp_ns`` or later (the graph's
        answer to the messages of that stamp), at most ``wait_timeout_s``."""
        deadline = time.monotonic() + self.options.wait_timeout_s
        while self._answered_ns < stamp_ns and not should_stop():
            if time.monotonic() >= deadline:
                if not self.unanswered:
                    print(f"replay: no answer on {self.options.wait_for} within "
                          f"{self.options.wait_timeout_s:g} s for the messages stamped "
                          f"{stamp_ns * 1e-9:.3f} s; going on (said once)", file=sys.stderr)
                self.unanswered += 1
                return
            self._executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
        self.reader.close()

    def flush(self, timeout_s: float = 2.0) -> None:
        """Wait until reliable subscribers have acknowledged what was published."""
        from rclpy.duration import Duration
        for pub in self.publishers.values():
            pub.wait_for_all_acked(Duration(seconds=timeout_s))

    def _publish_clock(self, t_ns: int) -> None:
        from rosgraph_msgs.msg import Clock
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def play(self, should_stop=lambda: False, progress=None) -> None:
        """Play once (or until stopped; repeatedly with ``loop``)."""
        opts = self.options
        start_ns = self.reader.start_time + int(round(opts.start_offset * 1e9))
        while True:
            wall0 = time.monotonic()
            next_clock = 0.0
            pending = None          # newest stamp of the paced messages out, not answered yet
            for conn, t_ns, raw in self.reader.messages(connections=self.connections, start=start_ns):
                if opts.wait_for:
                    # lockstep: before the first message of a later stamp, the graph's answer
                    # to the earlier one (the clock does not pace)
                    if conn.topic in self._paced:
                        stamp = cdr_stamp_ns(raw)
                        if stamp is not None:
                            if pending is not None and stamp > pending:
                                self._wait_for_answer(pending, should_stop)
                                pending = None
                            pending = stamp if pending is None else max(pending, stamp)
                    wall0 = time.monotonic() - (t_ns - start_ns) * 1e-9 / opts.rate
                target = wall0 + (t_ns - start_ns) * 1e-9 / opts.rate
                while True:
                    now = time.monotonic()
                    if should_stop():
                        return
                    if self.clock_pub is not None and now >= next_clock:
                        bag_now = start_ns + int((now - wall0) * opts.rate * 1e9)
                        self._publish_clock(min(bag_now, t_ns))
                        next_clock = now + 1.0 / opts.clock_hz
                    if now >= target:
                        break
                    time.sleep(min(target - now, 1.0 / opts.clock_hz if self.clock_pub else 0.05))
                if self.clock_pub is not None:
                    self._publish_clock(t_ns)
                self.publishers[conn.topic].publish(bytes(raw))
                self.published += 1
                if progress is not None:
                    progress((t_ns - self.reader.start_time) * 1e-9)
            if pending is not None:
                self._wait_for_answer(pending, should_stop)     # the last stamp's answer too
            if not opts.loop:
                return


def main(bag: str, options: ReplayOptions) -> int:
    """``scripts/ftc replay``: play ``bag`` until its end (or Ctrl-C)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("ftc_replay", context=context)
    player = None
    try:
        player = BagPlayer(node, bag, options)
        if player.damage:
            print(f"replay: {player.damage}; replaying the readable part", file=sys.stderr)
        duration = player.reader.duration * 1e-9
        print(f"replay: {bag}: {len(player.connections)} topics, {duration:.2f} s at rate {options.rate:g}"
              f"{' (looping)' if options.loop else ''}", file=sys.stderr)
        # give subscribers a moment to match the new publishers before the first message
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and not any(
                p.get_subscription_count() for p in player.publishers.values()):
            time.sleep(0.02)
        if options.wait_for:
            # the graph's answers must reach us from the first instant on
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and player.answer_sub.get_publisher_count() == 0:
                time.sleep(0.05)
            if player.answer_sub.get_publisher_count() == 0:
                print(f"replay: no publisher of {options.wait_for} yet; each stamp waits up to "
                      f"{options.wait_timeout_s:g} s for it", file=sys.stderr)
        if options.start_paused:
            print("replay: paused; press Enter to start", file=sys.stderr)
            sys.stdin.readline()
        last = [0.0]

        def progress(t: float) -> None:
            if sys.stderr.isatty() and t - last[0] >= 0.25:
                last[0] = t
                sys.stderr.write(f"\rreplay: t = {t:7.2f} / {duration:.2f} s")
                sys.stderr.flush()

        player.play(progress=progress)
        player.flush()
        if sys.stderr.isatty():
            sys.stderr.write("\n")
        answered = (f"; {player.answers} answers on {options.wait_for}, {player.unanswered} stamps "
                    "unanswered" if options.wait_for else "")
        print(f"replay: {player.published} messages published{answered}", file=sys.stderr)
        return 0
    except ValueError as err:
        print(f"scripts/ftc replay: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\nreplay: stopped ({player.published if player else 0} messages published)", file=sys.stderr)
        return 130
    finally:
        if player is not None:
            player.close()
        node.destroy_node()
        rclpy.shutdown(context=context)
