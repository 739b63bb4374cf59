"""Records a run from Zenoh into a :class:`RecordingWriter`: setpoints,
controller state (joint angles, servo commands, faults), plant truth (joint
state, motor currents, energy, servo power), CPU_0 device data (measured
currents and speeds), and every process's events.

Real time: messages are written as they arrive. Lockstep: they are written in
tick order, so that two runs of the same settings give the same file. Each
tick announces how many messages every stream had published when the
previous tick ended; once all of those have arrived, they are written sorted
by (time stamp, topic, seq) - arrival order across processes plays no part.
A stream of a process that died is not waited for.
"""

from __future__ import annotations

import json
import threading
from typing import Callable

import msgspec

from runtime.messages import Finished, MessageRefused, Tick, parse
from runtime.zenoh_layout import Layout, undeclare
from station.recording.mcap_writer import RecordingWriter
from v15base import log

__all__ = ["RunRecorder"]

_log = log.logger("station.recorder")


_decode_json = msgspec.json.Decoder().decode


def _loads(data: bytes):
    """``json.loads(data)``, the same objects in a quarter of the time; what
    msgspec refuses (``NaN``, say) goes to json.loads as before."""
    try:
        return _decode_json(data)
    except msgspec.DecodeError:
        return json.loads(data)


class _Msg:
    __slots__ = ("key", "t_ms", "seq", "data", "decoded")

    def __init__(self, key: str, t_ms: float, seq: int, data: bytes, decoded: dict) -> None:
        self.key, self.t_ms, self.seq, self.data = key, t_ms, seq, data
        self.decoded = decoded      # json.loads(data): the writer does not parse it again


class RunRecorder:
    """Subscribes to the recorded keys of a run on ``session``.

    :param on_message: ``on_message(key, message_dict)`` for every message
        received (the supervisor's progress and summary).
    """

    def __init__(self, session, layout: Layout, writer: RecordingWriter, lockstep: bool,
                 on_message: Callable[[str, dict], None] | None = None) -> None:
        self.layout = layout
        self.writer = writer
        self.lockstep = lockstep
        self.on_message = on_message
        self.display_errors = 0       # on_message calls that raised (the first is logged)
        self._lock = threading.Lock()
        self._pending: list[_Msg] = []
        self._marks: list[dict] = []
        self.received: dict[str, int] = {}
        self.dead: set[str] = set()
        self.finished = threading.Event()
        self.final_counts: dict | None = None
        # lockstep: the relayed streams come with the clock's marks, the others
        # (events) on their keys
        keys = [k for k in layout.recorded() if not (lockstep and layout.relayed(k))]
        self._subs = [session.declare_subscriber(k, self._on_sample) for k in keys]
        if lockstep:
            self._subs.append(session.declare_subscriber(layout.tick, self._on_tick))
            self._subs.append(session.declare_subscriber(layout.finished, self._on_finished))

    # ---- arrival ----

    def _on_sample(self, sample) -> None:
        with self._lock:
            self._take(str(sample.key_expr), sample.payload.to_bytes())

    def _take(self, key: str, data: bytes, release: bool = True) -> None:
        """One message (``_lock`` held)."""
        try:
            msg = _loads(data)
        except ValueError as exc:
            _log.warning("%s: a message that is not JSON, not recorded (%s)", key, exc)
            return
        if not isinstance(msg, dict):
            return
        seq = msg.get("seq", 0)
        m = _Msg(key, float(msg.get("t_ms", 0)), int(seq) if isinstance(seq, int) else 0, data,
                 msg)
        if self.on_message is not None:
            try:
                self.on_message(key, msg)
            except Exception:  # noqa: BLE001 - progress display must not stop recording
                self.display_errors += 1
                if self.display_errors == 1:
                    _log.warning("the run's display failed on %s (recording goes on)", key,
                                 exc_info=True)
        if m.seq > self.received.get(key, 0):
            self.received[key] = m.seq
        if not self.lockstep:
            self.writer.write(key, m.t_ms, m.seq, data, msg)
            return
        self._pending.append(m)
        if release:
            self._release()

    def _on_tick(self, sample) -> None:
        try:
            mark = parse(sample.payload, Tick)
        except MessageRefused as exc:
            _log.warning("a malformed tick mark ignored (%s)", exc)
            return
        with self._lock:
            for key, raw in mark.messages:      # the relayed messages since the last mark
                self._take(key, bytes(raw), release=False)
            self._marks.append(mark.seq)
            self._release()

    def _on_finished(self, sample) -> None:
        try:
            fin = parse(sample.payload, Finished)
            seq, messages = fin.seq, fin.messages
        except MessageRefused as exc:
            _log.warning("a malformed finish mark: its counts ignored (%s)", exc)
            seq, messages = {}, []
        try:
            with self._lock:
                for key, raw in messages:
                    self._take(key, bytes(raw), release=False)
                self.final_counts = seq
                self._marks.append(seq)
                self._release()
        finally:
            self.finished.set()

    def forget(self, process: str) -> None:
        """``process`` died: its announced messages are not waited for."""
        with self._lock:
            self.dead.add(process)
            self._release()

    # ---- ordered release (lockstep) ----

    def _complete(self, mark: dict) -> bool:
        owner = self.layout.owner
        return all(self.received.get(k, 0) >= v or owner(k) in self.dead for k, v in mark.items())

    def _release(self) -> None:
        while self._marks and self._complete(self._marks[0]):
            mark = self._marks.pop(0)
            batch, keep = [], []
            for m in self._pending:
                (batch if m.seq <= mark.get(m.key, 0) else keep).append(m)
            self._pending = keep
            self._write_sorted(batch)

    def _write_sorted(self, batch: list[_Msg]) -> None:
        batch.sort(key=lambda m: (m.t_ms, m.key, m.seq))
        for m in batch:
            self.writer.write(m.key, m.t_ms, m.seq, m.data, m.decoded)

    def caught_up(self) -> bool:
        """All announced messages written (lockstep), or nothing pending."""
        with self._lock:
            return not self._marks

    def drain(self) -> None:
        """Write everything still pending, sorted (the end of the run)."""
        with self._lock:
            self._marks.clear()
            batch, self._pending = self._pending, []
            self._write_sorted(batch)

    def close(self) -> None:
        for s in self._subs:
            undeclare(s)
        self._subs.clear()
        self.drain()
