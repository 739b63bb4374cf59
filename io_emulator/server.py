"""Serves a :class:`~io_emulator.hardware.HardwareEmulator` on a python-can bus
with the register protocol of :mod:`hil_interface.protocol`.

Two ways to run it:

- lockstep (no threads, deterministic): the loop that owns the emulator calls
  :meth:`CanRegisterServer.serve_pending` (all queued request frames, then the
  delayed responses now due) - e.g. as the ``pump`` of a
  :class:`~hil_interface.transports.can_bus.CanTransport`;
- thread mode (a real-time process): :meth:`CanRegisterServer.start` serves
  frames in a background thread, each transaction under the emulator's lock.

CAN faults act here: ``can_drop`` loses request frames (they are neither
executed nor answered), ``can_delay`` holds responses back for ``delay_ms`` of
the emulator's virtual time.

Run a server process: ``python -m io_emulator.server --listen tcp/127.0.0.1:7447``
(see :func:`main`).
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import threading
import time
from dataclasses import dataclass, field

import can

from hil_interface import protocol as P
from hil_interface.registers import BusError, BusErrorCode
from hil_interface.transports.zenoh_can import (
    F_ERROR,
    F_EXTENDED,
    F_REMOTE,
    ZenohCanBus,
    frame_flags,
)
from io_emulator.hardware import HardwareEmulator
from v15base import log

__all__ = ["CanRegisterServer", "ServerStats", "main", "serve"]

_log = log.logger("hardware.can")

STOP_JOIN_S = 1.0       # how long a stop waits for the serving thread


@dataclass
class ServerStats:
    requests: int = 0      # request frames for this node
    responses: int = 0     # response frames sent
    bus_errors: int = 0    # refused accesses
    malformed: int = 0     # malformed request frames (answered with an error)
    dropped: int = 0       # requests lost to a can_drop fault
    delayed: int = 0       # responses held by a can_delay fault
    ignored: int = 0       # frames not for us (other protocol, node, or a response)
    device_errors: int = 0  # requests whose register raised an unexpected exception
    server_errors: int = 0  # serving loop errors survived (logged)
    image_accesses: int = 0  # accesses through the process image (lockstep)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(order=True)
class _Held:
    due_ms: int
    seq: int
    msg: tuple = field(compare=False)     # (arbitration id, data)


class CanRegisterServer:
    """The emulator's side of the register protocol on one bus.

    :param emulator: the HardwareEmulator served.
    :param bus: any python-can bus (virtual, zenoh, ...); the caller owns it.
    :param node: this emulator's node number (0-127).
    """

    def __init__(self, emulator, bus: can.BusABC, node: int = 1) -> None:
        if not 0 <= node <= P.NODE_MAX:
            raise ValueError(f"node {node} outside 0..{P.NODE_MAX}")
        self.emulator = emulator
        self.bus = bus
        self.node = node
        self._request_hi = P.request_id(node, 0) >> 16
        self._response_base = P.response_id(node, 0)
        self.stats = ServerStats()
        self._held: list[_Held] = []
        self._holding = threading.Event()    # set while responses are held (direct mode wakes)
        self._seq = 0
        self._drop_counts: dict[int, int] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._serving = threading.RLock()    # one batch at a time (direct mode: several threads)
        self.failure: str | None = None       # why the server thread died, if it did
        self.direct = False

    # ---- one frame ----

    def handle(self, msg: can.Message) -> bool:
        """Serve one received frame; True if it was a request for this node."""
        out: list[tuple[int, bytes]] = []
        with self._serving:
            served = self._serve(msg, out)
            self._send_all(out)
        return served

    def _serve(self, msg: can.Message, out: list) -> bool:
        return self._serve_record(msg.arbitration_id, frame_flags(msg), msg.data, out)

    def _serve_record(self, arb: int, flags: int, data, out: list) -> bool:
        """Execute one frame (arbitration id, flags of the Zenoh payload: 1
        extended, 2 remote, 4 error frame; data); its response (unless
        dropped or held) goes to ``out`` as (arbitration id, data)."""
        # one compare: our protocol, a request (bit 23 clear), this node
        if arb >> 16 != self._request_hi or flags & (F_EXTENDED | F_ERROR) != F_EXTENDED:
            self.stats.ignored += 1
            return False
        tag = arb & P.TAG_MAX
        stats = self.stats
        stats.requests += 1
        emu = self.emulator
        faulty = bool(emu.faults.active)
        with emu.lock:
            if faulty and self._dropped():
                stats.dropped += 1
                return True
            try:
                if flags & F_REMOTE:
                    raise P.MalformedFrame("remote frame")
                op, addr, width, value = P.parse_request(data)
            except P.MalformedFrame as exc:
                stats.malformed += 1
                head, addr, value, error = ((P.STATUS_ERROR << 4) | (exc.width_code & 0x0F),
                                            exc.addr, 0, int(BusErrorCode.MALFORMED))
            else:
                got, error = self._access(op, addr, width, value)
                if error:
                    head, value = 0xF0 | (width >> 3), 0    # STATUS_ERROR, width code
                elif op == P.OP_READ:
                    head, value = 0x10 | (width >> 3), got  # STATUS_READ_OK
                else:
                    head = 0x20 | (width >> 3)              # STATUS_WRITE_OK, value echoed
            delay = (max((s.params["delay_ms"] for s in emu.faults.of("can_delay")), default=0)
                     if faulty else 0)
            now = emu.time_ms
        reply = (self._response_base | tag, P.pack_frame(head, addr, value, error))
        if delay > 0:
            stats.delayed += 1
            self._seq += 1
            heapq.heappush(self._held, _Held(now + delay, self._seq, reply))
            self._holding.set()
        else:
            out.append(reply)
        return True

    def _access(self, op: int, addr: int, width: int, value: int) -> tuple[int | None, int]:
        """One access with the protocol's semantics (the emulator's lock held):
        (the value read or None, the error code or 0). Both paths - CAN frames
        and the process image - serve through here."""
        emu = self.emulator
        try:
            if op == P.OP_READ:
                value = emu.map.read(addr, width)
                if not 0 <= value < 1 << width:     # a register's own fault, never a frame's
                    raise ValueError(f"read {value!r} does not fit {width} bits")
                return value, 0
            emu.map.write(addr, width, value)
            return None, 0
        except BusError as exc:
            self.stats.bus_errors += 1
            return None, int(exc.code)
        except Exception:       # one register's fault must not end the server
            self.stats.device_errors += 1
            _log.exception("node %d: %s of %#010x/%d failed", self.node,
                           "read" if op == P.OP_READ else "write", addr, width)
            return None, int(BusErrorCode.DEVICE)

    # ---- the process image (lockstep; hil_interface.process_image) ----

    def image_blocked(self) -> bool:
        """No image while CAN faults act: a ``can_drop`` or ``can_delay`` fault
        active, or delayed responses still held - every access then goes
        through the frames, where the faults are."""
        faults = self.emulator.faults
        return bool(self._held or faults.of("can_drop") or faults.of("can_delay"))

    def run_image(self, ops) -> list | None:
        """Run a declared transaction at the emulator's time, op by op with
        the protocol's semantics; its results in wire form (None: no image
        now, :meth:`image_blocked`)."""
        out: list = []
        with self._serving, self.emulator.lock:
            if self.image_blocked():
                return None
            stats = self.stats
            for op in ops:
                stats.image_accesses += 1
                if len(op) == 2:
                    value, error = self._access(P.OP_READ, op[0], op[1], 0)
                else:
                    value, error = self._access(P.OP_WRITE, op[0], op[1], op[2])
                out.append(-error if error else value)
        return out

    def apply_writes(self, writes) -> list[str]:
        """The writes a task batched with its done (wire form), in order; the
        refusals, which a confirmed output never gives (logged)."""
        errors = []
        with self._serving, self.emulator.lock:
            self.stats.image_accesses += len(writes)
            for addr, width, value in writes:
                _, error = self._access(P.OP_WRITE, addr, width, value)
                if error:
                    errors.append(str(BusError.from_code(addr, error)))
        for e in errors:
            _log.error("node %d: a batched write was refused: %s", self.node, e)
        return errors

    def confirm_outputs(self, outputs) -> list[list[int]]:
        """Of ``outputs`` ([addr, width] pairs), those a write of any value of
        that width always succeeds on (batched writes need no answer)."""
        certain = self.emulator.map.certain_write
        return [[a, w] for a, w in outputs if certain(a, w)]

    def serve_records(self, records) -> int:
        """Serve the frame records of one received Zenoh sample - ``(timestamp,
        arbitration id, flags, dlc, data)``, see ZenohCanBus.recv_frames -
        and send their responses together; returns the number of requests."""
        out: list[tuple[int, bytes]] = []
        n = 0
        with self._serving:
            try:
                for r in records:
                    n += self._serve_record(r[1], r[2], r[4], out)
                self._send_all(out)
            except Exception as exc:    # noqa: BLE001 - logged and counted; the next sample is served
                self._survived(exc)
        return n

    def _dropped(self) -> bool:
        drop = False
        for spec in self.emulator.faults.of("can_drop"):
            every, p = spec.params["every"], spec.params["probability"]
            if every is not None:
                n = self._drop_counts.get(id(spec), 0) + 1
                self._drop_counts[id(spec)] = n
                drop |= n % every == 0
            elif self.emulator.can_rng.random() < p:
                drop = True
        return drop

    def _send_all(self, frames: list) -> None:
        """Send responses given as (arbitration id, data), in one sample where
        the bus can."""
        if not frames:
            return
        send_frames = getattr(self.bus, "send_frames", None)
        if send_frames is not None:
            send_frames(frames)
        else:
            P.send_messages(self.bus, [can.Message(arbitration_id=arb, is_extended_id=True,
                                                   data=data, check=False)
                                       for arb, data in frames])
        self.stats.responses += len(frames)

    def release_due(self) -> int:
        """Send the held (delayed) responses whose time has come."""
        if not self._held:
            return 0
        out = []
        with self._serving:
            now = self.emulator.time_ms
            while self._held and self._held[0].due_ms <= now:
                out.append(heapq.heappop(self._held).msg)
            self._send_all(out)
        return len(out)

    # ---- lockstep ----

    def poll(self, timeout: float | None = 0.0) -> int:
        """Wait up to ``timeout`` s for a frame, then serve it and every frame
        already queued behind it (their responses sent together), then release
        due responses; returns the number of requests served."""
        msg = self.bus.recv(timeout)
        if msg is None:
            self.release_due()
            return 0
        out: list[tuple[int, bytes]] = []
        with self._serving:
            n = self._serve(msg, out)
            recv = self.bus.recv
            while True:
                msg = recv(0.0)
                if msg is None:
                    break
                n += self._serve(msg, out)
            self._send_all(out)
        self.release_due()
        return n

    def serve_pending(self) -> int:
        """Serve every frame already received, then release due responses;
        returns the number of requests served."""
        return self.poll(0.0)

    # ---- thread mode ----

    def start(self, direct: bool = False) -> "CanRegisterServer":
        """Serve in a background thread until :meth:`stop`. ``direct`` (a bus
        with ``set_receiver``, the Zenoh bus): every received sample is served
        at once in the thread that received it - no hand-over to the server
        thread, which then only releases delayed responses."""
        if self._thread is not None:
            raise RuntimeError("server already started")
        self._stop.clear()
        self.direct = bool(direct) and hasattr(self.bus, "set_receiver")
        if self.direct:
            self.bus.set_receiver(self.serve_records)
        self._thread = threading.Thread(target=self._run, name=f"can-register-server-{self.node}",
                                        daemon=True)
        self._thread.start()
        return self

    def _survived(self, exc: BaseException) -> None:
        self.stats.server_errors += 1
        _log.error("node %d: serving failed (%s: %s); serving on", self.node,
                   type(exc).__name__, exc, exc_info=exc)

    @property
    def alive(self) -> bool:
        """Serving: not started, or started and its thread still running."""
        return self.failure is None and (self._thread is None or self._thread.is_alive()
                                         or self._stop.is_set())

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    if self.direct:
                        # only held (delayed) responses need this thread: it
                        # sleeps until there are some, then looks every 2 ms
                        if not self._held and not self._holding.wait(0.05):
                            continue
                        self._holding.clear()
                        if self._stop.wait(0.002):
                            break
                        self.release_due()
                    else:
                        self.poll(0.002)
                except Exception as exc:    # noqa: BLE001 - logged and counted, serving goes on
                    self._survived(exc)
                    if self._stop.wait(0.002):
                        break
        except BaseException as exc:    # noqa: BLE001 - the thread ends; the failure is kept
            # the hardware process sees it (alive) and reports it as its fault
            self.failure = f"{type(exc).__name__}: {exc}"
            _log.critical("node %d: the register server died (%s)", self.node, self.failure)

    def stop(self) -> None:
        if self._thread is not None:
            if self.direct:
                self.bus.set_receiver(None)
                self.direct = False
            self._stop.set()
            self._holding.set()
            self._thread.join(timeout=STOP_JOIN_S)
            if self._thread.is_alive():
                # a daemon thread: it ends with the process; the teardown goes on
                # (the process's own teardown bound is 4 s, runtime/node.py)
                _log.warning("node %d: the register server's thread did not end within "
                             "%g s of its stop", self.node, STOP_JOIN_S)
            self._thread = None

    close = stop

    def __enter__(self) -> "CanRegisterServer":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def serve(channel: str, listen=(), connect=(), robot: str = "v15", seed: int = 0,
          realtime: bool = False, node: int = 1, stop=None, ready=None,
          relay: bool = False) -> ServerStats:
    """Run an emulator behind a Zenoh CAN bus until ``stop`` (an Event) is set.
    With ``realtime`` the emulator's virtual time follows the wall clock (1 ms
    steps), as the real-time process of a soft-real-time run does; with
    ``relay`` its bus is the channel's hub (every bus connected to it sees
    every frame)."""
    stop = stop or threading.Event()
    with HardwareEmulator(robot, seed=seed) as emu, \
            ZenohCanBus(channel=channel, listen=list(listen), connect=list(connect),
                        relay=relay) as bus:
        server = CanRegisterServer(emu, bus, node=node).start()
        try:
            if ready is not None:
                ready.set()
            t0 = time.monotonic()
            while not stop.wait(0.001 if realtime else 0.05):
                if realtime:
                    due = int((time.monotonic() - t0) * 1000) - emu.time_ms
                    if due > 0:
                        emu.advance(due - due % emu.step_ms)
        finally:
            server.stop()
        return server.stats


def main(argv: list[str] | None = None) -> int:
    """``python -m io_emulator.server``: serve an emulator over the Zenoh CAN bus."""
    ap = argparse.ArgumentParser(prog="python -m io_emulator.server", description=main.__doc__)
    ap.add_argument("--channel", default="v15/can0", help="Zenoh key prefix of the bus")
    ap.add_argument("--listen", action="append", default=[], help="tcp/127.0.0.1:PORT")
    ap.add_argument("--connect", action="append", default=[], help="tcp/127.0.0.1:PORT")
    ap.add_argument("--robot", default="v15")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--node", type=int, default=1)
    ap.add_argument("--realtime", action="store_true", help="advance virtual time with the wall clock")
    args = ap.parse_args(argv)
    with contextlib.suppress(KeyboardInterrupt):     # Ctrl-C: the normal way to stop it
        serve(args.channel, args.listen, args.connect, args.robot, args.seed, args.realtime,
              args.node)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
