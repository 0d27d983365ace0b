"""rosbag2-layout MCAP bags: writing recorded CDR bytes, and the type store that reads them.

Bags are written with rosbags' rosbag2 Writer (storage MCAP, profile ros2, ``ros2msg`` schemas
with their dependencies, the ftc_msgs types registered from their .msg text), so rosbags'
AnyReader, mcap with mcap-ros2-support, ``ros2 bag`` and Foxglove read them unchanged.
Closing writes the MCAP footer and ``metadata.yaml``; callers close in ``finally`` (an aborted
``with Writer`` block leaves neither, see ROS_ON_PIP.md "Bags").
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

_ZERO = QosTime(sec=0, nsec=0)
_INFINITE = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)


def ftc_msgs_dir() -> Path:
    """Directory holding ftc_msgs' .msg files: the installed share/ (ament index), else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory("ftc_msgs")) / "msg"
        if path.is_dir():
            return path
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[3] / "msgs" / "ftc_msgs" / "msg"


def make_typestore():
    """A ROS 2 Jazzy type store with every ftc_msgs type registered from its .msg text."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(ftc_msgs_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"ftc_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def offered_qos(latched: bool, depth: int | None = None) -> Qos:
    """The QoS recorded for a topic (what ``ros2 bag play`` and our replay re-offer)."""
    depth = depth or (100 if latched else 10000)   # as ftc_common.ros_io LATCHED_QOS / STREAM_QOS
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
               durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               deadline=_INFINITE, lifespan=_INFINITE, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=_INFINITE, avoid_ros_namespace_conventions=False)


class BagWriter:
    """Append CDR-serialised messages to a new rosbag2 MCAP bag at ``path`` (a directory)."""

    def __init__(self, path: str | Path, typestore=None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"bag directory {self.path} already exists; choose another --out")
        self.typestore = typestore or make_typestore()
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.counts: Counter[str] = Counter()
        self._closed = False

    def add_topic(self, topic: str, msgtype: str, latched: bool = False) -> None:
        """Declare ``topic`` of ROS type ``msgtype`` (e.g. ``ftc_msgs/msg/WheelTorques``)."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=[offered_qos(latched)])

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one message (CDR bytes) received at ``timestamp_ns``."""
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def close(self) -> None:
        """Write the footer and metadata.yaml. Safe to call twice."""
        if not self._closed:
            self._closed = True
            self._writer.close()


def read_bag(path: str | Path, topic_names: set[str] | None = None):
    """Yield ``(topic, timestamp_ns, message)`` in time order (rosbags message objects).

    The types come from the bag's own schemas, so any rosbag2 bag whose definitions it
    carries can be read, not only ours.
    """
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if topic_names is None or c.topic in topic_names]
        for conn, timestamp, raw in reader.messages(connections=conns):
            yield conn.topic, timestamp, reader.deserialize(raw, conn.msgtype)


def bag_counts(path: str | Path) -> dict[str, int]:
    """Message count per topic from the bag's metadata."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts: Counter[str] = Counter()
        for conn in reader.connections:
            counts[conn.topic] += conn.msgcount
        return dict(counts)
