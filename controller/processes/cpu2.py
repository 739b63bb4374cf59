"""The CPU_2 process: the controller of :mod:`controller.control_cycle` (PI,
impedance or any registered law) every controller period, talking to the
hardware process through the register protocol over the Zenoh CAN bus, fed
by the setpoint buffer from CPU_1's setpoints and returning its state.

- the law: ``config.controller`` with ``config.controller_params`` at the
  start; ``controller`` requests switch it at run time through the switch
  controller (:mod:`controller.switch`: hold, then a bumpless start), and
  ``parameters`` requests change the running law's parameters (validated
  first: a bad value is refused naming it, the running law is untouched);
- the devices a law reads (the impedance law: CPU_0's force sensor) are
  opened on CPU_0 before the switch to it (OPEN, BIAS if asked, LOOPREAD at
  the controller period - the requests of
  :class:`~controller.processes.devices.DeviceControl`, shared with CPU_1)
  and closed after the switch away; the switch starts once the first
  sample has arrived.
  In lockstep the requests run inside the tick (virtual time waits: the
  switch is repeatable), in real time in a worker thread while the running
  law keeps the period;
- force task: every LOOPREAD sample of ``cpu0/force/data`` (calibrated,
  unbiased, at the selected tool: CPU_0's chain) goes into the shared
  :class:`~controller.force_sensor.ForceArea` the impedance law reads;

- buffer task: every setpoint sample goes into the
  :class:`~controller.setpoint_buffer.SetpointBuffer` (a refused one - not
  finite, beyond a joint limit - is reported and changes nothing); the
  controller never waits for one;
- controller task: one control cycle per period, stamped with the 1 ms time
  stamp; its state is published on ``cpu2/state`` (with ``homed``, one flag
  per joint: its software encoder is zeroed at the home reference pulse, or
  the run started homed at a known posture; an encoder jump clears it), new
  faults and the master task's operator messages as events;
- the path planner watch: when CPU_1's liveliness token disappears the next
  cycle holds the last setpoint (pending ones dropped) and reports it; the
  state carries ``planner_alive``;
- ``servo_off`` (the shutdown's first step, or the operator): stop the
  cycles and open the servo enable relays;
- an injected delay on the setpoint path (config ``setpoint_delay``:
  ``delay_ms``, ``jitter_ms``, ``start_ms``, ``duration_ms``; a fault
  scenario): a setpoint sent at t reaches the buffer at the first cycle at or
  after t + delay + a uniform draw in [0, jitter], in order.
"""

from __future__ import annotations

import threading

import numpy as np

from controller.control_cycle import ControlCycle
from controller.force_sensor import ForceArea
from controller.law import law_devices, law_names, law_parameters, make_law
from controller.master import OperatorMessages
from controller.processes.devices import DeviceControl
from hil_interface import addresses as A
from hil_interface.client import READY_PROBE_TIMEOUT_S, RegisterClient
from hil_interface.process_image import ProcessImage
from hil_interface.registers import RegisterWrite
from hil_interface.transports.can_bus import CanTransport
from hil_interface.transports.zenoh_can import ZenohCanBus
from runtime import startup
from runtime.messages import ControllerRequest, ForceSample, ParametersRequest, Setpoint, convert
from runtime.node import Node
from runtime.pacing import Task
from runtime.run_config import RunConfig
from v15base import log
from v15base.errors import UserError

__all__ = ["Cpu2Process", "describe_parameters", "main"]

_log = log.logger("cpu2")

MAX_REFUSAL_EVENTS = 20   # a flood of bad setpoints is counted, not all reported
DATA_WAIT_CYCLES = 100    # a law's devices must deliver a first sample within this


def describe_parameters(p) -> dict | None:
    """A law's parameters in plain numbers (replies, status)."""
    return None if p is None else p.as_dict()


class Cpu2Process:
    def __init__(self, node: Node) -> None:
        self.node = node
        cfg = self.config = node.config
        lay = node.layout
        bus = ZenohCanBus(channel=lay.can_channel("cpu2"), connect=[cfg.ports.can("cpu2")],
                          connect_wait_ms=0)   # it probes until the emulator answers
        transport = CanTransport(bus, timeout_s=cfg.can_timeout_s, own_bus=True)
        if cfg.lockstep and cfg.process_image:
            # the cycle's read and write transactions travel with the ticks
            # and dones (hil_interface.process_image)
            transport = node.image = ProcessImage(transport)
        self.client = RegisterClient(transport)
        self.force_area = ForceArea()
        self.force_refused = 0
        self.devices = DeviceControl(node.session, lay, cfg.controller_period_ms)
        self._opened: set[str] = set()                 # devices this process opened on CPU_0
        self._preopened = set(cfg.loopread)            # looped by CPU_0 from the start: left alone
        self._switch_req: dict | None = None
        self._devices_lock = threading.Lock()          # device jobs one after another
        self.switches = 0
        self._law_cycles = -1
        try:
            self.client.wait_ready(timeout_s=60.0, probe_timeout_s=READY_PROBE_TIMEOUT_S)
            startup.mark("emulator")
            if not cfg.lockstep:          # lockstep: virtual time waits for a switch
                self._warm_up(but=cfg.controller)
            law = self._build_law(cfg.controller, cfg.controller_params)
            self._open_devices_at_start(law)
            self.cycle = ControlCycle(
                self.client, cfg.robot, law=law, period_ms=cfg.controller_period_ms,
                known_posture=cfg.q_start if cfg.homing == "skip" else None,
                messages=OperatorMessages(sink=self._message))
        except Exception:
            self.client.close()
            raise
        self._lock = threading.Lock()
        self.stopped = False
        self.planner_alive = True
        self._planner_lost = False
        self._faults_reported = 0
        self.refused = 0
        self._delayed: list[tuple[int, object]] = []
        self._delay = dict(cfg.setpoint_delay or {})
        self._delay_rng = np.random.default_rng(int(cfg.seed) + 1)
        self.state_pub = node.counted(lay.state, "realtime")
        self._running = self.cycle.law
        node.subscribe(lay.setpoint, self.on_setpoint, consumed=True, schema=Setpoint,
                       refused=self._refuse_setpoint)
        node.subscribe(lay.device_data("force"), self.on_force, consumed=True,
                       schema=ForceSample, refused=self._refuse_force)
        node.on_lost(self._on_lost)
        node.on_back(self._on_back)
        node.on_control("servo_off", self.servo_off)
        node.on_control("parameters", self.parameters)
        node.on_control("controller", self.controller)
        node.on_control("status", lambda msg: self.status())
        node.add_stats(self.status)
        node.add_task(Task("cpu2.control", cfg.controller_period_ms, self.tick,
                           phase_ms=cfg.controller_phase))
        if node.image is not None:
            node.image.declare("cpu2.control", self._next_transaction)
            node.image.want_outputs(self.cycle.output_registers())
        node.at_close(self.close)

    # ---- laws and their devices ----

    @property
    def period_s(self) -> float:
        return self.config.controller_period_ms / 1000.0

    def _build_law(self, name: str, settings: dict | None = None):
        """A new law with its parameters (UserError naming a bad one), wired
        to the force area if it reads the force sensor."""
        law = make_law(name, self.config.robot, law_parameters(name, self.period_s, settings))
        if "force" in law_devices(law):
            law.connect_force(self.force_area)
        return law

    def _warm_up(self, but: str) -> None:
        """Real time: build every registered law but the configured one (built
        next) once before the start: a law's modules load when it is first built
        (controller/law.py: the impedance law's pinocchio model and scipy.linalg,
        about 0.3 s), which would otherwise come with the first switch request,
        and a thread importing holds the interpreter long enough to starve the
        control cycle (the watchdog cuts after 20 ms). In lockstep virtual time
        waits for them, and a run that never switches never loads them."""
        for name in law_names():
            if name != but:
                make_law(name, self.config.robot, law_parameters(name, self.period_s))

    def _open_devices_at_start(self, law) -> None:
        wanted = [d for d in law_devices(law) if d not in self._preopened]
        if not wanted:
            return
        missing = self.node.wait_alive(["cpu0"], 60.0)
        if missing:
            raise UserError(f"cpu0 did not come up: the {law.name} law's devices "
                            f"({', '.join(wanted)}) cannot open")
        self._open_devices(wanted, bias=False)

    def _open_devices(self, names, bias: bool) -> None:
        """OPEN + LOOPREAD on CPU_0 of the devices not open yet (the force
        area starts empty), then BIAS of the force sensor if asked."""
        for d in names:
            if d not in self._preopened and d not in self._opened:
                if d == "force":
                    self.force_area.clear()
                self.devices.open(d)
                self._opened.add(d)
            if bias and d == "force":
                self.devices.bias(d)

    def _close_devices(self, names) -> None:
        for d in names:
            if d in self._opened:
                self._opened.discard(d)
                self.devices.close(d)

    def _job(self, fn, *args) -> dict:
        """Device requests: inside the tick in lockstep, a worker thread in
        real time. The job's ``done`` / ``error``."""
        job = {"done": False, "error": None}

        def work() -> None:
            try:
                with self._devices_lock:
                    fn(*args)
            except Exception as exc:  # noqa: BLE001 - reported by the tick
                _log.info("device request %s failed", getattr(fn, "__name__", fn), exc_info=True)
                job["error"] = str(exc)
            finally:
                job["done"] = True

        if self.config.lockstep:
            work()
        else:
            threading.Thread(target=work, name="cpu2-law-devices", daemon=True).start()
        return job

    def _has_data(self, law) -> bool:
        return "force" not in law_devices(law) or self.force_area.samples > 0

    def _refuse_switch(self, req: dict, reason: str) -> None:
        self._switch_req = None
        self.node.event("refused", f"switch to controller {req['law'].name} failed: {reason}; "
                                   f"{self.cycle.law.name} goes on", controller=req["law"].name)
        self._close_unused(req["opened"], self.cycle.law)

    def _advance_switch(self, now: int) -> None:
        """The stages of a requested switch, one look per cycle (under the lock)."""
        req = self._switch_req
        if req is None:
            return
        if req["stage"] == "due":
            if now < req["at_ms"]:
                return
            law = req["law"]
            needed = law_devices(law)
            req["opened"] = [d for d in needed
                             if d not in self._opened and d not in self._preopened]
            req["job"] = self._job(self._open_devices, needed, req["bias"])
            req["stage"] = "opening"
            self.node.event("controller", f"switching controller {self.cycle.law.name} -> "
                                          f"{law.name}" + (f": opening {', '.join(req['opened'])}"
                                                           if req["opened"] else ""),
                            controller=law.name, stage="opening")
        if req["stage"] == "opening":
            job = req["job"]
            if not job["done"]:
                return
            if job["error"] is not None:
                self._refuse_switch(req, job["error"])
                return
            req["stage"] = "data"
            req["waited"] = 0
        if req["stage"] == "data":
            law = req["law"]
            if not self._has_data(law):
                req["waited"] += 1
                if req["waited"] > DATA_WAIT_CYCLES:
                    self._refuse_switch(req, f"no data from {', '.join(law_devices(law))} "
                                             f"within {DATA_WAIT_CYCLES} cycles")
                return
            try:
                self.cycle.request_switch(law)
            except UserError as exc:
                self._refuse_switch(req, str(exc))
                return
            req["stage"] = "switching"

    def _after_cycle(self) -> None:
        """A switch completed in this cycle: report it, close the old law's devices."""
        law = self.cycle.law
        if law is self._running:
            return
        old, self._running = self._running, law
        self.switches += 1
        req = self._switch_req
        if req is not None and req["law"] is law:
            self._switch_req = None
        self.node.event("controller", f"controller switched {old.name} -> {law.name}",
                        controller=law.name, stage="running")
        self._close_unused(law_devices(old), law)

    def _close_unused(self, devices, law) -> None:
        """Close those of ``devices`` the running ``law`` does not use."""
        unneeded = [d for d in devices if d not in law_devices(law)]
        if unneeded:
            self._job(self._close_devices, unneeded)

    # ---- the force task ----

    def on_force(self, msg: ForceSample) -> None:
        """A LOOPREAD sample of CPU_0's force sensor server into the area."""
        try:
            self.force_area.put(msg.t_ms, msg.wrench)
        except UserError as exc:
            self._refuse_force(exc, msg.seq)

    def _refuse_force(self, exc: UserError, seq: int | None) -> None:
        self.force_refused += 1
        if self.force_refused <= MAX_REFUSAL_EVENTS:
            self.node.event("refused", f"force sample refused: {exc}", sample_seq=seq)

    # ---- the buffer task ----

    def on_setpoint(self, msg: Setpoint) -> None:
        d = self._delay
        t = msg.t_ms
        if d and t >= d.get("start_ms", 0) and (d.get("duration_ms") is None
                                                or t < d.get("start_ms", 0) + d["duration_ms"]):
            due = t + int(d.get("delay_ms", 0)) + int(self._delay_rng.integers(
                0, int(d.get("jitter_ms", 0)) + 1))
            with self._lock:
                last = self._delayed[-1][0] if self._delayed else due
                self._delayed.append((max(due, last), msg))
            return
        self._put(msg)

    def _put(self, msg: Setpoint) -> None:
        try:
            self.cycle.buffer.put(msg.q, based_ms=msg.state_ms)
        except UserError as exc:
            self._refuse_setpoint(exc, msg.seq)

    def _refuse_setpoint(self, exc: UserError, seq: int | None) -> None:
        """A setpoint that does not fit (the message, or its angles) is
        counted and reported; it changes nothing."""
        self.refused += 1
        if self.refused <= MAX_REFUSAL_EVENTS:
            self.node.event("refused", f"setpoint refused: {exc}", setpoint_seq=seq)

    def _on_lost(self, process: str) -> None:
        if process == "cpu1":
            self._planner_lost = True     # acted on by the next cycle (no lock in a zenoh thread)

    def _on_back(self, process: str) -> None:
        if process == "cpu1":
            self.planner_alive = True
            self.node.event("planner_back", "cpu1 (path planner) is back: following its setpoints")

    # ---- the controller task ----

    def _next_transaction(self):
        """The process image: what the next cycle's first exchange is."""
        return None if self.stopped else self.cycle.next_transaction()

    def tick(self, _t_nominal: int) -> None:
        with self._lock:
            if self.stopped:
                return
            cycle = self.cycle
            now = self.node.time.now_ms()
            while self._delayed and self._delayed[0][0] <= now:
                self._put(self._delayed.pop(0)[1])
            if self._planner_lost:
                self._planner_lost = False
                self.planner_alive = False
                last = cycle.buffer.last
                cycle.buffer.hold(last, drop_pending=True)
                self.node.event("planner_lost", "cpu1 (path planner) lost: holding the last "
                                f"setpoint {np.round(last, 6).tolist()} rad", setpoint=last)
            self._advance_switch(now)
            r = cycle.step(now)
            self._after_cycle()
            stale = cycle.buffer.stale_count
            law = cycle.law
            ran = getattr(law, "cycles", None)
            report = getattr(law, "report", None)
            law_state = report() if callable(report) and ran != self._law_cycles else None
            self._law_cycles = ran
            homed = [bool(h) for h in cycle.angles.homed]
        state = {
            "t_ms": r.t_ms, "cycle": cycle.cycles, "q": r.q, "setpoint": r.setpoint,
            "fresh": r.fresh, "servo_counts": r.servo_counts, "servo_on": r.servo_on,
            "faults": r.faults, "mode": r.mode.value, "homed": homed, "stale": stale,
            "planner_alive": self.planner_alive, "law": law.name, "holding": r.holding,
        }
        if law_state is not None:
            state["law_state"] = law_state
        self.state_pub.put(state)
        history = cycle.faults.history
        while self._faults_reported < len(history):
            f = history[self._faults_reported]
            self._faults_reported += 1
            self.node.event("fault", f"{f.fault.label}: {f.detail}", fault=f.fault.label,
                            fault_t_ms=f.t_ms)

    def _message(self, message) -> None:
        self.node.event("message", message.text, channel=message.channel)

    # ---- requests ----

    def servo_off(self, msg: dict | None = None) -> dict:
        """Stop the controller and open the servo enable relays (drivers 0)."""
        with self._lock:
            first = not self.stopped
            self.stopped = True
            ops = [RegisterWrite(A.SERVO_DRIVER[j], 16, 0) for j in range(3)]
            ops += [RegisterWrite(A.SERVO_ENABLE_CARD0, 8, 0),
                    RegisterWrite(A.SERVO_ENABLE_CARD1, 8, 0)]
            results = self.client.transact(ops)
        bad = [str(r.error) for r in results if r.error is not None]
        if first:
            self.node.event("servo_off", "controller stopped, servo power off"
                            + (f" (refused: {bad})" if bad else ""))
        return {"ok": not bad, "servo_on": False, "errors": bad}

    def parameters(self, msg: dict) -> dict:
        """Change controller parameters task: new parameters of the running
        law (``{"command": "parameters", NAME: value, ...}`` or ``"params":
        {...}``; PI: K_P, K_I, limit; impedance: m, b, k, b_z, adaptation,
        threshold_N, ... - docs/impedance.md), effective from the next
        cycle. Validated first: a bad one is refused with the reason and
        changes nothing."""
        req = convert(msg, ParametersRequest)
        settings = dict(req.params) if req.params is not None else {
            k: v for k, v in msg.items() if k not in ("command", "law")}
        with self._lock:
            law = self.cycle.law
            wanted = req.law
            if wanted is not None and wanted != law.name:
                raise UserError(f"parameters for the {wanted!r} law: the running law is "
                                f"{law.name!r}")
            if "period_ms" in settings:
                period = settings.pop("period_ms")
                if isinstance(period, bool) or not isinstance(period, (int, float)) \
                        or abs(float(period) - self.config.controller_period_ms) > 1e-9:
                    raise UserError(f"parameters: period_ms = {period!r}: the controller period "
                                    f"of a running process is fixed at "
                                    f"{self.config.controller_period_ms} ms (its task period)")
            p = law_parameters(law.name, self.period_s, settings, base=law.parameters)
            self.cycle.request_parameters(p)
        return {"ok": True, "law": law.name, "parameters": describe_parameters(p)}

    def controller(self, msg: dict) -> dict:
        """Switch controller task: ``{"command": "controller", "name": "pi" |
        "impedance", "params": {NAME: value}, "at_ms": T, "bias": false}``.
        The law is built and its parameters checked now (refused naming a
        bad one, nothing changes); from the first cycle at or after ``at_ms``
        (default: the next) its devices open, then the switch controller
        holds the arm and starts the new law bumpless."""
        req = convert(msg, ControllerRequest)
        name, at_ms, bias = req.name, req.at_ms, req.bias
        law = self._build_law(name, dict(req.params or {}))    # outside the lock: takes a while
        with self._lock:
            busy = self._switch_req is not None or self.cycle.switch.pending is not None \
                or self.cycle.switch.holding
            if busy:
                raise UserError("a controller switch is already in progress")
            self._switch_req = {"law": law, "at_ms": at_ms, "bias": bias, "stage": "due",
                                "opened": []}
        return {"ok": True, "switching_to": name, "at_ms": at_ms,
                "parameters": describe_parameters(law.parameters)}

    def status(self) -> dict:
        c = self.cycle
        return {"cycles": c.cycles, "stale_setpoints": c.buffer.stale_count,
                "fresh_setpoints": c.buffer.fresh_count, "overwritten": c.buffer.overwritten,
                "refused_setpoints": self.refused, "controller_mode": c.mode.value,
                "homed": [bool(h) for h in c.angles.homed],
                "lost_transactions": c.lost_transactions,
                "faults": [f"{r.t_ms} ms: {r.fault.label} ({r.detail})" for r in c.faults.history],
                "planner_alive": self.planner_alive, "servo_stopped": self.stopped,
                "law": c.law.name, "law_parameters": describe_parameters(c.law.parameters),
                "switching": None if self._switch_req is None else {
                    "to": self._switch_req["law"].name, "stage": self._switch_req["stage"],
                    "at_ms": self._switch_req["at_ms"]},
                "switches": self.switches, "devices_opened": sorted(self._opened),
                "force_samples": self.force_area.samples, "force_refused": self.force_refused,
                "register_exchanges": self._exchange_stats()}

    def _exchange_stats(self) -> dict:
        """The register protocol's round trips (not the process image's accesses)."""
        t = self.client.transport
        st = getattr(getattr(t, "inner", t), "stats", None)
        return {} if st is None else {"exchanges": st.exchanges,
                                      "exchange_s": round(st.exchange_s, 4)}

    def close(self) -> None:
        try:
            if not self.stopped:
                # the hardware may be gone already: do not wait a lockstep timeout
                transport = self.client.transport
                transport.timeout_s = min(getattr(transport, "timeout_s", 0.5), 0.5)
                self.servo_off()
        except Exception as exc:  # noqa: BLE001 - the hardware may be gone already
            _log.info("servo power not switched off at close (%s: %s)", type(exc).__name__, exc)
        self.client.close()


def main(config: RunConfig) -> int:
    """The CPU_2 process of a run."""
    node = Node("cpu2", config)
    try:
        Cpu2Process(node)
    except Exception:
        node.close()
        raise
    return node.serve()
