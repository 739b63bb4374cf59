"""The MCAP records of a recording, written with one ``struct`` call per
message: the chunked, uncompressed layout of the mcap package's
``mcap.writer.Writer`` (chunks with CRC, a message index per channel after
each chunk, schemas and channels inside the chunk that first uses them,
metadata and attachments between chunks, a summary section with schemas,
channels, statistics, chunk, attachment and metadata indexes and summary
offsets, the footer with the summary CRC), byte for byte.

The package's writer builds a record object and a dozen small writes per
message; a recording writes a message every few hundred microseconds of
the run, so this module keeps the open chunk as one ``bytearray``, packs a
message's header in one call and the message index of a channel in one
call when its chunk closes. The rare records (header, schema, channel,
metadata, attachment, summary) are the package's own record classes.
``tests/runs/test_recording_bytes.py`` checks the bytes against the
package's writer on random sequences of records.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, ChunkIndex, DataEnd, Footer,
                          Header, McapRecord, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)
from mcap.writer import MCAP0_MAGIC

__all__ = ["ChunkedWriter"]

# opcode, record length, channel id, sequence, log time, publish time (then the data)
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 2 + 4 + 8 + 8
# opcode, record length, start time, end time, uncompressed size, CRC, compression
# (an empty string: its length 0), data length (then the data)
_CHUNK = struct.Struct("<BQQQQIIQ")
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4 + 8
# opcode, record length, channel id, length of the (log time, offset) pairs
_MESSAGE_INDEX = struct.Struct("<BQHI")


class ChunkedWriter:
    """Writes an MCAP file to ``stream`` (opened for binary writing):
    :meth:`start`, then schemas, channels, messages, metadata and
    attachments in any order, :meth:`flush` to close the open chunk,
    :meth:`finish` for the summary and footer. Messages go into the open
    chunk; it is closed when it grows beyond ``chunk_size`` bytes."""

    def __init__(self, stream: IO[bytes], chunk_size: int) -> None:
        self._stream = stream
        self._pos = stream.tell()      # the file's length: counted here, not asked of the OS
        self._chunk_size = int(chunk_size)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        # statistics
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._channel_counts: dict[int, int] = {}
        self._chunk_count = 0
        self._attachment_count = 0
        self._metadata_count = 0
        # the open chunk
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._index: dict[int, list[int]] = {}    # channel -> log time, offset, log time, ...

    # ---- records outside the chunks ----

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def _record(self, record: McapRecord) -> int:
        """Write one record at the end of the file; its length in bytes."""
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._write(data)
        return len(data)

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MCAP0_MAGIC)
        self._record(Header(profile, library))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._pos
        self._metadata_count += 1
        length = self._record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        offset = self._pos
        self._attachment_count += 1
        length = self._record(Attachment(create_time=create_time, log_time=log_time, name=name,
                                         media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=length, create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))

    # ---- records inside the chunks ----

    def _in_chunk(self, record: McapRecord) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._chunk += builder.end()
        if len(self._chunk) > self._chunk_size:
            self._close_chunk()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        self._schemas[sid] = schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._in_chunk(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        self._channels[cid] = channel = Channel(id=cid, topic=topic,
                                                message_encoding=message_encoding,
                                                schema_id=schema_id, metadata=metadata or {})
        self._in_chunk(channel)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        if self._message_count == 0 or log_time < self._start_time:
            self._start_time = log_time
        if log_time > self._end_time:
            self._end_time = log_time
        self._message_count += 1
        counts = self._channel_counts
        counts[channel_id] = counts.get(channel_id, 0) + 1
        chunk = self._chunk
        if self._chunk_messages == 0 or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        self._chunk_messages += 1
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        entries.append(log_time)
        entries.append(len(chunk))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                               log_time, publish_time)
        chunk += data
        if len(chunk) > self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        """The open chunk and its message indexes to the file, in one write
        (nothing without a message: schemas and channels stay for the next)."""
        if self._chunk_messages == 0:
            return
        self._chunk_count += 1
        data = self._chunk
        size = len(data)
        chunk_offset = self._pos
        parts = [_CHUNK.pack(Opcode.CHUNK, _CHUNK_FIXED + size, self._chunk_start,
                             self._chunk_end, size, zlib.crc32(data), 0, size), data]
        index_offset = chunk_offset + 9 + _CHUNK_FIXED + size
        offsets: dict[int, int] = {}
        length = 0
        for cid, entries in self._index.items():
            offsets[cid] = index_offset + length
            n = len(entries)
            parts.append(_MESSAGE_INDEX.pack(Opcode.MESSAGE_INDEX, 6 + 8 * n, cid, 8 * n))
            parts.append(struct.pack(f"<{n}Q", *entries))
            length += 9 + 6 + 8 * n
        self._write(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=9 + _CHUNK_FIXED + size,
            message_index_offsets=offsets, message_index_length=length, compression="",
            compressed_size=size, uncompressed_size=size))
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0
        self._index = {}

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the stream."""
        self._close_chunk()
        self._stream.flush()

    # ---- the end ----

    def finish(self) -> None:
        """The last chunk, the data end, the summary section, the footer and
        the closing magic (the stream stays open)."""
        self._close_chunk()
        self._record(DataEnd(0))
        summary_start = self._pos
        builder = RecordBuilder()
        offsets = []

        def group(opcode: Opcode, records) -> None:
            start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=builder.count - start))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=self._attachment_count, channel_count=len(self._channels),
            channel_message_counts=self._channel_counts, chunk_count=self._chunk_count,
            message_count=self._message_count, message_end_time=self._end_time,
            message_start_time=self._start_time, metadata_count=self._metadata_count,
            schema_count=len(self._schemas))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4,
                                     summary_start if summary else 0, summary_offset_start),
                         zlib.crc32(summary))
        self._write(summary)
        self._record(Footer(summary_start=summary_start if summary else 0,
                            summary_offset_start=summary_offset_start, summary_crc=crc))
        self._write(MCAP0_MAGIC)
