"""The switch path planner task of CPU_1: on a change of planner, switch to
hold (at the last setpoint sent), close the old planner's devices, open the
new one's, then switch - the new planner starts, in the next period, from
the held setpoint.

The device requests go to CPU_0 and take milliseconds: in real time they run
in a worker thread while hold keeps the period; in lockstep they run inside
the tick (virtual time waits), so a switch is repeatable. A switch that
fails (a device does not open, the new planner refuses to start from the
held posture) stays on hold and is reported.
"""

from __future__ import annotations

import threading
from typing import Callable

import numpy as np

from controller.processes.cpu1.hold import HoldPlanner
from controller.processes.cpu1.path_planner import Planner, Setpoint
from v15base import log
from v15base.errors import UserError

__all__ = ["SwitchPathPlanner"]

_log = log.logger("cpu1")


class SwitchPathPlanner:
    """The active planner and the switch between planners.

    :param devices: ``open(name)`` / ``close(name)`` of CPU_0 devices.
    :param event: ``event(kind, text, **fields)``.
    :param synchronous: run the device requests inside the tick (lockstep).
    """

    def __init__(self, hold: HoldPlanner, initial: Planner, devices, event: Callable[..., None],
                 synchronous: bool) -> None:
        self.hold = hold
        self.active: Planner = initial
        self.devices = devices
        self.event = event
        self.synchronous = synchronous
        self._lock = threading.Lock()
        self._pending: Planner | None = None
        self._switch: dict | None = None      # {"new", "done", "error"}
        self._started = False
        self.last_q = np.asarray(hold.q, float).copy()
        self.switches = 0

    @property
    def switching(self) -> bool:
        return self._pending is not None or self._switch is not None

    def request(self, planner: Planner) -> None:
        """Queue a switch to ``planner`` (UserError if one is in progress)."""
        with self._lock:
            if self.switching:
                raise UserError("a planner switch is already in progress")
            self._pending = planner

    def _devices_job(self, old: Planner, new: Planner, job: dict) -> None:
        try:
            for d in old.devices:
                if d not in new.devices:
                    self.devices.close(d)
            for d in new.devices:
                if d not in old.devices:
                    self.devices.open(d)
        except Exception as exc:  # noqa: BLE001 - the switch fails, hold stays
            _log.info("planner switch: devices not changed", exc_info=True)
            job["error"] = str(exc)
        finally:
            job["done"] = True

    def controller_holds(self, q, why: str, stop_planner: bool = True) -> None:
        """CPU_2 is not following the planner (start-up, homing, a fault,
        servo off): hold keeps the posture the controller holds, so that the
        first setpoint after the (re-)enable is no step. With
        ``stop_planner`` (the controller had followed it) the active planner
        is stopped for hold; the operator starts a planner again."""
        with self._lock:
            if not isinstance(self.active, HoldPlanner):
                if not stop_planner:
                    return
                self.event("planner", f"the controller holds the arm ({why}): path planner "
                           f"{self.active.name} stopped, holding", planner="hold")
                self.active = self.hold
            self.active.follow_controller(q)
            self.last_q = np.asarray(self.active.q, float).copy()

    def step(self, t_ms: int) -> Setpoint:
        """The setpoint of this period (one switch stage per period)."""
        with self._lock:
            if not self._started:
                self._started = True
                try:
                    self.active.start(t_ms, self.last_q)
                except UserError as exc:
                    self.event("refused", f"planner {self.active.name} cannot start: {exc}; "
                                          "holding")
                    self.active = self.hold
                    self.hold.start(t_ms, self.last_q)
            sw = self._switch
            if sw is not None and sw["done"]:
                self._switch = None
                new = sw["new"]
                if sw["error"] is not None:
                    self.event("refused", f"switch to {new.name} failed: {sw['error']}; holding")
                else:
                    try:
                        new.start(t_ms, self.last_q)
                    except UserError as exc:
                        self.event("refused", f"switch to {new.name} refused: {exc}; holding")
                    else:
                        self.active = new
                        self.switches += 1
                        self.event("planner", f"path planner switched to {new.name}", planner=new.name)
            elif self._pending is not None and sw is None:
                new, self._pending = self._pending, None
                old = self.active
                self.hold.start(t_ms, self.last_q)
                self.active = self.hold
                self.event("planner", f"switching path planner {old.name} -> {new.name}: holding",
                           planner="hold")
                job = {"new": new, "done": False, "error": None}
                self._switch = job
                if self.synchronous:
                    self._devices_job(old, new, job)
                else:
                    threading.Thread(target=self._devices_job, args=(old, new, job),
                                     name="cpu1-switch-devices", daemon=True).start()
            planner = self.active
        sp = planner.setpoint(t_ms)
        self.last_q = np.asarray(sp.q, float)
        sp.info.setdefault("planner", planner.name)
        return sp
