"""rosbag2-layout MCAP bags: writing recorded CDR bytes, and the type store that reads them.

Bags are written with rosbags' rosbag2 Writer (storage MCAP, profile ros2, ``ros2msg`` schemas
with their dependencies, the ftc_msgs types registered from their .msg text), so rosbags'
AnyReader, mcap with mcap-ros2-support, ``ros2 bag`` and Foxglove read them unchanged.
Closing writes the MCAP footer and ``metadata.yaml``; callers close in ``finally`` (an aborted
``with Writer`` block leaves neither, see docs/ros-on-pip.md "Bags").

A run's bag carries its scenario: the scenario file's text as one latched ``std_msgs/String``
on :data:`SCENARIO_TOPIC` (written first, so in the first chunk), its original path in the
metadata's ``custom_data``. :class:`BagWriter` closes a chunk (and flushes the file) once a
chunk spans ``flush_every_ns`` of message time (1 s of sim time), so a recorder killed with
SIGKILL loses at most that much; :func:`reindex` then writes the missing ``metadata.yaml``
from what of the MCAP file is readable, as ``ros2 bag reindex`` does.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

#: the run's scenario file (its text, exactly), latched; not a graph topic (nothing publishes it)
SCENARIO_TOPIC = "/run/scenario"
SCENARIO_TYPE = "std_msgs/msg/String"
#: custom_data keys of metadata.yaml: the scenario file's path on the recording machine, and
#: (written by :func:`reindex`) the one sentence on what a re-indexed bag lost
SCENARIO_FILE_KEY = "ftc.scenario_file"
REINDEXED_KEY = "ftc.reindexed"
#: a chunk is closed and flushed to the file once it spans this much message time
FLUSH_EVERY_NS = 10**9

_ZERO = QosTime(sec=0, nsec=0)
_INFINITE = QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)


def cdr_stamp_ns(data: bytes) -> int | None:
    """The stamp of a serialized message that starts with a std_msgs/Header or a
    builtin_interfaces/Time (/clock): int32 sec, uint32 nanosec after the 4-byte CDR
    encapsulation header (little-endian encodings only; None otherwise)."""
    import struct
    if len(data) < 12 or data[1] not in (1, 3):     # CDR_LE / PL_CDR_LE
        return None
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec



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

    def __init__(self, path: str | Path, typestore=None, flush_every_ns: int | None = FLUSH_EVERY_NS) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"bag directory {self.path} already exists; choose another --out")
        self.typestore = typestore or make_typestore()
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.counts: Counter[str] = Counter()
        self._closed = False
        self.flush_every_ns = flush_every_ns
        self._chunks_flushed = 0
        self.chunks_closed_by_time = 0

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
        self._flush_chunks(int(timestamp_ns))

    def _flush_chunks(self, now_ns: int) -> None:
        """Close the open chunk once it spans ``flush_every_ns``, and push every closed chunk
        to the file. rosbags' MCAP writer closes a chunk only at 1 MiB (a few sim seconds of a
        run) and writes through a buffered file, so without this a SIGKILL loses all since the
        last MiB; the chunk record and its message indexes are now on disk within a sim second."""
        storage = getattr(self._writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        if chunk is None or not hasattr(storage, "close_chunk"):
            return                                  # another storage plugin: nothing to do
        if (self.flush_every_ns is not None and chunk.bio.tell()
                and now_ns - chunk.message_start_time >= self.flush_every_ns):
            storage.close_chunk()
            self.chunks_closed_by_time += 1
        if len(storage.chunks) != self._chunks_flushed:
            self._chunks_flushed = len(storage.chunks)
            storage.bio.flush()

    def write_text(self, topic: str, timestamp_ns: int, text: str) -> None:
        """Append one ``std_msgs/String`` with ``text`` (declare ``topic`` as SCENARIO_TYPE first)."""
        cls = self.typestore.types[SCENARIO_TYPE]
        self.write(topic, timestamp_ns, self.typestore.serialize_cdr(cls(data=text), SCENARIO_TYPE))

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of metadata.yaml (written on close)."""
        self._writer.set_custom_data(key, str(value))

    def close(self) -> None:
        """Write the footer and metadata.yaml. Safe to call twice."""
        if not self._closed:
            self._closed = True
            self._writer.close()


class BadBag(ValueError):
    """A bag that cannot be read as asked; ``str()`` is one sentence naming the file and the fault."""


def _bag_info(bag: Path) -> dict:
    """metadata.yaml's ``rosbag2_bagfile_information``, {} if absent or unreadable."""
    import yaml
    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return info if isinstance(info, dict) else {}
    except Exception:   # noqa: BLE001 - a damaged metadata.yaml only loses what it says
        return {}


def custom_data(path: str | Path) -> dict[str, str]:
    """The ``custom_data`` of the bag's metadata.yaml ({} if none)."""
    return dict(_bag_info(Path(path)).get("custom_data") or {})


def reindexed(path: str | Path) -> str | None:
    """The sentence :func:`reindex` recorded on what the bag lost, None if it was not re-indexed."""
    return custom_data(path).get(REINDEXED_KEY)


def _expected_count(bag: Path) -> int | None:
    """The message count metadata.yaml claims (what the recorder wrote), None if unreadable
    or written by :func:`reindex` (it counts only what was readable)."""
    info = _bag_info(bag)
    if (info.get("custom_data") or {}).get(REINDEXED_KEY):
        return None
    try:
        return int(info["message_count"])
    except (KeyError, TypeError, ValueError):
        return None


def _channel_qos_text(metadata: bytes) -> str:
    """The ``offered_qos_profiles`` entry of an MCAP channel's metadata map ('' if none)."""
    import struct
    pos = 0
    try:
        while pos < len(metadata):
            fields = []
            for _ in range(2):
                (n,) = struct.unpack_from("<I", metadata, pos)
                fields.append(metadata[pos + 4:pos + 4 + n].decode())
                pos += 4 + n
            if fields[0] == "offered_qos_profiles":
                return fields[1]
    except (struct.error, UnicodeDecodeError):
        pass
    return ""


def _cut_chunk_times(scan) -> tuple[int, int] | None:
    """(first, last message time) of the chunk the end of the file cut, None if not a chunk."""
    import struct

    from ftc_tools.bag_salvage import OP_CHUNK
    with scan.path.open("rb") as f:
        f.seek(scan.truncated_at)
        head = f.read(9 + 16)
    if len(head) < 25 or head[0] != OP_CHUNK:
        return None
    start, end = struct.unpack_from("<QQ", head, 9)
    return (start, end) if start <= end else None


def _loss_sentence(bag: Path, scan) -> str:
    """What a re-indexed bag holds and what it lost, in one sentence."""
    readable = scan.readable
    if scan.chunks:
        t0 = min(c.start_ns for c in scan.chunks) * 1e-9
        t1 = max(c.end_ns for c in scan.chunks) * 1e-9
        held = f"{readable} messages in {len(scan.chunks)} chunks are readable (t = {t0:.2f} to {t1:.2f} s)"
    else:
        t1 = None
        held = "no message is readable"
    lost = []
    after = "" if t1 is None else f" after t = {t1:.2f} s"
    if scan.truncated_at is not None:
        cut = _cut_chunk_times(scan)
        what = (f"a chunk of t = {cut[0] * 1e-9:.2f} to {cut[1] * 1e-9:.2f} s" if cut
                else f"a record, the messages recorded{after}")
        lost.append(f"the last {scan.size - scan.truncated_at:,} bytes ({what}, cut off by the end "
                    "of the file) are lost")
    elif scan.stopped_at is not None:
        lost.append(f"nothing from the malformed record at byte {scan.stopped_at:,} on could be read")
    elif not scan.has_footer:
        lost.append(f"the file ends after its last chunk without the MCAP summary: anything "
                    f"recorded{after} never reached the disk")
    if scan.bad_chunks:
        times = [(a, b) for _, _, a, b in scan.bad_chunks if a is not None]
        span = (f", t = {min(a for a, _ in times) * 1e-9:.2f} to {max(b for _, b in times) * 1e-9:.2f} s"
                if times else "")
        lost.append(f"{len(scan.bad_chunks)} unreadable chunks are dropped{span}")
    if scan.loose_messages:
        lost.append(f"{scan.loose_messages} messages outside chunks are not salvaged")
    tail = "; ".join(lost) if lost else "nothing was lost"
    return f"{bag} had no metadata.yaml (its recorder did not close it); re-indexed from " \
           f"{scan.path.name}: {held}; {tail}"


def reindex(path: str | Path) -> str:
    """Write the missing ``metadata.yaml`` of bag directory ``path`` from its MCAP file (as
    ``ros2 bag reindex`` does): topics, types, recorded QoS, per-topic counts, start and
    duration of the readable chunks (:func:`ftc_tools.bag_salvage.scan_mcap`). Returns one
    sentence on what is readable and what was lost (also kept in ``custom_data``, so later
    reads of the bag say it again). BadBag if there is no single MCAP file, or it is not MCAP.
    An existing metadata.yaml is left alone (FileExistsError)."""
    import yaml

    from ftc_tools.bag_salvage import scan_mcap

    bag = Path(path)
    if (bag / "metadata.yaml").exists():
        raise FileExistsError(f"{bag / 'metadata.yaml'} exists; nothing to re-index")
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise BadBag(f"{bag} is not a rosbag2 bag (no metadata.yaml, and "
                     f"{'no' if not files else len(files)} .mcap files to re-index from)")
    try:
        scan = scan_mcap(files[0])
    except ValueError as err:
        raise BadBag(str(err)) from None
    counts: Counter[int] = Counter()
    for chunk in scan.chunks:
        counts.update(chunk.counts)
    start = min((c.start_ns for c in scan.chunks), default=0)
    end = max((c.end_ns for c in scan.chunks), default=0)
    total = sum(counts.values())
    sentence = _loss_sentence(bag, scan)
    topics = []
    for cid, (sid, topic, metadata) in sorted(scan.channels.items()):
        if sid not in scan.schemas:
            continue
        topics.append({
            "topic_metadata": {"name": topic, "type": scan.schemas[sid][0], "serialization_format": "cdr",
                               "offered_qos_profiles": _channel_qos_text(metadata),
                               "type_description_hash": ""},
            "message_count": counts.get(cid, 0)})
    info = {
        "version": Writer.VERSION_LATEST, "storage_identifier": "mcap",
        "relative_file_paths": [files[0].name],
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total, "topics_with_message_count": topics,
        "compression_format": "", "compression_mode": "",
        "files": [{"path": files[0].name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": max(0, end - start)}, "message_count": total}],
        "custom_data": {REINDEXED_KEY: sentence},
        "ros_distro": "rosbags",
    }
    with (bag / "metadata.yaml").open("x") as f:
        yaml.safe_dump({"rosbag2_bagfile_information": info}, f, default_flow_style=False, sort_keys=False)
    return sentence


def ensure_indexed(path: str | Path) -> str | None:
    """Re-index a bag directory without metadata.yaml that holds one MCAP file (a killed
    recorder's); the sentence on what was lost, or None when nothing needed doing."""
    bag = Path(path)
    if (bag / "metadata.yaml").exists() or not bag.is_dir() or len(list(bag.glob("*.mcap"))) != 1:
        return None
    return reindex(bag)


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
    if reindexed(bag):
        reader = _salvage_reader(bag, typestore)
        if reader is not None:
            if reader.message_count == 0 and not allow_empty:
                reader.close()
                raise BadBag(f"{bag} holds no readable messages ({reindexed(bag)})")
            return reader
    reader = AnyReader([bag], default_typestore=typestore or get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as err:   # noqa: BLE001 - rosbags raises several kinds; all become one sentence
        raise _bad(bag, err, needs) from None
    if reader.message_count == 0 and not allow_empty:
        reader.close()
        raise BadBag(f"{bag} holds no messages (an empty bag)")
    return reader


def _salvage_reader(bag: Path, typestore=None):
    """A SalvageReader of a re-indexed bag whose MCAP file rosbags cannot open (no footer, or
    damaged); None if the file is whole (AnyReader reads it then)."""
    from ftc_tools.bag_salvage import SalvageReader

    try:
        scan, _ = scan_damage(bag)
    except BadBag:
        return None
    if scan is None or (scan.has_footer and not scan.damaged):
        return None
    return SalvageReader(scan, typestore or make_typestore())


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


def bag_scenario(path: str | Path) -> str | None:
    """The scenario file's text recorded on SCENARIO_TOPIC of bag ``path`` (None if none: an
    older bag, or a bag not of a run). Reads only the chunks holding that topic."""
    bag = Path(path)
    try:
        reader = open_reader(bag, allow_empty=True)
    except BadBag:
        return None
    try:
        conns = [c for c in reader.connections if c.topic == SCENARIO_TOPIC and c.msgtype == SCENARIO_TYPE]
        if not conns:
            return None
        for conn, _, raw in reader.messages(connections=conns):
            return reader.deserialize(raw, conn.msgtype).data
        return None
    except Exception:   # noqa: BLE001 - a damaged bag only loses the copy; callers fall back
        return None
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
