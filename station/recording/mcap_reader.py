"""Reads a recording - also one whose run was killed: the file is parsed
record by record from the start (chunks opened and their CRC checked), and
reading stops at the first record that is not complete. The result says
what was lost: the bytes dropped after the last complete record, the time
of the last complete message, and whether the summary and footer of a clean
close are there.

A file damaged in the middle - a chunk whose CRC does not match, a record
of no MCAP kind, a record that cannot be parsed, a message that is not JSON,
a record running past the end of a file that was closed - is not a
truncation: :func:`read_recording` raises a UserError naming the byte.

::

    rec = read_recording("run.mcap")
    rec.describe()
    # 'run.mcap: truncated (not closed: the last record is incomplete): 9123
    #  messages, complete up to t = 4.870 s; 37 bytes of an incomplete record dropped'
    rec.of("cpu2/state")          # the controller's state messages, decoded
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema

from v15base.errors import UserError
from v15base.text_file import regular_file

__all__ = ["RecordedMessage", "Recording", "Truncation", "read_recording"]

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")
_OPCODES = frozenset(range(0x01, 0x11))


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    t_ms: float | None   # the run's time stamp (the payload's t_ms; None on derived channels)
    seq: int
    data: bytes          # the JSON payload as recorded
    log_time: int = 0    # ns (real time: wall clock; lockstep: virtual, docs/recording_format.md)
    publish_time: int = 0

    def decoded(self) -> dict:
        return json.loads(self.data)


@dataclass(frozen=True)
class Truncation:
    """What a killed run's file lost."""

    bytes_dropped: int               # bytes after the last complete record
    last_complete_t_ms: float | None # time stamp of the last complete message
    reason: str


@dataclass
class Recording:
    path: str
    size: int
    messages: list[RecordedMessage] = field(default_factory=list)
    metadata: dict[str, dict] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    schemas: dict[str, tuple[str, str, bytes]] = field(default_factory=dict)  # topic -> (name, encoding, data)
    chunks: int = 0
    profile: str = ""
    library: str = ""
    complete: bool = False           # footer and closing magic present
    truncation: Truncation | None = None

    def topics(self) -> list[str]:
        return sorted({m.topic for m in self.messages})

    def of(self, topic_suffix: str) -> list[dict]:
        """Decoded messages of the topics ending in ``topic_suffix`` (e.g.
        ``"cpu2/state"``), in file order."""
        return [m.decoded() for m in self.messages if m.topic.endswith(topic_suffix)]

    @property
    def end_t_ms(self) -> float | None:
        return max((m.t_ms for m in self.messages if m.t_ms is not None), default=None)

    def describe(self) -> str:
        end = self.end_t_ms
        upto = "no messages" if end is None else f"complete up to t = {end / 1000.0:.3f} s"
        if self.complete:
            return f"{self.path}: complete: {len(self.messages)} messages, {upto}"
        tr = self.truncation
        return (f"{self.path}: truncated ({tr.reason}): {len(self.messages)} messages, {upto}; "
                f"{tr.bytes_dropped} bytes of an incomplete record dropped")


class _Corrupted(Exception):
    pass


def read_recording(path) -> Recording:
    """Read a recording; never raises on truncation (see :class:`Truncation`),
    a UserError if the file is not a recording at all or is damaged in the
    middle."""
    p = Path(path)
    regular_file(p)                         # a FIFO would block, a device never end
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise UserError(f"{p}: cannot read the recording ({exc.strerror})") from None
    if not raw.startswith(MAGIC):
        raise UserError(f"{p}: not an MCAP recording (no MCAP magic at the start)")
    closed = len(raw) >= 2 * len(MAGIC) and raw.endswith(MAGIC)
    rec = Recording(str(p), len(raw))
    reader = _Reader(rec)
    pos = len(MAGIC)
    end = len(raw)
    reason = None
    while True:
        if pos == end:
            reason = "not closed: no footer"
            break
        if end - pos < _HEAD.size:
            reason = "not closed: the last record header is incomplete"
            break
        opcode, length = _HEAD.unpack_from(raw, pos)
        if opcode not in _OPCODES:
            raise UserError(f"{p}: corrupted at byte {pos}: no MCAP record of kind {opcode:#x} "
                            "(damaged in the middle, not a truncation)")
        body_start = pos + _HEAD.size
        if end - body_start < length:
            if closed:
                raise UserError(f"{p}: corrupted at byte {pos}: a record of {length} bytes runs "
                                "past the end of a closed file (damaged, not a truncation)")
            reason = "not closed: the last record is incomplete"
            break
        try:
            if reader.record(opcode, raw[body_start:body_start + length]):
                pos = body_start + length
                rec.complete = raw[pos:pos + len(MAGIC)] == MAGIC
                if not rec.complete:
                    reason = "the closing magic after the footer is missing"
                break
        except _Corrupted as exc:
            raise UserError(f"{p}: corrupted at byte {pos}: {exc} (damaged in the middle, "
                            "not a truncation)") from None
        except Exception as exc:  # noqa: BLE001 - a complete record that does not parse
            raise UserError(f"{p}: corrupted at byte {pos}: record of kind {opcode:#x} does not "
                            f"parse ({type(exc).__name__}; damaged, not a truncation)") from None
        pos = body_start + length
    if not rec.complete:
        rec.truncation = Truncation(end - pos, rec.end_t_ms, reason or "unknown")
    return rec


class _Reader:
    """Records into a Recording (top level and inside chunks)."""

    def __init__(self, rec: Recording) -> None:
        self.rec = rec
        self.channels: dict[int, tuple[str, int]] = {}
        self.schemas: dict[int, tuple[str, str, bytes]] = {}

    def record(self, opcode: int, body: bytes) -> bool:
        """Read one record; True at the footer."""
        stream = ReadDataStream(io.BytesIO(body))
        rec = self.rec
        if opcode == Opcode.MESSAGE:
            m = Message.read(stream, len(body))
            topic = self.channels.get(m.channel_id, (f"#{m.channel_id}", 0))[0]
            data = bytes(m.data)
            try:
                msg = json.loads(data)
            except ValueError:
                raise _Corrupted(f"a message of {topic} is not JSON") from None
            t = msg.get("t_ms") if isinstance(msg, dict) else None
            t = float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) else None
            rec.messages.append(RecordedMessage(topic, t, m.sequence, data, m.log_time,
                                                m.publish_time))
        elif opcode == Opcode.CHUNK:
            c = Chunk.read(stream)
            if c.compression not in ("",):
                raise _Corrupted(f"a chunk compressed with {c.compression!r} (v15hil writes none)")
            if len(c.data) != c.uncompressed_size or (c.uncompressed_crc
                                                      and zlib.crc32(c.data) != c.uncompressed_crc):
                raise _Corrupted("a chunk whose CRC does not match its content")
            rec.chunks += 1
            pos, data = 0, c.data
            while pos < len(data):
                if len(data) - pos < _HEAD.size:
                    raise _Corrupted("a chunk ends inside a record header")
                op, n = _HEAD.unpack_from(data, pos)
                if op not in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE) \
                        or len(data) - pos - _HEAD.size < n:
                    raise _Corrupted("a chunk holds a damaged record")
                self.record(op, data[pos + _HEAD.size:pos + _HEAD.size + n])
                pos += _HEAD.size + n
        elif opcode == Opcode.SCHEMA:
            s = Schema.read(stream)
            self.schemas[s.id] = (s.name, s.encoding, bytes(s.data))
        elif opcode == Opcode.CHANNEL:
            c = Channel.read(stream)
            self.channels[c.id] = (c.topic, c.schema_id)
            if c.schema_id in self.schemas:
                rec.schemas[c.topic] = self.schemas[c.schema_id]
        elif opcode == Opcode.METADATA:
            md = Metadata.read(stream)
            try:
                rec.metadata[md.name] = json.loads(md.metadata.get("json", "{}"))
            except ValueError:
                rec.metadata[md.name] = dict(md.metadata)
        elif opcode == Opcode.ATTACHMENT:
            a = Attachment.read(stream)
            rec.attachments[a.name] = bytes(a.data)
        elif opcode == Opcode.HEADER:
            h = Header.read(stream)
            rec.profile, rec.library = h.profile, h.library
        elif opcode == Opcode.FOOTER:
            return True
        return False
