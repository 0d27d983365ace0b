"""Recorder node: every topic of the graph into a rosbag2 MCAP bag, finalised on any exit.

Like the stages it reports its matched endpoints until the run starts
(:class:`ftc_common.ros_io.MatchReporter`), and the launcher names it among the simulator's
``startup_nodes``: the first sample is not sent before every subscription here has matched.

Subscriptions take the wire bytes (``raw=True``: no deserialise/serialise round, zeroed CDR
padding) and stamp them with the node clock, i.e. sim time under ``use_sim_time`` as
``ros2 bag record --use-sim-time`` would. Once the simulator announces the end of the run
(``/vehicle_sim/done``, stamped with the last sample's time) the recorder keeps reading until
every per-period topic it has seen has delivered a message stamped with that last sample
(read from the CDR header without deserialising), then ``idle_after_done_s`` of quiet; a
topic that never gets there (its node died) is waited for at most ``LAGGING_WAIT_S`` of
silence. Completeness by content, not by a short silence: under load, deliveries from other
processes can lag by more than a fraction of a second.

The bag carries the run's scenario: when the run directory (the bag directory's parent) holds
``scenario.yaml`` (the launcher's copy of the scenario file), its text is the first message,
latched, on ``/run/scenario`` (``std_msgs/String``), and the original file's path (from the
simulator's parameter file there) goes into metadata.yaml's ``custom_data``. The writer
closes a chunk every simulated second and flushes it (:class:`ftc_tools.bag_io.BagWriter`), so
a SIGKILL loses at most the last second; ``scripts/ftc metrics`` re-indexes such a bag.
"""
from __future__ import annotations

import time
from pathlib import Path

from rclpy.node import Node

from ftc_common import topics
from ftc_common.ros_io import (RECORDER_LATCHED_QOS, RECORDER_QOS, MatchReporter, ParamSpec,
                               declare_from_config, message_class, spin_until)
from ftc_tools.bag_io import SCENARIO_FILE_KEY, SCENARIO_TOPIC, SCENARIO_TYPE, BagWriter, cdr_stamp_ns

PARAMS = {
    "output": ParamSpec("bag directory to create (must not exist)"),
    "idle_after_done_s": ParamSpec("wall s of silence after /vehicle_sim/done before the bag closes", 0.0, 10.0),
}


#: Topics without one message per period (never checked for the final stamp).
_NOT_PER_PERIOD = frozenset({topics.DIAGNOSTICS, topics.FAULT_EVENTS, topics.REFERENCE_PATH,
                             topics.SIM_DONE, topics.STAGE_INPUTS, *topics.LATCHED})
#: Longest wall silence to wait, after the end, for a topic still short of the last stamp.
LAGGING_WAIT_S = 5.0


class Recorder(Node):
    """Write the topics of ``ftc_common.topics.TOPIC_TYPES`` to ``output`` (a new bag directory)."""

    def __init__(self, output: str | Path | None = None, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        p = declare_from_config(self, "ftc_tools", "recorder.yaml", PARAMS)
        path = str(output) if output else p["output"]
        if not path:
            raise ValueError("recorder: parameter 'output' (bag directory) is required")
        self.idle_after_done_s = float(p["idle_after_done_s"])
        self.writer = BagWriter(path)
        self.done_seen = False
        self.done_ns: int | None = None
        self.newest_ns: dict[str, int] = {}        # per-period topic -> newest header stamp
        self.last_message_wall = time.monotonic()
        self._last_ns = 0
        for topic, msgtype in topics.TOPIC_TYPES.items():
            latched = topic in topics.LATCHED
            self.writer.add_topic(topic, msgtype, latched=latched)
            self.create_subscription(
                message_class(msgtype), topic, self._callback(topic),
                RECORDER_LATCHED_QOS if latched else RECORDER_QOS, raw=True)
        self._record_scenario(Path(path).parent)
        # the start-up handshake: the simulator waits until every subscription above has
        # matched every publisher it sees, so the bag has the first sample of every topic
        self._matches: MatchReporter | None = MatchReporter(self)

    def _record_scenario(self, run_dir: Path) -> None:
        """The run directory's scenario.yaml (text, exactly) on SCENARIO_TOPIC, its source path
        into custom_data; nothing for a bag written elsewhere."""
        copy = run_dir / "scenario.yaml"
        try:
            text = copy.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return
        self.writer.add_topic(SCENARIO_TOPIC, SCENARIO_TYPE, latched=True)
        self.writer.write_text(SCENARIO_TOPIC, self.get_clock().now().nanoseconds, text)
        self._last_ns = max(self._last_ns, self.get_clock().now().nanoseconds)
        try:
            import yaml
            sim = yaml.safe_load((run_dir / "params" / "vehicle_sim.yaml").read_text())
            source = sim["vehicle_sim"]["ros__parameters"]["scenario"]
        except Exception:   # noqa: BLE001 - no simulator parameter file: the copy stands for it
            source = str(copy)
        self.writer.set_custom_data(SCENARIO_FILE_KEY, str(source))

    def _callback(self, topic: str):
        def write(data: bytes) -> None:
            # Receive time on the node clock, kept monotonic (the /clock message of a step may
            # arrive after that step's other messages in another process).
            now = max(self.get_clock().now().nanoseconds, self._last_ns)
            self._last_ns = now
            self.writer.write(topic, now, data)
            self.last_message_wall = time.monotonic()
            if topic not in _NOT_PER_PERIOD:
                if self._matches is not None:       # the run has started
                    self._matches.stop()
                    self._matches = None
                stamp = cdr_stamp_ns(bytes(data[:12]))
                if stamp is not None and stamp > self.newest_ns.get(topic, -1):
                    self.newest_ns[topic] = stamp
            if topic == topics.SIM_DONE:
                self.done_seen = True
                self.done_ns = cdr_stamp_ns(bytes(data[:12]))
        return write

    def lagging(self) -> list[str]:
        """Per-period topics whose newest message is older than the run's last sample."""
        if self.done_ns is None:
            return []
        return sorted(t for t, ns in self.newest_ns.items() if ns < self.done_ns)

    @property
    def finished(self) -> bool:
        """True once the run has ended, every per-period topic has reached its last sample (or
        stayed silent for LAGGING_WAIT_S), and nothing arrived for ``idle_after_done_s``."""
        if not self.done_seen:
            return False
        quiet = time.monotonic() - self.last_message_wall
        if self.lagging():
            return quiet >= max(LAGGING_WAIT_S, self.idle_after_done_s)
        return quiet >= self.idle_after_done_s

    def close(self) -> None:
        """Finalise the bag (footer + metadata.yaml)."""
        self.writer.close()


def main(args: list[str] | None = None) -> int:
    """Record until the run is over (or SIGINT/SIGTERM); the bag is finalised either way.

    Started by ``scripts/ftc run`` (``FTC_PARENT_PID`` in the environment), it stops as on
    SIGTERM once that parent has gone, however it died (Linux parent-death signal, and a
    check of the parent pid twice a second), so the bag is finalised then too."""
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from ftc_common.parent_watch import follow_parent, watch_parent
    if not follow_parent("recorder"):
        return 1
    rclpy.init(args=args)
    watch_parent()
    node = None
    try:
        node = Recorder()
        spin_until(node, lambda: node.finished)
        return 0
    except (FileExistsError, ValueError) as err:
        print(f"recorder: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
