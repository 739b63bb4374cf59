"""What the CPU_0 device servers share: coded requests (an unknown one is
answered with the "invalid request" flag, never ignored), open / closed
state with a shared data area, and the LOOPREAD loop that reads the device
continuously into that area and publishes every sample.

A request is ``{"request": NAME, ...arguments}``; a reply is
``{"ok": true, "request": NAME, ...}`` or ``{"ok": false, "request": NAME,
"error": reason}`` (``"invalid request"`` for a name the device does not
know).
"""

from __future__ import annotations

import threading
from typing import Callable

from controller.calibration import calibration
from hil_interface.registers import BusError, RegisterOp, RegisterResult
from runtime.pacing import Task
from v15base import log
from v15base.errors import UserError

__all__ = ["DeviceServer", "LockedClient"]


class LockedClient:
    """A RegisterClient shared by the device servers and their loops: one
    exchange at a time (a pipelined exchange - a channel select and its
    reads - is never interleaved with another)."""

    def __init__(self, client) -> None:
        self.client = client
        self._lock = threading.Lock()

    def transact(self, ops: list[RegisterOp]) -> list[RegisterResult]:
        with self._lock:
            return self.client.transact(ops)

    def close(self) -> None:
        self.client.close()


class DeviceServer:
    """Base of a device server (see the module text).

    :param node: the process node (tasks, events, time stamp, publishers).
    :param client: a :class:`LockedClient` to the hardware.

    ``calibration`` is the software's calibration of the run's robot
    (controller/calibration.toml), from which a server turns codes into volts
    and units.
    """

    name = "device"
    label = "device"
    REQUESTS = ("OPEN", "CLOSE", "READ", "LOOPREAD")

    def __init__(self, node, client: LockedClient, loop_period_ms: int = 10) -> None:
        self.node = node
        self.client = client
        self.calibration = calibration(node.config.robot)
        self.loop_period_ms = int(loop_period_ms)
        self.is_open = False
        self.area: dict | None = None      # the shared data area while open
        self.looping = False
        self.samples = 0
        self.lost_samples = 0        # loop ticks whose register exchange failed
        self._lock = threading.RLock()
        self._listeners: list[Callable[[dict], None]] = []
        self.data_pub = node.counted(node.layout.device_data(self.name), "data")

    # ---- requests ----

    def handle(self, msg: dict) -> dict:
        req = msg.get("request")
        if req not in self.REQUESTS:
            return {"ok": False, "request": req, "error": "invalid request",
                    "known": list(self.REQUESTS)}
        try:
            with self._lock:
                out = getattr(self, f"do_{req.lower()}")(msg)
        except (UserError, BusError) as exc:
            return {"ok": False, "request": req, "error": str(exc)}
        out = dict(out or {})
        out.setdefault("ok", True)
        out["request"] = req
        return out

    def require_open(self) -> None:
        if not self.is_open:
            raise UserError(f"{self.label} is not open (send OPEN first)")

    def do_open(self, msg: dict) -> dict:
        if not self.is_open:
            self.area = {"t_ms": self.node.time.now_ms(), "sample": None}
            self.is_open = True
        return {"t_ms": self.area["t_ms"]}

    def do_close(self, msg: dict) -> dict:
        self.stop_loop()
        self.is_open = False
        self.area = None
        return {}

    def do_read(self, msg: dict) -> dict:
        self.require_open()
        return self.sample(msg)

    def do_loopread(self, msg: dict) -> dict:
        self.require_open()
        enable = msg.get("enable", True)
        if not isinstance(enable, bool):
            raise UserError(f"LOOPREAD enable = {enable!r}: expected true or false")
        if enable:
            period = msg.get("period_ms", self.loop_period_ms)
            if isinstance(period, bool) or not isinstance(period, int) or not 1 <= period <= 10000:
                raise UserError(f"LOOPREAD period_ms = {period!r}: whole milliseconds in 1..10000")
            self.start_loop(period)
        else:
            self.stop_loop()
        return {"looping": self.looping, "period_ms": self.loop_period_ms}

    # ---- reading ----

    def read(self, msg: dict) -> dict:
        """One reading of the device (register exchange): a data dict
        (``msg``: the READ request's arguments, empty for the loop)."""
        raise NotImplementedError

    def loop_transaction(self):
        """The op list a loop reading starts with (the same ops every time:
        the loop's process image in lockstep), or None."""
        return None

    def _loop_image(self):
        return self.loop_transaction() if self.looping and self.is_open else None

    def sample(self, msg: dict | None = None) -> dict:
        """Read, stamp, store in the shared area, tell the listeners."""
        data = self.read(msg or {})
        rec = {"t_ms": self.node.time.now_ms()}
        rec.update(data)
        with self._lock:
            if self.area is not None:
                self.area["sample"] = rec
            self.samples += 1
            listeners = list(self._listeners)
        for fn in listeners:
            fn(rec)
        return rec

    # ---- LOOPREAD ----

    @property
    def task_name(self) -> str:
        return f"cpu0.{self.name}.loop"

    def _loop_tick(self, t_ms: int) -> None:
        if self.is_open:
            try:
                rec = self.sample()
            except BusError as exc:
                # the hardware refused or went away (a transaction timeout):
                # counted, reported once and every 1000th time, never a traceback
                self.lost_samples += 1
                if self.lost_samples == 1 or self.lost_samples % 1000 == 0:
                    text = (f"cpu0 {self.name}: loop sample lost ({exc}); "
                            f"{self.lost_samples} lost so far")
                    device_log = log.logger(f"cpu0.{self.name}")
                    device_log.warning("loop sample lost (%s); %d lost so far", exc,
                                       self.lost_samples)
                    try:
                        self.node.event("device_lost", text, device=self.name,
                                        lost=self.lost_samples)
                    except Exception as err:  # noqa: BLE001 - the session may be closing
                        device_log.warning("event not sent (%s)", err)
                return
            self.data_pub.put(dict(rec))

    def start_loop(self, period_ms: int | None = None) -> None:
        with self._lock:
            if period_ms is not None and self.looping and period_ms != self.loop_period_ms:
                self.stop_loop()
            if self.looping:
                return
            if period_ms is not None:
                self.loop_period_ms = int(period_ms)
            self.looping = True
        image = getattr(self.node, "image", None)
        if image is not None:
            image.declare(self.task_name, self._loop_image)
        self.node.add_task(Task(self.task_name, self.loop_period_ms, self._loop_tick))

    def stop_loop(self) -> None:
        with self._lock:
            if not self.looping:
                return
            self.looping = False
        image = getattr(self.node, "image", None)
        if image is not None:
            image.undeclare(self.task_name)
        self.node.remove_task(self.task_name)

    def listen(self, fn: Callable[[dict], None]) -> None:
        with self._lock:
            self._listeners.append(fn)

    def unlisten(self, fn: Callable[[dict], None]) -> None:
        with self._lock:
            if fn in self._listeners:
                self._listeners.remove(fn)
