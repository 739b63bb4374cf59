"""The CPU_2 process: the controller of :mod:`controller.control_cycle` (PI
or any registered law) every controller period, talking to the hardware
process through the register protocol over the Zenoh CAN bus, fed by the
setpoint buffer from CPU_1's setpoints and returning its state.

- buffer task: every setpoint sample goes into the
  :class:`~controller.setpoint_buffer.SetpointBuffer` (a refused one - not
  finite, beyond a joint limit - is reported and changes nothing); the
  controller never waits for one;
- controller task: one control cycle per period, stamped with the 1 ms time
  stamp; its state is published on ``cpu2/state``, new faults and the master
  task's operator messages as events;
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

from controller.runtime.node import Node
from controller.runtime.pacing import Task
from controller.runtime.run_config import RunConfig
from v15hil.errors import UserError

__all__ = ["Cpu2Process", "main"]

MAX_REFUSAL_EVENTS = 20   # a flood of bad setpoints is counted, not all reported


class Cpu2Process:
    def __init__(self, node: Node) -> None:
        from controller.control_cycle import ControlCycle
        from controller.law import make_law
        from controller.master import OperatorMessages
        from io_emulator.client import RegisterClient
        from io_emulator.transports.can_bus import CanTransport
        from io_emulator.transports.zenoh_can import ZenohCanBus

        self.node = node
        cfg = self.config = node.config
        lay = node.layout
        bus = ZenohCanBus(channel=lay.can_channel("cpu2"), connect=[cfg.ports.can("cpu2")])
        self.client = RegisterClient(CanTransport(bus, timeout_s=cfg.can_timeout_s, own_bus=True))
        try:
            self.client.wait_ready(timeout_s=60.0)
            law = make_law(cfg.controller, cfg.robot, self._law_parameters())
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
        node.subscribe(lay.setpoint, self.on_setpoint, consumed=True)
        node.on_lost(self._on_lost)
        node.on_back(self._on_back)
        node.on_control("servo_off", self.servo_off)
        node.on_control("parameters", self.parameters)
        node.on_control("status", lambda msg: self.status())
        node.add_stats(self.status)
        node.add_task(Task("cpu2.control", cfg.controller_period_ms, self.tick,
                           phase_ms=cfg.controller_phase))
        node.at_close(self.close)

    def _law_parameters(self):
        if self.config.controller == "pi":
            from controller.pi_law import PiGains

            return PiGains(period=self.config.controller_period_ms / 1000.0)
        return None

    # ---- the buffer task ----

    def on_setpoint(self, msg: dict) -> None:
        d = self._delay
        t = msg.get("t_ms", 0)
        if d and t >= d.get("start_ms", 0) and (d.get("duration_ms") is None
                                                or t < d.get("start_ms", 0) + d["duration_ms"]):
            due = t + int(d.get("delay_ms", 0)) + int(self._delay_rng.integers(
                0, int(d.get("jitter_ms", 0)) + 1))
            with self._lock:
                last = self._delayed[-1][0] if self._delayed else due
                self._delayed.append((max(due, last), msg))
            return
        self._put(msg)

    def _put(self, msg: dict) -> None:
        try:
            self.cycle.buffer.put(msg.get("q"))
        except UserError as exc:
            self.refused += 1
            if self.refused <= MAX_REFUSAL_EVENTS:
                self.node.event("refused", f"setpoint refused: {exc}", setpoint_seq=msg.get("seq"))

    def _on_lost(self, process: str) -> None:
        if process == "cpu1":
            self._planner_lost = True     # acted on by the next cycle (no lock in a zenoh thread)

    def _on_back(self, process: str) -> None:
        if process == "cpu1":
            self.planner_alive = True
            self.node.event("planner_back", "cpu1 (path planner) is back: following its setpoints")

    # ---- the controller task ----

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
            r = cycle.step(self.node.time.now_ms())
            stale = cycle.buffer.stale_count
        self.state_pub.put({
            "t_ms": r.t_ms, "cycle": cycle.cycles, "q": r.q, "setpoint": r.setpoint,
            "fresh": r.fresh, "servo_counts": r.servo_counts, "servo_on": r.servo_on,
            "faults": r.faults, "mode": r.mode.value, "stale": stale,
            "planner_alive": self.planner_alive,
        })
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
        from io_emulator import addresses as A
        from io_emulator.registers import BusError

        with self._lock:
            first = not self.stopped
            self.stopped = True
            ops = [("w", A.SERVO_DRIVER[j], 16, 0) for j in range(3)]
            ops += [("w", A.SERVO_ENABLE_CARD0, 8, 0), ("w", A.SERVO_ENABLE_CARD1, 8, 0)]
            results = self.client.transact(ops)
        bad = [str(r) for r in results if isinstance(r, BusError)]
        if first:
            self.node.event("servo_off", "controller stopped, servo power off"
                            + (f" (refused: {bad})" if bad else ""))
        return {"ok": not bad, "servo_on": False, "errors": bad}

    def parameters(self, msg: dict) -> dict:
        """Change controller parameters task: new PI gains / period (from the
        next cycle; refused with the reason, nothing changed)."""
        from controller.pi_law import PiGains

        if self.cycle.law.name != "pi":
            raise UserError(f"parameters: only the PI law takes gains (running {self.cycle.law.name})")
        g = self.cycle.law.parameters
        gains = PiGains(K_P=msg.get("K_P", g.K_P), K_I=msg.get("K_I", g.K_I),
                        period=msg.get("period_ms", g.period * 1000.0) / 1000.0,
                        limit=msg.get("limit", g.limit), integral=g.integral)
        with self._lock:
            if abs(gains.period * 1000.0 - self.config.controller_period_ms) > 1e-9:
                raise UserError("parameters: the controller period of a running process is fixed "
                                f"at {self.config.controller_period_ms} ms (its task period)")
            self.cycle.request_parameters(gains)
        return {"ok": True, "K_P": np.asarray(gains.K_P, float), "K_I": np.asarray(gains.K_I, float)}

    def status(self) -> dict:
        c = self.cycle
        return {"cycles": c.cycles, "stale_setpoints": c.buffer.stale_count,
                "fresh_setpoints": c.buffer.fresh_count, "overwritten": c.buffer.overwritten,
                "refused_setpoints": self.refused, "controller_mode": c.mode.value,
                "lost_transactions": c.lost_transactions,
                "faults": [f"{r.t_ms} ms: {r.fault.label} ({r.detail})" for r in c.faults.history],
                "planner_alive": self.planner_alive, "servo_stopped": self.stopped}

    def close(self) -> None:
        try:
            if not self.stopped:
                # the hardware may be gone already: do not wait a lockstep timeout
                transport = self.client.transport
                transport.timeout_s = min(getattr(transport, "timeout_s", 0.5), 0.5)
                self.servo_off()
        except Exception:  # noqa: BLE001 - the hardware may be gone already
            pass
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
