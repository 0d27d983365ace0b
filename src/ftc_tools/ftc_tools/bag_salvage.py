"""What is readable of a damaged MCAP bag file (truncated, or with corrupt chunks), and how much.

A recorder killed mid-run leaves an MCAP file without its summary and footer; a disk error
leaves garbage in the middle. rosbags' reader refuses both (the footer) or fails half-way
(a bad record). :func:`scan_mcap` walks the file's records itself, one pass without decoding
any message: every chunk (MCAP's unit of messages, about 1 MB in our bags) whose records all
parse is kept, a chunk cut by the end of the file or holding a malformed record is dropped
whole (a record after garbage cannot be trusted). Garbage over a chunk boundary stops the walk;
the chunks after it are then found through the summary's chunk index, if the footer is intact. :class:`SalvageReader` then reads the kept
chunks with the small part of rosbags' AnyReader interface that replay uses, and
:meth:`McapScan.damage` says in one sentence what was lost. Chunks without a CRC (rosbags
writes none) can still hold garbage inside a message's bytes that no structure check sees.
"""
from __future__ import annotations

import heapq
import struct
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F
_VALID_OPS = set(range(0x01, 0x10))


class _Malformed(Exception):
    """A record that does not parse (the reason is the message)."""


@dataclass
class Chunk:
    offset: int                       # of the chunk record in the file
    start_ns: int
    end_ns: int
    compression: str
    data_offset: int                  # of the (compressed) records
    data_size: int
    uncompressed_size: int
    crc: int
    counts: dict[int, int] = field(default_factory=dict)   # channel id -> messages


@dataclass
class McapScan:
    """The result of :func:`scan_mcap`."""

    path: Path
    size: int
    chunks: list[Chunk] = field(default_factory=list)       # the readable ones
    #: (offset, reason, first and last message time or None) of the dropped chunks
    bad_chunks: list[tuple[int, str, int | None, int | None]] = field(default_factory=list)
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # id -> name, encoding, text
    channels: dict[int, tuple[int, str, bytes]] = field(default_factory=dict)  # id -> schema, topic, metadata
    truncated_at: int | None = None   # offset of the record cut by the end of the file
    stopped_at: int | None = None     # offset of a malformed top-level record (rest not read)
    loose_messages: int = 0           # messages outside chunks (counted, not salvaged)
    has_footer: bool = False
    resynced_from: int | None = None  # a malformed record there, the chunks after it found via the summary

    @property
    def damaged(self) -> bool:
        return bool(self.bad_chunks or self.truncated_at is not None or self.stopped_at is not None
                    or self.resynced_from is not None)

    @property
    def readable(self) -> int:
        return sum(sum(c.counts.values()) for c in self.chunks)

    def damage(self, expected: int | None = None) -> str:
        """One sentence: what is wrong with the file and how many messages are readable."""
        if not self.damaged:
            return f"{self.path} is intact"
        if self.truncated_at is not None and not self.has_footer:
            what = f"is truncated (it ends at byte {self.size:,}, inside a record, without the MCAP footer)"
        elif self.stopped_at is not None or self.truncated_at is not None:
            at = self.stopped_at if self.stopped_at is not None else self.truncated_at
            what = f"is corrupt (a malformed record at byte {at:,}; nothing after it can be read)"
        elif not self.bad_chunks:
            what = (f"is corrupt (a malformed record at byte {self.resynced_from:,}, between chunks: "
                    "every chunk was found through the summary)")
        else:
            offset, reason, _, _ = self.bad_chunks[0]
            what = (f"is corrupt ({len(self.bad_chunks)} of {len(self.bad_chunks) + len(self.chunks)} "
                    f"chunks unreadable, the first at byte {offset:,}: {reason})")
        of = f" of {expected}" if expected is not None else ""
        lost = sorted((a, b) for _, _, a, b in self.bad_chunks if a is not None)
        if self.truncated_at is not None or self.stopped_at is not None or not lost:
            end = max((c.end_ns for c in self.chunks), default=None)
            span = "" if end is None else f", up to t = {end * 1e-9:.2f} s"
        else:
            span = f", those of t = {lost[0][0] * 1e-9:.2f} to {max(b for _, b in lost) * 1e-9:.2f} s are lost"
        return f"{self.path} {what}: {self.readable}{of} messages are readable{span}"


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > len(buf):
        raise _Malformed("string runs past its record")
    return buf[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def _schema_or_channel(scan: McapScan, op: int, body: bytes) -> None:
    try:
        if op == OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", body, 0)
            name, pos = _string(body, 2)
            encoding, pos = _string(body, pos)
            (n,) = struct.unpack_from("<I", body, pos)
            scan.schemas[sid] = (name, encoding, body[pos + 4:pos + 4 + n])
        else:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, pos = _string(body, 4)
            _, pos = _string(body, pos)                       # message encoding (cdr)
            (n,) = struct.unpack_from("<I", body, pos)
            scan.channels[cid] = (sid, topic, body[pos + 4:pos + 4 + n])
    except (struct.error, UnicodeDecodeError) as err:
        raise _Malformed(f"bad {'schema' if op == OP_SCHEMA else 'channel'} record ({err})") from None


def _records(data: bytes):
    """(opcode, body) of each record of a chunk's uncompressed records; _Malformed if one is bad."""
    pos = 0
    while pos < len(data):
        if pos + 9 > len(data):
            raise _Malformed("a record header runs past the chunk")
        op, length = struct.unpack_from("<BQ", data, pos)
        if op not in _VALID_OPS or pos + 9 + length > len(data):
            raise _Malformed(f"invalid record (opcode {op:#04x}, length {length})")
        yield op, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def _chunk_records(f, chunk: Chunk) -> bytes:
    from rosbags.rosbag2.storage_mcap import decompress

    f.seek(chunk.data_offset)
    try:
        return decompress(f.read(chunk.data_size), chunk.compression, chunk.uncompressed_size, chunk.crc)
    except Exception as err:   # rosbags' ReaderError, or the decompressor's own
        raise _Malformed(str(err) or type(err).__name__) from None


def _read_chunk(scan: McapScan, f, offset: int, body_size: int) -> None:
    head = f.read(min(body_size, 4096))
    try:
        start, end, usize, crc = struct.unpack_from("<QQQI", head, 0)
        compression, pos = _string(head, 28)
        (csize,) = struct.unpack_from("<Q", head, pos)
    except (struct.error, UnicodeDecodeError, _Malformed):
        scan.bad_chunks.append((offset, "bad chunk header", None, None))
        return
    chunk = Chunk(offset, start, end, compression, offset + 9 + pos + 8, csize, usize, crc)
    if pos + 8 + csize > body_size:
        scan.bad_chunks.append((offset, "chunk data runs past its record", start, end))
        return
    counts: dict[int, int] = {}
    try:
        for op, body in _records(_chunk_records(f, chunk)):
            if op in (OP_SCHEMA, OP_CHANNEL):
                _schema_or_channel(scan, op, body)
            elif op == OP_MESSAGE:
                if len(body) < 22:
                    raise _Malformed(f"message record of {len(body)} bytes")
                (cid,) = struct.unpack_from("<H", body, 0)
                if cid not in scan.channels:
                    raise _Malformed(f"message of undeclared channel {cid}")
                counts[cid] = counts.get(cid, 0) + 1
    except _Malformed as err:
        scan.bad_chunks.append((offset, str(err), start, end))
        return
    chunk.counts = counts
    scan.chunks.append(chunk)


def scan_mcap(path: str | Path) -> McapScan:
    """Walk ``path``'s records (see the module docstring); ValueError if it is no MCAP file at all."""
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        raise ValueError(f"{path} is empty (0 bytes)")
    scan = McapScan(path, size)
    with path.open("rb") as f:
        if f.read(8) != MAGIC:
            raise ValueError(f"{path} is not an MCAP file (its first bytes are not the MCAP magic)")
        f.seek(size - 8)
        scan.has_footer = f.read(8) == MAGIC
        pos = 8
        while pos < size:
            f.seek(pos)
            header = f.read(9)
            if len(header) < 9:
                scan.truncated_at = pos
                break
            op, length = struct.unpack("<BQ", header)
            if op not in _VALID_OPS:
                scan.stopped_at = pos
                break
            end = pos + 9 + length
            if end > size:
                scan.truncated_at = pos
                break
            if op in (OP_DATA_END, OP_FOOTER):
                break                   # the summary repeats what the data section held
            if op == OP_CHUNK:
                _read_chunk(scan, f, pos, length)
            elif op in (OP_SCHEMA, OP_CHANNEL):
                try:
                    _schema_or_channel(scan, op, f.read(length))
                except _Malformed:
                    scan.stopped_at = pos
                    break
            elif op == OP_MESSAGE:
                scan.loose_messages += 1
            pos = end
        if scan.stopped_at is not None and scan.has_footer:
            _resync_from_summary(scan, f)
    return scan


def _resync_from_summary(scan: McapScan, f) -> None:
    """Past a malformed top-level record (garbage over a chunk boundary), find the chunks after
    it through the summary's chunk indexes, when the footer and summary are intact: those whose
    record is whole are read, the others are dropped (with their times from the index)."""
    size = scan.size
    f.seek(size - 8 - 29)
    record = f.read(29)
    if len(record) < 29 or record[0] != OP_FOOTER:
        return
    summary_start, _ = struct.unpack_from("<QQ", record, 9)
    if not scan.stopped_at < summary_start < size:
        return
    f.seek(summary_start)
    summary = f.read(size - 8 - 29 - summary_start)
    indexes = []
    pos = 0
    try:
        while pos + 9 <= len(summary):
            op, length = struct.unpack_from("<BQ", summary, pos)
            body = summary[pos + 9:pos + 9 + length]
            if op == 0x08:                                    # chunk index
                start, end, offset, _ = struct.unpack_from("<QQQQ", body, 0)
                indexes.append((offset, start, end))
            elif op in (OP_SCHEMA, OP_CHANNEL):
                _schema_or_channel(scan, op, body)
            pos += 9 + length
    except (struct.error, _Malformed):
        return                                                # a damaged summary: no resync
    after = sorted(i for i in indexes if i[0] >= scan.stopped_at)
    if not after:
        return
    for offset, start, end in after:
        f.seek(offset)
        header = f.read(9)
        if len(header) == 9:
            op, length = struct.unpack("<BQ", header)
            if op == OP_CHUNK and offset + 9 + length <= summary_start:
                _read_chunk(scan, f, offset, length)
                continue
        scan.bad_chunks.append((offset, "its chunk record is overwritten", start, end))
    scan.resynced_from = scan.stopped_at
    scan.stopped_at = None


class SalvageReader:
    """The readable chunks of a scanned MCAP file, read like rosbags' AnyReader (the part replay uses)."""

    def __init__(self, scan: McapScan, typestore=None) -> None:
        from rosbags.rosbag2.storage_mcap import get_qos

        self.scan = scan
        self.typestore = typestore
        counts: dict[int, int] = {}
        for chunk in scan.chunks:
            for cid, n in chunk.counts.items():
                counts[cid] = counts.get(cid, 0) + n
        self.connections = []
        for cid, (sid, topic, metadata) in sorted(scan.channels.items()):
            if sid not in scan.schemas:
                continue
            self.connections.append(SimpleNamespace(
                id=cid, topic=topic, msgtype=scan.schemas[sid][0], msgcount=counts.get(cid, 0),
                ext=SimpleNamespace(offered_qos_profiles=get_qos(metadata))))
        self.message_count = scan.readable
        self.start_time = min((c.start_ns for c in scan.chunks), default=0)
        self.end_time = max((c.end_ns + 1 for c in scan.chunks), default=0)
        self.duration = self.end_time - self.start_time
        self._file = scan.path.open("rb")

    def close(self) -> None:
        self._file.close()

    def deserialize(self, raw: bytes, msgtype: str):
        """A message object of ``msgtype`` from CDR bytes (types of ``typestore``: default the
        ROS 2 Jazzy types and ftc_msgs, :func:`ftc_tools.bag_io.make_typestore`)."""
        if self.typestore is None:
            from ftc_tools.bag_io import make_typestore
            self.typestore = make_typestore()
        return self.typestore.deserialize_cdr(raw, msgtype)

    def _chunk_messages(self, chunk: Chunk, wanted: dict, start: int):
        yield chunk.start_ns, -1, None, b""          # a placeholder: read the chunk when it is due
        out = []
        for op, body in _records(_chunk_records(self._file, chunk)):
            if op == OP_MESSAGE:
                cid, _, log_time = struct.unpack_from("<HIQ", body, 0)
                if cid in wanted and log_time >= start:
                    out.append((log_time, len(out), wanted[cid], body[22:]))
        out.sort(key=lambda m: (m[0], m[1]))
        yield from out

    def messages(self, connections=None, start: int | None = None):
        """Yield ``(connection, timestamp_ns, raw CDR bytes)`` in time order."""
        wanted = {c.id: c for c in (self.connections if connections is None else connections)}
        start = start or 0
        sources = [self._chunk_messages(c, wanted, start) for c in self.scan.chunks
                   if c.end_ns >= start and any(cid in wanted for cid in c.counts)]
        for t_ns, index, conn, raw in heapq.merge(*sources, key=lambda m: (m[0], m[1] >= 0)):
            if index >= 0:
                yield conn, t_ns, raw
