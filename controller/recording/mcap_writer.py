"""The recording file: MCAP (the robotics convention), written append-only
so that a run killed at any moment leaves a readable file.

- unchunked: every message is one MCAP Message record written straight to
  the file (no chunk waits in memory to be closed);
- flushed to the operating system at least every ``flush_s`` (default 50 ms,
  well inside the 100 ms the format promises) by a flusher thread - a process
  killed with SIGKILL loses at most what was written since;
- one channel per topic (the Zenoh key expression), message encoding
  ``json``, schema encoding ``jsonschema`` (a permissive object schema named
  after the topic); log and publish time = the run's time stamp (ms since
  the start, as ns); sequence = the publisher's ``seq``;
- metadata record ``run`` at the start (the run's settings), ``summary`` at
  the end (a clean close also writes MCAP's summary section and footer).
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

from v15hil.errors import UserError

__all__ = ["RecordingWriter", "SCHEMA"]

PROFILE = "v15hil"
LIBRARY = "v15hil-recorder"
SCHEMA = json.dumps({"type": "object"}).encode()


class RecordingWriter:
    """Append-only MCAP writer with periodic flushing (thread-safe).

    :param path: the file (its folder is created; an existing file is refused
        unless ``overwrite``).
    :param metadata: written as the ``run`` metadata record.
    """

    def __init__(self, path, metadata: dict | None = None, flush_s: float = 0.05,
                 overwrite: bool = False) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise UserError(f"{self.path}: a recording of that name exists (choose another "
                            "--record PATH; nothing recorded is overwritten)")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise UserError(f"{self.path}: cannot create the recording ({exc.strerror})") from None
        self._writer = Writer(self._file, use_chunking=False, compression=CompressionType.NONE)
        self._lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.messages = 0
        self.closed = False
        self._writer.start(profile=PROFILE, library=LIBRARY)
        if metadata is not None:
            self.metadata("run", metadata)
        self._file.flush()
        self._stop = threading.Event()
        self.flush_s = float(flush_s)
        self._flusher = threading.Thread(target=self._flush_loop, name="recording-flush",
                                         daemon=True)
        self._flusher.start()

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            kind = topic.split("/", 1)[-1]
            sid = self._schemas.get(kind)
            if sid is None:
                sid = self._schemas[kind] = self._writer.register_schema(
                    name=f"v15hil/{kind}", encoding="jsonschema", data=SCHEMA)
            cid = self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=sid)
        return cid

    def write(self, topic: str, t_ms: float, seq: int, data: bytes) -> None:
        """One message: the JSON bytes as received (no re-encoding)."""
        ns = int(round(float(t_ms) * 1e6))
        with self._lock:
            if self.closed:
                return
            self._writer.add_message(self._channel(topic), log_time=ns, publish_time=ns,
                                     data=bytes(data), sequence=int(seq) & 0xFFFFFFFF)
            self.messages += 1

    def metadata(self, name: str, values: dict) -> None:
        """A metadata record holding ``values`` as JSON (MCAP metadata are
        string maps: one key ``json``)."""
        from controller.runtime.zenoh_layout import plain

        with self._lock:
            if not self.closed:
                self._writer.add_metadata(name, {"json": json.dumps(plain(values), sort_keys=True)})

    def flush(self) -> None:
        with self._lock:
            if not self.closed:
                self._file.flush()

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_s):
            try:
                self.flush()
            except (OSError, ValueError):
                return

    def close(self, summary: dict | None = None) -> None:
        """Write the summary metadata, MCAP's summary section and footer, close."""
        if summary is not None:
            self.metadata("summary", summary)
        self._stop.set()
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        self._flusher.join(timeout=1.0)
