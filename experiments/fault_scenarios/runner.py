"""Runs a fault scenario: the four processes of ``v15 run`` (lockstep unless
the scenario says otherwise), the scenario's injections at their virtual
times, then its criteria on the recording.

- emulator faults and binary inputs go into the run's fault configuration
  with their start times: they happen at exactly that virtual time;
- ``kill`` (SIGKILL) and ``stop`` (SIGSTOP) are sent by pid once the run's
  time stamp reaches ``at_ms`` (the process dies or stalls a little later -
  the criteria measure from its last sign of life). A stalled process is
  killed at the end of the run, never resumed (its half-done cycle must not
  act on the hardware later); in lockstep the clock waits ``task_timeout_s``
  for it, then goes on without its tasks;
- ``planner``: the operator's request to CPU_1's user task (switch
  planner), answered at once (a refusal names what is wrong).

Every injection is also written to the recording (topic
``<prefix>/scenario/events``), which is kept: ``<out>/<name>.mcap``
(``v15 export`` reads it).
"""

from __future__ import annotations

import json
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from controller.setpoint_file import write_setpoints
from experiments.fault_scenarios.criteria import Check, Measures, judge, measures_of
from experiments.fault_scenarios.scenario import Scenario
from planner.validation.measurement import measure
from planner.validation.run_data import from_recording
from robot_model.parameters import load_robot
from runtime.run_config import Ports, RunConfig
from runtime.zenoh_layout import encode
from station.recording.mcap_reader import read_recording
from station.run import start_on_free_ports
from v15base import log
from v15base.errors import UserError
from v15base.json_text import plain

__all__ = ["ScenarioResult", "run_scenario", "write_move"]

_log = log.logger("experiments")

PREFIX = "v15"
PERIOD_MS = 10


@dataclass
class ScenarioResult:
    scenario: Scenario
    measures: Measures | None
    checks: list[Check]
    recording: str
    wall_s: float
    log: list[dict] = field(default_factory=list)
    error: str | None = None

    @property
    def passed(self) -> bool:
        return self.error is None and bool(self.checks) and all(c.passed for c in self.checks)

    def as_dict(self) -> dict:
        m = self.measures

        def r(x, nd=3):
            return None if x is None else round(float(x), nd)

        return {
            "name": self.scenario.name,
            "passed": self.passed,
            "detected": bool(m.detected) if m else False,
            "detection_ms": r(m.detection_ms) if m else None,
            "safe_state_ms": r(m.safe_state_ms) if m else None,
            "motion_after_rad": r(m.motion_after_rad, 9) if m else None,
            "records_lost": m.records_lost if m else None,
            "expected": self.scenario.expected,
            "onset_ms": r(m.onset_ms) if m else None,
            "checks": [c.as_dict() for c in self.checks],
            "details": _plain(m.details) if m else {},
            "injections": self.log,
            "recording": self.recording,
            "wall_s": round(self.wall_s, 2),
            "error": self.error,
        }


def _plain(x):
    return plain(x)


def write_move(path: Path, dq, seconds: float, hold_s: float, robot: str = "v15") -> Path:
    """A smooth move (cosine blend) of ``dq`` rad from the pick-and-place
    start in ``seconds``, then ``hold_s`` holding: a setpoint file."""
    q0 = np.asarray(load_robot(robot).postures["pick_place_start"], float)
    n = int(round((seconds + hold_s) * 1000 / PERIOD_MS)) + 1
    t = np.arange(n) * PERIOD_MS / 1000.0
    s = np.clip(t / seconds, 0.0, 1.0)
    q = q0 + (0.5 - 0.5 * np.cos(np.pi * s))[:, None] * np.asarray(dq, float)
    write_setpoints(path, t, q, header={"robot": robot, "period_s": PERIOD_MS / 1000.0,
                                        "created_by": "fault scenario move"})
    return path


def run_config(scenario: Scenario, out_dir: Path):
    """The RunConfig of a scenario (a generated move is written to out_dir)."""
    run = scenario.run
    setpoints = None
    if "move" in run:
        m = run["move"]
        setpoints = str(write_move(out_dir / f"{scenario.name}-move.sp", m["dq"], m["seconds"],
                                   m["hold_s"]))
    elif "setpoints" in run:
        setpoints = str(scenario.resolve(run["setpoints"]))
    faults = [dict(i.fault) for i in scenario.injections if i.action in ("fault", "input")]
    fields = dict(
        ports=Ports.free(), mode=run["mode"], prefix=PREFIX, seed=run["seed"],
        duration_s=run["duration_s"], planner=run["planner"],
        planner_params=dict(run["planner_params"]), setpoints=setpoints, faults=faults,
        controller_phase_ms=run.get("controller_phase_ms", PERIOD_MS // 2),
        loopread=tuple(run.get("loopread", ["motor"])),
        setpoint_delay=next((dict(i.delay) for i in scenario.injections if i.action == "delay"),
                            {}),
    )
    for key in ("task_timeout_s", "can_timeout_ms", "loop_period_ms"):
        if key in run:
            fields[key] = run[key]
    return RunConfig(**fields)


class _Recorder:
    """The scenario's own events, written into the run's recording."""

    def __init__(self, run) -> None:
        self.run = run
        self.seq = 0
        self.topic = f"{run.layout.prefix}/scenario/events"

    def write(self, msg: dict) -> None:
        self.seq += 1
        msg = dict(msg, seq=self.seq)
        w = self.run.writer
        if w is not None and not w.closed:
            w.write(self.topic, msg.get("t_ms", 0), self.seq, encode(msg))


def _act(run, inj, scenario, events: _Recorder, stopped: list[str]) -> dict:
    entry = {"at_ms": inj.at_ms, "action": inj.action, "t_ms": run.t_ms}
    if inj.action in ("kill", "stop"):
        sig = signal.SIGKILL if inj.action == "kill" else signal.SIGSTOP
        pid = run.supervisor.pid(inj.process)
        run.kill(inj.process, sig)
        if inj.action == "stop":
            stopped.append(inj.process)
        entry.update(process=inj.process, pid=pid, signal=sig.name)
        text = f"{sig.name} sent to {inj.process} (pid {pid})"
    else:
        p = inj.planner
        msg = {"command": "planner", "name": p["name"], "params": p.get("params", {})}
        if "setpoints" in p:
            msg["setpoints"] = str(scenario.resolve(p["setpoints"]))
        try:
            reply = run.ask(run.layout.user, msg, timeout_s=10.0)
        except UserError as exc:
            reply = {"ok": False, "error": str(exc)}
        entry.update(request=msg, reply=reply)
        text = (f"operator: switch planner to {p['name']}: "
                + ("accepted" if reply.get("ok") else f"refused: {reply.get('error')}"))
    entry["text"] = text
    events.write({"t_ms": entry["t_ms"], "process": "scenario", "kind": "inject", **entry})
    return entry


def _stats(run) -> dict:
    """Counts the processes keep: register requests the hardware's CAN
    servers dropped, accesses CPU_2 counted as lost."""
    out = {}
    try:
        hw = run.ask(run.layout.control("hardware"), {"command": "stats"}, timeout_s=5.0)
        can = hw.get("can", {})
        out["dropped_requests"] = int(sum(v.get("dropped", 0) for v in can.values()))
        out["dropped_requests_cpu2"] = int(can.get("cpu2", {}).get("dropped", 0))
        out["requests_cpu2"] = int(can.get("cpu2", {}).get("requests", 0))
    except UserError as exc:      # the hardware gone: its counts are missing from the result
        _log.info("the hardware's bus counts not read: %s", exc)
    if "cpu2" in run.alive:
        try:
            st = run.ask(run.layout.control("cpu2"), {"command": "stats"}, timeout_s=5.0)
            if "lost_transactions" in st:
                out["lost_transactions"] = int(st["lost_transactions"])
            out["stale_setpoints"] = int(st.get("stale_setpoints", 0))
        except UserError as exc:  # CPU_2 gone: its counts are missing from the result
            _log.info("CPU_2's counts not read: %s", exc)
    return out


def run_scenario(scenario: Scenario, out_dir, progress: Callable[[str], None] | None = None,
                 overwrite: bool = True) -> ScenarioResult:
    """Run one scenario; its recording goes to ``out_dir/<name>.mcap``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    record = out / f"{scenario.name}.mcap"
    t0 = time.perf_counter()
    cfg = run_config(scenario, out)
    log: list[dict] = []
    stopped: list[str] = []
    stats: dict = {}
    actions = sorted((i for i in scenario.injections if i.action in ("kill", "stop", "planner")),
                     key=lambda i: i.at_ms)
    run = start_on_free_ports(cfg, record, overwrite=overwrite)
    try:
        events = _Recorder(run)
        for i in scenario.injections:
            if i.action in ("fault", "input", "delay"):
                what = i.fault if i.delay is None else i.delay
                events.write({"t_ms": i.at_ms, "process": "scenario", "kind": "inject",
                              "action": i.action, "at_ms": i.at_ms, "config": what,
                              "text": f"{i.action} configured: {json.dumps(what)}"})
                log.append({"at_ms": i.at_ms, "action": i.action, "t_ms": i.at_ms,
                            "config": what})
        shown = -1.0
        while not run.finished():
            while actions and run.t_ms >= actions[0].at_ms:
                log.append(_act(run, actions.pop(0), scenario, events, stopped))
            if progress is not None and time.perf_counter() - shown > 1.0:
                shown = time.perf_counter()
                progress(f"{scenario.name}: t = {run.t_ms / 1000.0:.2f} / "
                         f"{cfg.duration_s:g} s")
            time.sleep(0.002)
        for inj in actions:
            log.append({"at_ms": inj.at_ms, "action": inj.action, "t_ms": None,
                        "text": "not performed: the run ended first"})
        for name in stopped:             # a stalled process never resumes
            run.kill(name, signal.SIGKILL)
        deadline = time.monotonic() + 5.0
        while any(n in run.alive for n in stopped) and time.monotonic() < deadline:
            time.sleep(0.02)
        stats = _stats(run)
        run.stop()
    finally:
        run.close()
    rec = read_recording(record)
    data = from_recording(rec)
    measurement = None
    if scenario.expect.get("detected_by") == "measurement" or "flagged_channels" in scenario.expect:
        measurement = measure(data.samples, data.cycles)
    m = measures_of(scenario, data, log, stats, measurement)
    checks = judge(scenario, data, m)
    return ScenarioResult(scenario, m, checks, str(record), time.perf_counter() - t0, log)
