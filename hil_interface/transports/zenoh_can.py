"""A python-can interface carried over Eclipse Zenoh, registered through the
``can.interface`` entry point, so that::

    bus = can.Bus(interface="zenoh", channel="v15/can0",
                  listen=["tcp/127.0.0.1:7447"])          # one process
    bus = can.Bus(interface="zenoh", channel="v15/can0",
                  connect=["tcp/127.0.0.1:7447"])         # another process

joins two processes on one CAN bus. Every bus opens its own Zenoh session in
peer mode on loopback endpoints only, multicast and gossip scouting off
(:mod:`hil_interface.zenoh_config`). A frame is published on ``<channel>/frames``
and received by every other bus on the channel, not by its sender (unless
``receive_own_messages``), like python-can's virtual bus. Frames are sent
express (unbatched), reliable, with blocking congestion control and real-time
priority. :meth:`ZenohCanBus.send_many` (an extension of python-can's API)
carries several frames in one sample: the register transport sends a whole
pipelined exchange that way. The payload layout is in docs/can_protocol.md.

The register protocol's hot path skips python-can's Message objects (the
same payloads, the same order): :meth:`ZenohCanBus.send_frames` sends
extended data frames given as ``(arbitration id, data)``,
:meth:`ZenohCanBus.recv_frames` returns the frames of the next sample as
records ``(timestamp, arbitration id, flags, dlc, data)``, and
:meth:`ZenohCanBus.set_receiver` hands every received sample's records to a
function in the receiving Zenoh thread instead of queueing them (a server
that answers at once, without a thread hand-over).

Every bus sees every frame of the channel when the buses reach each other:
the buses a bus is connected to directly (Zenoh peers do not route for each
other), or all of them through a *hub*: a bus opened with ``relay=True``
forwards every frame it receives from one peer to its other peers, so that
the buses connected to it in a star - a client, the emulator, a logger -
each see the frames of all the others. A Zenoh router
(``V15_ZENOH_ROUTER``) gives the same. A bus of a run has the run's
credentials (``credentials``, or ``V15_ZENOH_CREDENTIALS``): a bus without
them is not admitted.

Configuration errors (a bad channel or endpoint, a session that cannot be
opened, no peer within ``wait_for_peer_s``) raise
:class:`ZenohCanConfigError`, a ``can.CanInitializationError`` (and the
project's UserError). A bus given ``connect`` endpoints that has no peer
after a second says so in the log (it keeps retrying). Endpoints: a list,
or one string with several separated by commas (python-can's
``--bus-kwargs connect=tcp/127.0.0.1:7447,tcp/127.0.0.1:7448``);
``tcp/localhost:PORT`` is taken as ``tcp/127.0.0.1:PORT``. Received
``can.Message`` objects are stamped with the receiver's clock
(``time.time()`` when the sample arrived, python-can's convention); the
records of :meth:`ZenohCanBus.recv_frames` keep the sender's stamp of the
payload.

Zenoh does not survive fork(): open the bus in the process that uses it
(start children with the multiprocessing "spawn" method).
"""

from __future__ import annotations

import collections
import logging
import os
import queue
import struct
import threading
import time
from typing import Any, Optional

import can
import zenoh
from can.bus import BusABC, CanProtocol

from hil_interface.zenoh_config import check_endpoint, loopback_config, router_from_env
from v15base.errors import UserError

__all__ = ["ZenohCanBus", "ZenohCanConfigError", "decode_frame", "decode_records", "encode_frame"]

log = logging.getLogger("v15.can")  # v15base.log names the loggers


class ZenohCanConfigError(can.CanInitializationError, UserError, ValueError):
    """A zenoh CAN bus that cannot be opened as configured."""


def _endpoints(value, what: str) -> list[str]:
    """Endpoints as a list (one string may hold several, comma-separated),
    each checked (loopback; localhost allowed)."""
    if value is None:
        return []
    items = value.split(",") if isinstance(value, str) else list(value)
    out = []
    for e in items:
        if isinstance(e, str) and not e.strip():
            continue
        try:
            out.append(check_endpoint(e))
        except UserError as exc:
            raise ZenohCanConfigError(f"zenoh CAN bus {what}: {exc}") from None
    return out

# sender id (8 bytes), timestamp (float64), arbitration id, flags, dlc, data length
_HEAD = struct.Struct(">8sdIBBB")
MAGIC_VERSION = 1
F_EXTENDED, F_REMOTE, F_ERROR, F_FD, F_BRS, F_ESI = 1, 2, 4, 8, 16, 32


def frame_flags(msg: can.Message) -> int:
    """The flags byte of a message's record (F_EXTENDED, F_REMOTE, ...)."""
    return ((F_EXTENDED if msg.is_extended_id else 0) | (F_REMOTE if msg.is_remote_frame else 0)
            | (F_ERROR if msg.is_error_frame else 0) | (F_FD if msg.is_fd else 0)
            | (F_BRS if msg.bitrate_switch else 0) | (F_ESI if msg.error_state_indicator else 0))


def _record(sender: bytes, msg: can.Message) -> bytes:
    flags = frame_flags(msg)
    data = bytes(msg.data or b"")
    return _HEAD.pack(sender, msg.timestamp or time.time(), msg.arbitration_id, flags, msg.dlc,
                      len(data)) + data


def encode_frame(sender: bytes, *msgs: can.Message) -> bytes:
    """One Zenoh payload carrying one or more frames, in order."""
    return bytes([MAGIC_VERSION]) + b"".join(_record(sender, m) for m in msgs)


def _extended_records(sender: bytes, frames, ts: float) -> bytes:
    """The payload of extended data frames given as (arbitration id, data)."""
    pack = _HEAD.pack
    parts = [_VERSION_BYTE]
    for arb, data in frames:
        n = len(data)
        parts.append(pack(sender, ts, arb, F_EXTENDED, n, n))
        parts.append(data)
    return b"".join(parts)


_VERSION_BYTE = bytes([MAGIC_VERSION])


def decode_records(payload: bytes) -> tuple[bytes, list[tuple]] | None:
    """(sender, records) of a payload - a record is ``(timestamp, arbitration
    id, flags, dlc, data)`` - or None if it is not ours or is truncated."""
    if len(payload) < 1 + _HEAD.size or payload[0] != MAGIC_VERSION:
        return None
    records = []
    pos, end, sender = 1, len(payload), None
    size, unpack = _HEAD.size, _HEAD.unpack_from
    while pos < end:
        if end - pos < size:
            return None
        sender, ts, arb, flags, dlc, n = unpack(payload, pos)
        pos += size
        data = payload[pos:pos + n]
        if len(data) != n:
            return None
        pos += n
        records.append((ts, arb, flags, dlc, data))
    return sender, records


def _message(record: tuple, channel: str, received: float | None = None) -> can.Message:
    ts, arb, flags, dlc, data = record
    if received is not None:
        ts = received
    if flags == F_EXTENDED:  # the common case: fewer keyword arguments
        return can.Message(timestamp=ts, arbitration_id=arb, dlc=dlc, data=data,
                           channel=channel, check=False)
    return can.Message(
        timestamp=ts, arbitration_id=arb, is_extended_id=bool(flags & F_EXTENDED),
        is_remote_frame=bool(flags & F_REMOTE), is_error_frame=bool(flags & F_ERROR),
        is_fd=bool(flags & F_FD), bitrate_switch=bool(flags & F_BRS),
        error_state_indicator=bool(flags & F_ESI), dlc=dlc, data=data, channel=channel,
        is_rx=True, check=False)


def decode_frame(payload: bytes, channel: str) -> tuple[bytes, list[can.Message]] | None:
    """(sender, messages) of a payload, or None if it is not ours or is truncated."""
    decoded = decode_records(payload)
    if decoded is None:
        return None
    sender, records = decoded
    return sender, [_message(r, channel) for r in records]


class ZenohCanBus(BusABC):
    """A CAN bus whose frames travel as Zenoh samples.

    ``ZenohCanBus.live()`` counts the buses of this process not yet shut down
    (tests use it to find leaked sessions).

    :param channel: the Zenoh key prefix naming the bus (no wildcards).
    :param listen: loopback endpoints this bus listens on (tcp/127.0.0.1:PORT).
    :param connect: loopback endpoints of other buses to connect to.
    :param receive_own_messages: also receive the frames this bus sends.
    :param wait_for_peer_s: block up to this long until a peer is connected
        (none by then: :class:`ZenohCanConfigError`).
    :param relay: be the channel's hub: forward the frames received from one
        peer to the others (see the module text).
    :param connect_wait_ms: how long opening the bus waits for the peers of
        ``connect`` not up yet (default Zenoh's 500 ms; 0 for a bus whose
        user retries until the other side answers).
    :param credentials: the run's credentials file (default: the one
        ``V15_ZENOH_CREDENTIALS`` names): the bus joins with them and
        admits only peers that have them (docs/zenoh_layout.md, Trust boundary).
    """

    def __init__(self, channel: Any = "v15/can0", can_filters=None, listen=(), connect=(),
                 receive_own_messages: bool = False, wait_for_peer_s: float = 0.0,
                 relay: bool = False, connect_wait_ms: int | None = None,
                 credentials: str | None = None, **kwargs: object) -> None:
        channel = str(channel)
        if not channel or any(c in channel for c in "*$?#") or channel.startswith("/") \
                or channel.endswith("/"):
            raise ZenohCanConfigError(f"zenoh CAN channel {channel!r}: must be a plain key "
                                      "expression like 'v15/can0'")
        listen = _endpoints(listen, channel)
        connect = _endpoints(connect, channel)
        if isinstance(relay, str):                 # python-can's --bus-kwargs relay=true
            relay = relay.strip().lower() in ("1", "true", "yes", "on")
        try:
            wait_for_peer_s = float(wait_for_peer_s)
        except (TypeError, ValueError):
            raise ZenohCanConfigError(f"zenoh CAN bus {channel}: wait_for_peer_s = "
                                      f"{wait_for_peer_s!r} is not a number") from None
        self.relay = bool(relay)
        self.channel = channel
        self.channel_info = f"zenoh CAN bus {channel}"
        self.receive_own_messages = bool(receive_own_messages)
        self._sender = os.urandom(8)
        # one queue item per sample (a list of frame records), so that a
        # reader that drains the bus sees a whole batch at once
        self._rx: queue.SimpleQueue[list[tuple]] = queue.SimpleQueue()
        self._batch: collections.deque[tuple] = collections.deque()
        # the frames of a sample not yet taken by recv(); two threads may receive
        # on one bus (a real-time hardware's clock drains it before a late jump
        # while its server thread polls), so taking from it is one locked step
        self._batch_lock = threading.Lock()
        self._receiver = None
        self._can_protocol = CanProtocol.CAN_20
        try:
            self._session = zenoh.open(loopback_config(listen, connect, connect_wait_ms,
                                                       credentials or None))
        except UserError as exc:      # bad credentials: the one line naming the file
            raise ZenohCanConfigError(f"zenoh CAN bus {channel}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - e.g. the listen port is taken
            raise ZenohCanConfigError(f"zenoh CAN bus {channel}: cannot open its session on "
                                      f"{', '.join(listen + connect) or 'no endpoint'} "
                                      f"({exc})") from None
        key = f"{channel}/frames"
        try:
            self._pub = self._session.declare_publisher(
                key, express=True, congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME, reliability=zenoh.Reliability.RELIABLE)
            self._relay_pub = None
            if self.relay:
                self._relay_pub = self._session.declare_publisher(
                    key, express=True, congestion_control=zenoh.CongestionControl.BLOCK,
                    priority=zenoh.Priority.REAL_TIME, reliability=zenoh.Reliability.RELIABLE,
                    allowed_destination=zenoh.Locality.REMOTE)
            self._sub = self._session.declare_subscriber(key, self._on_sample)
        except Exception:
            self._session.close()
            raise
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        with ZenohCanBus._live_lock:
            ZenohCanBus._live += 1
        self._peer_check = None
        if wait_for_peer_s > 0:
            if not self.wait_for_peers(1, wait_for_peer_s):
                self.shutdown()
                raise ZenohCanConfigError(
                    f"zenoh CAN bus {channel}: no peer within {wait_for_peer_s:g} s on "
                    f"{', '.join(connect + listen) or 'no endpoint'} (is the other side running?)")
        elif connect and router_from_env() is None:
            # a bus that opened without waiting (its user retries) is told later
            after = 1.0 if connect_wait_ms is None else 5.0
            self._peer_check = threading.Timer(after, self._check_peer, args=(connect, after))
            self._peer_check.daemon = True
            self._peer_check.start()

    def _check_peer(self, connect, after: float = 1.0) -> None:
        if not self._is_shutdown and self.peers() == 0:
            log.warning("zenoh CAN bus %s: no peer reachable at %s after %g s (still trying)",
                        self.channel, ", ".join(connect), after)

    _live = 0
    _live_lock = threading.Lock()

    @classmethod
    def live(cls) -> int:
        return cls._live

    def _on_sample(self, sample) -> None:
        received = time.time()
        payload = sample.payload.to_bytes()
        decoded = decode_records(payload)
        if decoded is None:
            return
        sender, records = decoded
        if sender == self._sender and not self.receive_own_messages:
            return
        if self._relay_pub is not None and sender != self._sender:
            self._relay_pub.put(payload)      # the hub: to the other peers (the sender drops it)
        receiver = self._receiver
        if receiver is not None:
            receiver(records)
        else:
            self._rx.put((received, records))

    def set_receiver(self, fn) -> None:
        """``fn(records)`` for every sample received from now on, called in
        the Zenoh thread that received it (keep it short; it may send); the
        frames then bypass ``recv``. None goes back to queueing."""
        self._receiver = fn

    def peers(self) -> int:
        """The number of Zenoh peers this bus's session is connected to."""
        return len(list(self._session.info.peers_zid()))

    def wait_for_peers(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while self.peers() < count:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.001)
        return True

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        if self._is_shutdown:
            raise can.CanOperationError("zenoh CAN bus is shut down")
        self._pub.put(encode_frame(self._sender, msg))

    def send_many(self, msgs) -> None:
        """Send several frames in one Zenoh sample (one network message); they
        arrive in order, as if sent one by one."""
        if self._is_shutdown:
            raise can.CanOperationError("zenoh CAN bus is shut down")
        msgs = list(msgs)
        if msgs:
            self._pub.put(encode_frame(self._sender, *msgs))

    def send_frames(self, frames) -> None:
        """Send extended data frames given as ``(arbitration id, data)`` in one
        sample (what :meth:`send_many` sends for the same frames)."""
        if self._is_shutdown:
            raise can.CanOperationError("zenoh CAN bus is shut down")
        if frames:
            self._pub.put(_extended_records(self._sender, frames, time.time()))

    def recv_frames(self, timeout: Optional[float] = None) -> list[tuple] | None:
        """The records ``(timestamp, arbitration id, flags, dlc, data)`` of the
        next sample (frames left over by ``recv`` first), or None after
        ``timeout`` seconds (None: wait for ever). No filtering."""
        with self._batch_lock:
            if self._batch:
                out = [r for _, r in self._batch]
                self._batch.clear()
                return out
        try:
            if timeout is None:
                return self._rx.get()[1]
            if timeout <= 0:
                return self._rx.get_nowait()[1]
            return self._rx.get(timeout=timeout)[1]
        except queue.Empty:
            return None

    def _recv_internal(self, timeout: Optional[float]) -> tuple[Optional[can.Message], bool]:
        with self._batch_lock:          # the check and the take in one step
            if self._batch:
                received, record = self._batch.popleft()
                return _message(record, self.channel, received), False
        try:
            if timeout is None:
                item = self._rx.get()
            elif timeout <= 0:
                item = self._rx.get_nowait()
            else:
                item = self._rx.get(timeout=timeout)
        except queue.Empty:
            return None, False
        received, records = item
        if not records:
            return None, False
        with self._batch_lock:
            self._batch.extend((received, r) for r in records[1:])
        return _message(records[0], self.channel, received), False

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        self._receiver = None
        if getattr(self, "_peer_check", None) is not None:
            self._peer_check.cancel()
        super().shutdown()
        with ZenohCanBus._live_lock:
            ZenohCanBus._live -= 1
        for entity in (self._sub, self._pub, self._relay_pub):
            if entity is None:
                continue
            try:
                entity.undeclare()
            except Exception as exc:  # noqa: BLE001 - the session is going away anyway
                log.debug("zenoh CAN bus %s: %s not undeclared (%s: %s)", self.channel,
                          type(entity).__name__, type(exc).__name__, exc)
        self._session.close()
