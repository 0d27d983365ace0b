"""rosbag2-layout MCAP bags: writing recorded CDR bytes, and the type store that reads them.

Bags are written with rosbags' rosbag2 Writer (storage MCAP, profile ros2, ``ros2msg`` schemas
with their dependencies, the ftc_msgs types registered from their .msg text), so rosbags'
AnyReader, mcap with mcap-ros2-support, ``ros2 bag`` and Foxglove read them unchanged.
Closing writes the MCAP footer and ``metadata.yaml``; callers close in ``finally`` (an aborted
``with Writer`` block leaves neither, see docs/ros-on-pip.md "Bags").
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


class BadBag(ValueError):
    """A bag that cannot be read as asked; ``str()`` is one sentence naming the file and the fault."""


def _expected_count(bag: Path) -> int | None:
    """The message count metadata.yaml claims (what the recorder wrote), None if unreadable."""
    import yaml
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return int(info["message_count"])
    except Exception:   # noqa: BLE001 - a damaged metadata.yaml only loses the count
        return None


def scan_damage(path: str | Path):
    """(the scan of ``path``'s single MCAP file, None if not one MCAP file; one-sentence damage or None).

    ValueError (BadBag) when the file is not MCAP at all or empty.
    """
    from ftc_tools.bag_salvage import scan_mcap

    bag = Path(path)
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        return None, None
    try:
        scan = scan_mcap(files[0])
    except ValueError as err:
        raise BadBag(str(err)) from None
    return scan, (scan.damage(_expected_count(bag)) if scan.damaged else None)


def _bad(path: Path, err: Exception, needs: str) -> BadBag:
    """The one-sentence BadBag for a read of ``path`` that failed with ``err``."""
    if isinstance(err, BadBag):
        return err
    try:
        _, damage = scan_damage(path)
    except BadBag as bad:
        return bad
    if damage:
        return BadBag(f"{damage}; only scripts/ftc replay can use the readable part, {needs}")
    return BadBag(f"{path} cannot be read ({type(err).__name__}: {err})")


def open_reader(path: str | Path, needs: str = "this command needs the whole bag", allow_empty: bool = False,
                typestore=None):
    """An opened rosbags AnyReader of ``path`` (``typestore``: default ROS 2 Jazzy); BadBag (one
    sentence) if it is not a readable rosbag2 bag, or holds no messages (unless ``allow_empty``).
    The caller closes it."""
    from rosbags.highlevel import AnyReader

    bag = Path(path)
    if not (bag / "metadata.yaml").exists():
        raise BadBag(f"{bag} is not a rosbag2 bag (no metadata.yaml)")
    reader = AnyReader([bag], default_typestore=typestore or get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as err:   # noqa: BLE001 - rosbags raises several kinds; all become one sentence
        raise _bad(bag, err, needs) from None
    if reader.message_count == 0 and not allow_empty:
        reader.close()
        raise BadBag(f"{bag} holds no messages (an empty bag)")
    return reader


def read_bag(path: str | Path, topic_names: set[str] | None = None,
             needs: str = "this command needs the whole bag", allow_empty: bool = False):
    """Yield ``(topic, timestamp_ns, message)`` in time order (rosbags message objects).

    The types come from the bag's own schemas, so any rosbag2 bag whose definitions it
    carries can be read, not only ours. A topic of this project recorded with another type
    than ``ftc_common.topics.TOPIC_TYPES`` names, and a bag that cannot be read (truncated,
    corrupt, or empty unless ``allow_empty``), raise BadBag with one sentence (``needs`` ends it:
    why the readable part is not enough).
    """
    from ftc_common.topics import TOPIC_TYPES

    bag = Path(path)
    reader = open_reader(bag, needs, allow_empty)
    try:
        conns = [c for c in reader.connections if topic_names is None or c.topic in topic_names]
        for c in conns:
            expected = TOPIC_TYPES.get(c.topic)
            if expected is not None and c.msgtype != expected:
                raise BadBag(f"{bag}: topic {c.topic} was recorded as {c.msgtype}, not {expected}")
        try:
            for conn, timestamp, raw in reader.messages(connections=conns):
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as err:   # noqa: BLE001 - garbage bytes fail in many ways
                    raise BadBag(f"{bag} is corrupt: a {conn.msgtype} message on {conn.topic} at "
                                 f"t = {timestamp * 1e-9:.3f} s does not decode ({type(err).__name__})") from None
                yield conn.topic, timestamp, msg
        except BadBag:
            raise
        except Exception as err:   # noqa: BLE001 - a malformed record half-way
            raise _bad(bag, err, needs) from None
    finally:
        reader.close()


def bag_counts(path: str | Path) -> dict[str, int]:
    """Message count per topic from the bag's metadata."""
    reader = open_reader(path, allow_empty=True)
    try:
        counts: Counter[str] = Counter()
        for conn in reader.connections:
            counts[conn.topic] += conn.msgcount
        return dict(counts)
    finally:
        reader.close()
