"""The client side of the register protocol over any python-can bus.

All frames of an exchange are sent first (in one network message where the
bus offers ``send_many``, as the Zenoh bus does), then the responses are collected and
matched by tag (and address) until all have come or the timeout passes; a
transaction without a response gets a bus error that ``timed_out``, and a late
response is discarded and counted (``stale``).

On a bus offering ``send_frames`` / ``recv_frames`` (the Zenoh bus) the
frames travel as ``(arbitration id, data)`` pairs instead of python-can
Message objects: the same frames, less work per exchange.

Lockstep use (one thread, deterministic): give a ``pump`` - typically the
server's ``serve_pending`` - that the transport calls after sending; the
responses that the pump produced are collected, and a transaction still
unanswered after a pump that produced nothing has timed out (in lockstep no
response can come later within the same cycle of virtual time).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

import can

from hil_interface import protocol as P
from hil_interface.registers import (WRITTEN, BusError, BusErrorCode, RegisterOp, RegisterRead,
                                     RegisterResult)
from hil_interface.transports.zenoh_can import F_ERROR, F_EXTENDED

__all__ = ["CanTransport", "CanTransportStats"]


@dataclass
class CanTransportStats:
    frames_sent: int = 0
    responses: int = 0
    timeouts: int = 0
    stale: int = 0       # responses to no pending transaction (late, or duplicated)
    malformed: int = 0   # responses this transport could not decode
    exchanges: int = 0   # exchanges made (each one round trip)
    exchange_s: float = 0.0   # wall seconds spent in them, sending to the last response

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class CanTransport:
    """Register transactions as CAN frames on ``bus`` to emulator ``node``.

    :param bus: a python-can bus (the caller owns it unless ``own_bus``).
    :param timeout_s: how long an exchange waits for its responses.
    :param pump: called to let a lockstep server answer (see module doc).
    """

    def __init__(self, bus: can.BusABC, node: int = 1, timeout_s: float = 0.05,
                 pump: Callable[[], object] | None = None, own_bus: bool = False) -> None:
        self.bus = bus
        self.node = node
        self.timeout_s = float(timeout_s)
        self.pump = pump
        self.own_bus = own_bus
        self.stats = CanTransportStats()
        self._tag = 0
        self._response_hi = P.response_id(node, 0) >> 16
        self._request_base = P.request_id(node, 0)
        self._data: dict[RegisterRead, bytes] = {}  # read op -> request data bytes (tag-free)
        raw = pump is None and hasattr(bus, "send_frames") and hasattr(bus, "recv_frames")
        self._raw = raw

    def _request_data(self, op: RegisterOp) -> bytes:
        """The request's data bytes (they do not depend on the tag); a read's
        are kept, as the same reads come every cycle (a write's value changes)."""
        if op.__class__ is not RegisterRead:
            width = op.width
            return P.encode_request(self.node, 0, P.OP_WRITE, op.addr, width,
                                    op.value & ((1 << width) - 1))[1]
        data = self._data.get(op)
        if data is None:
            data = P.encode_request(self.node, 0, P.OP_READ, op.addr, op.width)[1]
            if len(self._data) >= 4096:
                self._data.clear()
            self._data[op] = data
        return data

    def exchange(self, ops: Sequence[RegisterOp]) -> list[RegisterResult]:
        t0 = time.perf_counter()
        try:
            return self._exchange(ops)
        finally:
            st = self.stats
            st.exchanges += 1
            st.exchange_s += time.perf_counter() - t0

    def _exchange(self, ops: Sequence[RegisterOp]) -> list[RegisterResult]:
        results: list = [None] * len(ops)
        pending: dict[int, tuple[int, int]] = {}     # tag -> (index, address)
        frames = []
        tag = self._tag
        base = self._request_base
        data_of = self._request_data
        for i, op in enumerate(ops):
            pending[tag] = (i, op.addr)
            frames.append((base | tag, data_of(op)))
            tag = (tag + 1) & P.TAG_MAX
        self._tag = tag
        self.stats.frames_sent += len(ops)
        if self._raw:         # (arbitration id, data) pairs, no python-can objects
            self.bus.send_frames(frames)
            self._wait(self.bus.recv_frames, self._accept_records, pending, results)
        else:
            P.send_messages(self.bus, [can.Message(arbitration_id=arb, is_extended_id=True,
                                                   data=data, check=False)
                                       for arb, data in frames])
            self._collect(pending, results)
        return self._timed_out(pending, results)

    def _accept_records(self, records, pending: dict, results: list) -> None:
        for r in records:        # (timestamp, arbitration id, flags, dlc, data)
            self._accept_response(r[1], r[2] & (F_EXTENDED | F_ERROR) == F_EXTENDED, r[4],
                                  pending, results)

    def _wait(self, receive, accept, pending: dict, results: list) -> None:
        """Receive (``receive(timeout)``, None when nothing came) and
        ``accept`` until nothing is pending or the timeout has passed."""
        deadline = time.monotonic() + self.timeout_s
        while pending:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            got = receive(remaining)
            if got is None:
                return
            accept(got, pending, results)

    def _timed_out(self, pending: dict, results: list) -> list:
        """The accesses still pending time out."""
        for i, addr in pending.values():
            results[i] = RegisterResult(error=BusError.no_response(addr))
            self.stats.timeouts += 1
        return results

    def _collect(self, pending: dict, results: list) -> None:
        recv = self.bus.recv
        if self.pump is not None:
            while pending:
                self.pump()
                got = False
                while True:
                    msg = recv(0.0)
                    if msg is None:
                        break
                    got |= self._accept(msg, pending, results)
                if not got:
                    return
            return
        self._wait(recv, self._accept, pending, results)

    def _accept(self, msg: can.Message, pending: dict, results: list) -> bool:
        return self._accept_response(msg.arbitration_id,
                                     msg.is_extended_id and not msg.is_error_frame, msg.data,
                                     pending, results)

    def _accept_response(self, arb: int, extended: bool, data, pending: dict,
                         results: list) -> bool:
        """One received frame; True if it answered a pending access."""
        if arb >> 16 != self._response_hi or not extended:
            return False  # not a response from our node
        tag = arb & P.TAG_MAX
        entry = pending.get(tag)
        if entry is None:
            self.stats.stale += 1
            return False
        i, addr = entry
        try:
            head, r_addr, value, error = P.unpack_frame(data)
            status = head >> 4
            if status not in (P.STATUS_READ_OK, P.STATUS_WRITE_OK, P.STATUS_ERROR):
                raise P.MalformedFrame(f"unknown response status {status:#x}")
        except P.MalformedFrame as exc:
            self.stats.malformed += 1
            del pending[tag]
            results[i] = RegisterResult(error=BusError(addr, f"malformed response ({exc})",
                                                       BusErrorCode.MALFORMED))
            return True
        if r_addr != addr:
            self.stats.stale += 1  # an old transaction's response reusing this tag
            return False
        del pending[tag]
        self.stats.responses += 1
        if status == P.STATUS_READ_OK:
            results[i] = RegisterResult(value)
        elif status == P.STATUS_ERROR:
            results[i] = RegisterResult(error=BusError.from_code(addr, error))
        else:
            results[i] = WRITTEN
        return True

    def close(self) -> None:
        if self.own_bus:
            self.bus.shutdown()
