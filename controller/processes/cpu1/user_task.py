"""The user task of CPU_1: receives the operator interface's packets and
updates the planner data.

Requests on ``cpu1/user`` (JSON), each answered ``{"ok": true, ...}`` or
``{"ok": false, "error": reason}`` (nothing changed):

- ``{"command": "planner", "name": "sinewave"|"file"|"hold"|"hand",
  "params": {...}, "setpoints": PATH}``: switch planner (through hold);
- ``{"command": "set", "params": {...}}``: change the running planner's
  parameters live (sinewave: centre, amplitude, frequency, phase per joint;
  hold: q; hand: gain_m_s, deadband, damping);
- ``{"command": "period", "period_ms": P}``: the planner period from the
  next period on (whole ms, 1-1000; not while the file planner runs: a file
  has its own period);
- ``{"command": "status"}``: the planner, its parameters, the period;
- anything else: ``{"ok": false, "error": "invalid request"}``.
"""

from __future__ import annotations

from typing import Callable

from v15base.errors import UserError

__all__ = ["UserTask"]


class UserTask:
    def __init__(self, switcher, make_planner: Callable[..., object], period_ms: int,
                 set_period: Callable[[int], None] | None = None) -> None:
        self.switcher = switcher
        self.make_planner = make_planner
        self.period_ms = period_ms
        self.set_period = set_period

    def handle(self, msg: dict) -> dict:
        cmd = msg.get("command")
        sw = self.switcher
        if cmd == "planner":
            planner = self.make_planner(msg.get("name"), msg.get("params") or {},
                                        msg.get("setpoints"))
            sw.request(planner)
            return {"ok": True, "switching_to": planner.name}
        if cmd == "set":
            params = msg.get("params")
            if not isinstance(params, dict):
                raise UserError("set: params must be an object of parameter values")
            if sw.switching:
                raise UserError("set: a planner switch is in progress; try again next period")
            sw.active.set(params)
            return {"ok": True, "planner": sw.active.name, "params": sw.active.parameters()}
        if cmd == "period":
            period = msg.get("period_ms")
            if isinstance(period, bool) or not isinstance(period, int) or not 1 <= period <= 1000:
                raise UserError(f"period_ms = {period!r}: whole milliseconds in 1..1000")
            if sw.active.name == "file" or sw.switching:
                raise UserError("period: not while the file planner runs or a switch is in "
                                "progress (a setpoint file brings its own period)")
            if self.set_period is None:
                raise UserError("period: this planner task's period is fixed")
            self.set_period(period)
            self.period_ms = period
            return {"ok": True, "period_ms": period}
        if cmd == "status":
            return self.status()
        return {"ok": False, "error": "invalid request", "request": cmd}

    def status(self) -> dict:
        sw = self.switcher
        return {"ok": True, "planner": sw.active.name, "params": sw.active.parameters(),
                "period_ms": self.period_ms, "switching": sw.switching,
                "finished": sw.active.finished, "switches": sw.switches}
