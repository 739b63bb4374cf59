"""The page server's side of a run: one Zenoh session on the run's mesh,
what the processes publish kept for the page, and their requests.

Two ways to a run:

- **attach** (:meth:`Bridge.attach`): a run already going whose ports are
  known (``--base-port N`` of ``v15 run`` or ``v15 process``): the session
  connects to the four processes' ports N+1..N+4 and listens on none (the
  supervisor's port N may be taken by ``v15 run``);
- **own** (:meth:`Bridge.own`): no run answers, so the server starts one
  (:class:`station.run.Run`: spawned processes, recorded, stopped in
  order - servo power off first - when the server stops) and uses the
  supervisor's session.

What is kept: the latest controller state, plant truth, hardware status,
CPU_1 and CPU_2 status, every process's stats and liveliness, the F/T and
hand controller samples, the last 20000 plant and state samples (the
Graphics panel's history) and the last 1000 events. Each sample and event
gets a serial number, so that each page client takes exactly what is new.
"""

from __future__ import annotations

import collections
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from controller.pi_law import PiGains
from controller.processes.cpu1.path_planner import PlannerLimits
from hil_interface.zenoh_config import loopback_config
from runtime.messages import (Event, ForceSample, HandSample, Plant, State, Stats,
                              check)
from runtime.zenoh_layout import (PROCESSES, Layout, RequestFailed, close_session,
                                             decode, request)
from v15base import log
from station.run import Run
from v15base.errors import UserError

__all__ = ["Bridge", "probe"]

_log = log.logger("ui")

HISTORY = 20000
EVENTS = 1000
MAX_ROWS = 4000     # samples of each kind in one telemetry message
POLL_S = 0.5


def probe(ports, prefix: str, timeout_s: float = 1.5, credentials: str | None = None):
    """An open session on a running system at ``ports`` (its hardware
    answered: the session has the system's ``credentials``), or None (the
    session closed)."""
    session = zenoh.open(loopback_config([], ports.session("supervisor")[1],
                                         credentials=credentials))
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            request(session, Layout(prefix).world, {"command": "status"}, 0.5)
            return session
        except RequestFailed:
            if time.monotonic() > deadline:
                session.close()
                return None


class Bridge:
    """The Zenoh side of the page server (see the module text)."""

    def __init__(self, layout: Layout, robot: str, controller: str = "pi",
                 controller_period_ms: int = 10, mode: str | None = None) -> None:
        self.layout = layout
        self.robot = robot
        self.controller_name = controller
        self.controller_period_ms = int(controller_period_ms)
        self.mode = mode
        self.limits = PlannerLimits(robot, 10)
        self.gains = PiGains(period=self.controller_period_ms / 1000.0).validated()
        self.session = None
        self.run = None
        self.own = False
        self.system = "starting"
        self.system_text = "connecting"
        self.summary: dict | None = None
        self.inputs: dict[str, bool] = {}
        self._lock = threading.Lock()
        self._entities: list = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.t_ms = 0
        self.state: dict | None = None
        self.plant: dict | None = None
        self.world: dict | None = None
        self.cpu1: dict | None = None
        self.cpu2: dict | None = None
        self.force: dict | None = None
        self.hand: dict | None = None
        self.stats: dict[str, dict] = {}
        self.alive: set[str] = set()
        self._n = 0                                     # serial of samples and events
        self.plant_rows: collections.deque = collections.deque(maxlen=HISTORY)
        self.state_rows: collections.deque = collections.deque(maxlen=HISTORY)
        self.events: collections.deque = collections.deque(maxlen=EVENTS)

    # ---- ways to a run ----

    @classmethod
    def attach(cls, session, prefix: str, robot: str) -> "Bridge":
        """On a running system (``session`` from :func:`probe`)."""
        b = cls(Layout(prefix), robot)
        b._connect(session)
        b.system, b.system_text = "running", "attached to a running system"
        try:
            st = request(session, b.layout.control("cpu2"), {"command": "stats"}, 3.0)
            task = (st.get("tasks") or {}).get("cpu2.control") or {}
            if task.get("period_ms"):
                b.controller_period_ms = int(task["period_ms"])
                b.gains = type(b.gains)(period=b.controller_period_ms / 1000.0).validated()
            b.mode = st.get("mode")
        except RequestFailed as exc:     # the page keeps its defaults
            _log.info("CPU_2's status not read at attach: %s", exc)
        b.note("ui", "message", "operator interface attached to the running system",
               channel="dialogue")
        return b

    @classmethod
    def own(cls, config, record: Path | None = None) -> "Bridge":
        """Start a run of ``config`` (in a thread: the page shows its start)."""
        run = Run(config, record=record)
        cfg = run.config
        b = cls(run.layout, cfg.robot, cfg.controller, cfg.controller_period_ms, cfg.mode)
        b.run = run
        b.own = True
        b.system_text = f"starting the system ({cfg.mode})"
        t = threading.Thread(target=b._own_run, name="ui-run", daemon=True)
        b._threads.append(t)
        t.start()
        return b

    def _own_run(self) -> None:
        run = self.run
        try:
            run.start()
        except Exception as exc:  # noqa: BLE001 - shown on the page
            _log.warning("the system did not start", exc_info=not isinstance(exc, UserError))
            self.system, self.system_text = "failed", f"the system did not start: {exc}"
            return
        self._connect(run.session)
        self.system, self.system_text = "running", f"system running ({run.config.mode})"
        self.note("ui", "message", f"system started ({run.config.mode}); recording "
                                   f"{run.record_path}", channel="dialogue")
        run.wait(self._stop)
        if self._stop.is_set():
            return
        self.system_text = "the run ended: stopping (servo power off first)"
        self._finish()

    def _finish(self) -> None:
        with self._lock:
            if self.system in ("finished", "stopping"):
                return
            self.system = "stopping"
        try:
            self.summary = self.run.stop()
            self.system_text = (f"run finished: {self.summary['duration_s']:g} s, "
                                f"{self.summary['cycles']} cycles, recording "
                                f"{self.summary['recording']}")
        except Exception as exc:  # noqa: BLE001 - shown on the page
            _log.warning("run stopped with an error", exc_info=True)
            self.system_text = f"run stopped with an error: {exc}"
        self.system = "finished"
        self.session = None

    @property
    def connected(self) -> bool:
        return self.session is not None and self.system == "running"

    # ---- subscriptions ----

    def _connect(self, session) -> None:
        lay = self.layout
        self.session = session
        sub = session.declare_subscriber
        self._entities += [
            sub(lay.state, self._on_state), sub(lay.plant, self._on_plant),
            sub(lay.all_events, self._on_event), sub(lay.all_stats, self._on_stats),
            sub(lay.device_data("force"), self._on_force),
            sub(lay.device_data("hand"), self._on_hand),
            session.liveliness().declare_subscriber(lay.all_alive, self._on_alive, history=True),
        ]
        t = threading.Thread(target=self._poll, name="ui-poll", daemon=True)
        self._threads.append(t)
        t.start()

    @staticmethod
    def _msg(sample, schema: type) -> dict | None:
        """The message of a sample, checked by its type (kept whole for the
        page); None, and one line to the log, if it does not fit."""
        try:
            return check(decode(sample.payload), schema)
        except UserError as exc:
            _log.warning("%s: %s", sample.key_expr, exc)
            return None

    def _time(self, msg: dict) -> None:
        t = msg.get("t_ms")
        if isinstance(t, (int, float)) and t > self.t_ms:
            self.t_ms = int(t)

    def _on_state(self, sample) -> None:
        m = self._msg(sample, State)
        if m is None:
            return
        self._time(m)
        row = [m.get("t_ms")] + list(m.get("setpoint") or [None] * 3) + list(m.get("q") or [None] * 3)
        with self._lock:
            self.state = m
            self._n += 1
            self.state_rows.append((self._n, row))

    def _on_plant(self, sample) -> None:
        m = self._msg(sample, Plant)
        if m is None:
            return
        self._time(m)
        row = ([m.get("t_ms")] + list(m.get("q") or [None] * 3) + list(m.get("qd") or [None] * 3)
               + list(m.get("current") or [None] * 3) + [m.get("energy_J")])
        with self._lock:
            self.plant = m
            self._n += 1
            self.plant_rows.append((self._n, row))

    def _on_event(self, sample) -> None:
        m = self._msg(sample, Event)
        if m is not None:
            self._add_event(m)

    def _add_event(self, m: dict) -> None:
        with self._lock:
            self._n += 1
            self.events.append((self._n, m))

    def _on_stats(self, sample) -> None:
        m = self._msg(sample, Stats)
        if m is not None:
            self.stats[str(m.get("process"))] = m

    def _on_force(self, sample) -> None:
        m = self._msg(sample, ForceSample)
        if m is not None:
            self.force = m

    def _on_hand(self, sample) -> None:
        m = self._msg(sample, HandSample)
        if m is not None:
            self.hand = m

    def _on_alive(self, sample) -> None:
        proc = str(sample.key_expr).rsplit("/", 1)[-1]
        if sample.kind == zenoh.SampleKind.DELETE:
            self.alive.discard(proc)
            if proc in PROCESSES and self.system == "running":
                self.note("ui", "lost", f"{proc} lost (its liveliness token disappeared)")
        else:
            self.alive.add(proc)

    def _poll(self) -> None:
        """The status of the hardware, CPU_1 and CPU_2, twice a second."""
        lay = self.layout
        while not self._stop.is_set() and self.session is not None:
            for attr, key, msg in (("world", lay.world, {"command": "status"}),
                                   ("cpu1", lay.user, {"command": "status"}),
                                   ("cpu2", lay.control("cpu2"), {"command": "status"})):
                session = self.session
                if session is None or self._stop.is_set():
                    return
                try:
                    setattr(self, attr, request(session, key, msg, 2.0))
                    if attr == "cpu2" and isinstance(self.cpu2.get("law"), str):
                        self.controller_name = self.cpu2["law"]
                except Exception as exc:  # noqa: BLE001 - a process gone: its status stays old
                    _log.debug("status of %s not read (%s: %s)", attr, type(exc).__name__, exc)
            self._stop.wait(POLL_S)

    # ---- what the server uses ----

    def request(self, key: str, message: dict, timeout_s: float = 5.0) -> dict:
        session = self.session
        if session is None:
            raise UserError(f"the system is not running ({self.system_text})")
        return request(session, key, message, timeout_s)

    def note(self, process: str, kind: str, text: str, **fields) -> None:
        """An event of the page server itself (shown with the processes')."""
        m = {"t_ms": self.t_ms, "process": process, "kind": kind, "text": text}
        m.update(fields)
        self._add_event(m)

    def current_q(self) -> list[float]:
        """The arm's measured joint angles (the controller's), else the plant's."""
        for m in (self.state, self.plant, self.world):
            if m and m.get("q") is not None:
                return [float(x) for x in m["q"]]
        raise UserError("no joint angles received yet")

    def snapshot(self, cursor: int = 0) -> dict:
        """Everything the page shows; samples and events after ``cursor``
        (the reply's ``cursor`` is the next one to ask from)."""
        with self._lock:
            plant = [r for n, r in self.plant_rows if n > cursor][-MAX_ROWS:]
            state = [r for n, r in self.state_rows if n > cursor][-MAX_ROWS:]
            events = [e for n, e in self.events if n > cursor]
            n = self._n
        cpu2 = self.cpu2 or {}
        law = cpu2.get("law") or self.controller_name
        params = cpu2.get("law_parameters") if isinstance(cpu2.get("law_parameters"), dict) else None
        if law == "pi" and params and "K_P" in params:
            gains = {"K_P": params["K_P"], "K_I": params["K_I"], "limit": params.get("limit"),
                     "period_ms": self.controller_period_ms}
        else:
            gains = {"K_P": np.asarray(self.gains.K_P).tolist(),
                     "K_I": np.asarray(self.gains.K_I).tolist(), "limit": self.gains.limit,
                     "period_ms": self.controller_period_ms}
        impedance = None
        if law == "impedance" and params:
            impedance = params
        elif isinstance(cpu2.get("impedance"), dict):
            impedance = cpu2["impedance"]
        return {
            "type": "telemetry", "cursor": n, "t_ms": self.t_ms,
            "system": {"status": self.system, "text": self.system_text, "own": self.own,
                       "mode": self.mode, "alive": sorted(self.alive)},
            "state": self.state, "plant": self.plant, "hardware": self.world,
            "cpu1": self.cpu1, "cpu2": self.cpu2,
            "controller": law, "impedance": impedance,
            "force": self.force, "hand": self.hand, "inputs": dict(self.inputs),
            "gains": gains,
            "samples": {"plant": plant, "state": state},
            "events": events,
        }

    # ---- the end ----

    def close(self) -> None:
        """Stop polling; an own run is stopped in order (servo power off
        first) and its processes ended by pid."""
        self._stop.set()
        # an own run's session is the run's: the run closes it after its stop
        close_session(None if self.own else self.session, self._entities)
        if self.own:
            if self.system == "running":
                self._finish()
            self.run.close()
        self.session = None
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=5.0)
