"""Reads a recording - also one whose run was killed: the file is parsed
record by record from the start, and reading stops at the first record that
is not complete. The result says what was lost: the bytes dropped after the
last complete record, the time of the last complete message, and whether
the summary and footer of a clean close are there.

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
from dataclasses import dataclass, field
from pathlib import Path

from v15hil.errors import UserError

__all__ = ["RecordedMessage", "Recording", "Truncation", "read_recording"]

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    t_ms: float          # log time (the run's time stamp)
    seq: int
    data: bytes          # the JSON payload as recorded

    def decoded(self) -> dict:
        return json.loads(self.data)


@dataclass(frozen=True)
class Truncation:
    """What a killed run's file lost."""

    bytes_dropped: int               # bytes after the last complete record
    last_complete_t_ms: float | None # log time of the last complete message
    reason: str


@dataclass
class Recording:
    path: str
    size: int
    messages: list[RecordedMessage] = field(default_factory=list)
    metadata: dict[str, dict] = field(default_factory=dict)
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
        return max((m.t_ms for m in self.messages), default=None)

    def describe(self) -> str:
        end = self.end_t_ms
        upto = "no messages" if end is None else f"complete up to t = {end / 1000.0:.3f} s"
        if self.complete:
            return f"{self.path}: complete: {len(self.messages)} messages, {upto}"
        tr = self.truncation
        return (f"{self.path}: truncated ({tr.reason}): {len(self.messages)} messages, {upto}; "
                f"{tr.bytes_dropped} bytes of an incomplete record dropped")


def read_recording(path) -> Recording:
    """Read a recording; never raises on truncation (see :class:`Truncation`),
    a UserError if the file is not a recording at all."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Footer, Header, Message, Metadata

    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise UserError(f"{p}: cannot read the recording ({exc.strerror})") from None
    if not raw.startswith(MAGIC):
        raise UserError(f"{p}: not an MCAP recording (no MCAP magic at the start)")
    rec = Recording(str(p), len(raw))
    channels: dict[int, str] = {}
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
        body_start = pos + _HEAD.size
        if end - body_start < length:
            reason = "not closed: the last record is incomplete"
            break
        stream = ReadDataStream(io.BytesIO(raw[body_start:body_start + length]))
        try:
            if opcode == Opcode.MESSAGE:
                m = Message.read(stream, length)
                rec.messages.append(RecordedMessage(channels.get(m.channel_id, f"#{m.channel_id}"),
                                                    m.log_time / 1e6, m.sequence, bytes(m.data)))
            elif opcode == Opcode.CHANNEL:
                c = Channel.read(stream)
                channels[c.id] = c.topic
            elif opcode == Opcode.METADATA:
                md = Metadata.read(stream)
                try:
                    rec.metadata[md.name] = json.loads(md.metadata.get("json", "{}"))
                except ValueError:
                    rec.metadata[md.name] = dict(md.metadata)
            elif opcode == Opcode.HEADER:
                h = Header.read(stream)
                rec.profile, rec.library = h.profile, h.library
            elif opcode == Opcode.FOOTER:
                Footer.read(stream)
                pos = body_start + length
                rec.complete = raw[pos:pos + len(MAGIC)] == MAGIC
                if not rec.complete:
                    reason = "the closing magic after the footer is missing"
                break
        except Exception:  # noqa: BLE001 - a damaged record ends the readable part
            reason = f"record at byte {pos} (opcode {opcode:#x}) is damaged"
            break
        pos = body_start + length
    if not rec.complete:
        rec.truncation = Truncation(end - pos, rec.end_t_ms, reason or "unknown")
    return rec
