"""What a fault scenario's recording shows, and whether that passes.

Measures (all virtual time, from the recording; docs/fault_scenarios.md):

- **onset**: when the fault began - an emulator fault's start time; for a
  killed or stalled process its last sign of life (CPU_2: its last control
  cycle, i.e. its last watchdog reload; CPU_1: its last setpoint); for a
  planner request, when it was made;
- **detection**: the first evidence of the kind the scenario names:
  ``watchdog`` (the hardware cut servo power on expiry: its exact time),
  ``controller`` (CPU_2 latched a fatal error), ``planner_lost`` (CPU_2
  noticed CPU_1 gone), ``stale`` (a cycle without a new setpoint),
  ``measurement`` (the energy measurement flagged an A/D channel),
  ``refused`` (the request was refused), ``lost_transactions`` (lost
  register accesses were counted; no time);
- **safe state**: ``servo_off`` (relays open or power cut: the earlier of
  CPU_2's first cycle with servo off and the hardware's power-off),
  ``hold`` (CPU_2 holds the last setpoint), ``running`` (control goes on);
- **motion after**: the largest change of the named joints' angles (plant
  truth) from the safe state (plus ``motion_settle_ms``) to the end (or the
  acknowledge);
- **records lost**: messages missing from the recording (gaps in the
  sequence numbers of its streams).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Check", "Measures", "judge", "measures_of"]


@dataclass
class Check:
    name: str
    passed: bool
    detail: str

    def as_dict(self) -> dict:
        return {"name": self.name, "passed": self.passed, "detail": self.detail}


@dataclass
class Measures:
    onset_ms: float | None
    detected: bool
    detected_at_ms: float | None
    detection_ms: float | None
    safe_at_ms: float | None
    safe_state_ms: float | None
    motion_after_rad: float | None
    records_lost: int
    details: dict = field(default_factory=dict)


def _events(data, process=None, kind=None) -> list[dict]:
    return [e for e in data.events
            if (process is None or e.get("process") == process)
            and (kind is None or e.get("kind") == kind)]


def _onset(scenario, data, log) -> float | None:
    inj = scenario.onset
    if inj.action in ("fault", "input", "delay"):
        return float(inj.at_ms)
    if inj.action in ("kill", "stop"):
        if inj.process == "cpu2" and len(data.cycles.t_ms):
            return float(data.cycles.t_ms[-1])
        if inj.process == "cpu1" and len(data.sent_t_ms):
            return float(data.sent_t_ms[-1])
        if inj.process == "cpu0" and len(data.samples.t_ms):
            return float(data.samples.t_ms[-1])
    for entry in log:
        if entry.get("at_ms") == inj.at_ms and entry.get("t_ms") is not None:
            return float(entry["t_ms"])
    return None


def _detection(scenario, data, log, onset, stats, measurement) -> tuple[bool, float | None, dict]:
    by = scenario.expect.get("detected_by")
    info: dict = {}
    if by is None or onset is None:
        return False, None, info
    if by == "watchdog":
        for e in _events(data, "hardware", "power"):
            if not e.get("servo_powered") and "watchdog" in e.get("text", "") \
                    and e.get("cut_at_ms", e["t_ms"]) >= onset:
                return True, float(e.get("cut_at_ms", e["t_ms"])), info
    elif by == "controller":
        want = scenario.expect.get("fault")
        for e in _events(data, "cpu2", "fault"):
            t = e.get("fault_t_ms", e["t_ms"])
            if t >= onset and (want is None or e.get("fault") == want):
                info["fault"] = e.get("fault")
                info["fault_text"] = e.get("text")
                return True, float(t), info
    elif by == "planner_lost":
        for e in _events(data, "cpu2", "planner_lost"):
            if e["t_ms"] >= onset:
                return True, float(e["t_ms"]), info
    elif by == "stale":
        t, s = data.cycles.t_ms, data.stale
        after = np.nonzero(t >= onset)[0]
        for k in after:
            if k > 0 and s[k] > s[k - 1]:
                return True, float(t[k]), info
    elif by == "measurement" and measurement is not None:
        bad = [c for c in measurement.channels if not c.plausible]
        info["flagged_channels"] = [c.channel for c in bad]
        info["flag_reasons"] = {c.channel: c.reason for c in bad}
        times = [c.first_bad_ms for c in bad if c.first_bad_ms is not None]
        if bad:
            return True, float(min(times)) if times else None, info
    elif by == "refused":
        for entry in log:
            if entry.get("action") == "planner" and entry.get("reply", {}).get("ok") is False:
                info["refusal"] = entry["reply"].get("error", "")
                return True, float(entry["t_ms"]), info
    elif by == "lost_transactions":
        lost = stats.get("dropped_requests", 0)
        return lost > 0, None, info
    return False, None, info


def _safe_state(scenario, data, onset) -> float | None:
    kind = scenario.expect.get("safe_state")
    if kind is None or onset is None:
        return None
    if kind == "servo_off":
        times = []
        t, on = data.cycles.t_ms, data.cycles.servo_on
        off = np.nonzero((t >= onset) & ~on)[0]
        if len(off):
            times.append(float(t[off[0]]))
        for e in _events(data, "hardware", "power"):
            te = e.get("cut_at_ms", e["t_ms"])
            if not e.get("servo_powered") and te >= onset:
                times.append(float(te))
                break
        return min(times) if times else None
    if kind == "hold":
        for e in _events(data, "cpu2", "planner_lost"):
            if e["t_ms"] >= onset:
                return float(e["t_ms"])
        return None
    return None


def _window_end(scenario, data) -> float:
    ack = scenario.expect.get("latched_until_ack_ms")
    end = float(data.plant["t_ms"][-1]) if len(data.plant["t_ms"]) else 0.0
    return min(end, float(ack)) if ack is not None else end


def _motion_after(scenario, data, t_from) -> float | None:
    if t_from is None or not len(data.plant["t_ms"]):
        return None
    joints = [j - 1 for j in scenario.expect.get("motion_joints", [1, 2, 3])]
    settle = scenario.expect.get("motion_settle_ms", 0)
    t = data.plant["t_ms"]
    end = _window_end(scenario, data)
    sel = np.nonzero((t >= t_from + settle) & (t <= end))[0]
    if not len(sel):
        return None
    q = data.plant["q"][sel][:, joints]
    return float(np.abs(q - q[0]).max())


def measures_of(scenario, data, log, stats, measurement=None) -> Measures:
    """The measures of a scenario's run (see the module text)."""
    onset = _onset(scenario, data, log)
    detected, t_det, info = _detection(scenario, data, log, onset, stats, measurement)
    t_safe = _safe_state(scenario, data, onset)
    motion_from = t_safe if t_safe is not None else (t_det if t_det is not None else onset)
    if scenario.expect.get("safe_state") == "running":
        motion_from = None
    details = dict(info)
    details.update({k: v for k, v in stats.items()})
    t = data.cycles.t_ms
    if onset is not None and len(t):
        after = t >= onset
        details["cycles_after_onset"] = int(after.sum())
        if after.any():
            k0 = int(np.argmax(after))
            details["stale_after_onset"] = int(data.stale[-1] - (data.stale[k0 - 1] if k0 else 0))
            details["faults_after_onset"] = int(np.bitwise_or.reduce(data.faults[after]))
    if len(t):
        details["servo_on_at_end"] = bool(data.cycles.servo_on[-1])
        err = data.setpoint - data.cycles.q
        running = np.asarray([m == "running" for m in data.mode])
        if running.any():
            details["tracking_max_rad"] = float(np.abs(err[running]).max())
    return Measures(
        onset_ms=onset, detected=detected, detected_at_ms=t_det,
        detection_ms=None if t_det is None or onset is None else t_det - onset,
        safe_at_ms=t_safe,
        safe_state_ms=None if t_safe is None or onset is None else t_safe - onset,
        motion_after_rad=_motion_after(scenario, data, motion_from) if motion_from is not None
        else None,
        records_lost=int(data.seq_gaps) + (0 if data.complete else 1), details=details)


def judge(scenario, data, m: Measures) -> list[Check]:
    """The checks the scenario's [expect] table asks for."""
    ex = scenario.expect
    checks: list[Check] = []

    def add(name, ok, detail):
        checks.append(Check(name, bool(ok), detail))

    if "detected_by" in ex:
        add("detected", m.detected == ex.get("detected", True),
            f"detected by {ex['detected_by']}: {m.detected}"
            + ("" if m.detected_at_ms is None else f" at {m.detected_at_ms:g} ms"))
    if "detection_ms" in ex:
        lo, hi = ex["detection_ms"]
        ok = m.detection_ms is not None and lo <= m.detection_ms <= hi
        add("detection_ms", ok, f"{m.detection_ms} ms after the onset (allowed {lo:g}..{hi:g})")
    if "safe_state" in ex and ex["safe_state"] != "running":
        add("safe_state", m.safe_at_ms is not None,
            f"{ex['safe_state']} " + ("never reached" if m.safe_at_ms is None
                                      else f"at {m.safe_at_ms:g} ms"))
    if "safe_state_ms_max" in ex:
        ok = m.safe_state_ms is not None and m.safe_state_ms <= ex["safe_state_ms_max"]
        add("safe_state_ms", ok, f"{m.safe_state_ms} ms (at most {ex['safe_state_ms_max']:g})")
    if "motion_after_rad_max" in ex:
        ok = m.motion_after_rad is not None and m.motion_after_rad < ex["motion_after_rad_max"]
        joints = ex.get("motion_joints", [1, 2, 3])
        add("motion_after_rad", ok, f"joints {joints} moved {m.motion_after_rad} rad "
            f"(less than {ex['motion_after_rad_max']:g})")
    if ex.get("safe_state") == "running":
        faults = m.details.get("faults_after_onset", 0)
        on = m.details.get("servo_on_at_end", False)
        add("control_continues", faults == 0 and on,
            f"faults latched after the onset: {faults}, servo on at the end: {on}")
    if "servo_on_at_end" in ex:
        on = m.details.get("servo_on_at_end")
        add("servo_on_at_end", on == ex["servo_on_at_end"], f"servo on at the end: {on}")
    if "fault" in ex and ex.get("detected_by") != "controller":
        labels = [e.get("fault") for e in data.events if e.get("kind") == "fault"]
        add("fault", ex["fault"] in labels, f"faults reported: {labels}")
    if "latched_until_ack_ms" in ex and m.detected_at_ms is not None:
        ack = ex["latched_until_ack_ms"]
        t, on = data.cycles.t_ms, data.cycles.servo_on
        before = (t > m.detected_at_ms) & (t < ack)
        after = t >= ack
        held_off = before.any() and not on[before].any()
        back = after.any() and bool(on[after][-1])
        add("latched_until_ack", held_off and back,
            f"servo off until the acknowledge at {ack} ms: {held_off}; on again after it: {back}")
    if ex.get("brakes_engaged") and m.safe_at_ms is not None:
        t = data.plant["t_ms"]
        end = _window_end(scenario, data)
        sel = (t > m.safe_at_ms) & (t < end)
        ok = sel.any() and bool(data.plant["brake_engaged"][sel].all()) \
            and not data.plant["servo_powered"][sel].any()
        add("brakes_engaged", ok, f"after the safe state: servo unpowered and brakes on in "
            f"{int(sel.sum())} plant samples: {ok}")
    if "lost_transactions_min" in ex:
        lost = m.details.get("dropped_requests", 0)
        seen = m.details.get("lost_transactions")
        add("lost_transactions", lost >= ex["lost_transactions_min"],
            f"{lost} request frames dropped on the bus, {seen} lost accesses counted by CPU_2 "
            f"(at least {ex['lost_transactions_min']})")
    if "flagged_channels" in ex:
        got = sorted(m.details.get("flagged_channels", []))
        add("flagged_channels", got == sorted(ex["flagged_channels"]),
            f"flagged {got}, expected {sorted(ex['flagged_channels'])}")
    if ex.get("stale_every_cycle_after") and m.detected_at_ms is not None:
        t = data.cycles.t_ms
        k = np.nonzero(t > m.detected_at_ms)[0]
        ok = len(k) > 0 and bool(np.all(np.diff(data.stale[k[0] - 1:]) == 1)) \
            and not data.fresh[k].any()
        add("stale_every_cycle_after", ok, f"all {len(k)} cycles after detection reused the last "
            f"setpoint and counted it stale: {ok}")
    if "stale_min" in ex:
        s = m.details.get("stale_after_onset", 0)
        add("stale_min", s >= ex["stale_min"], f"{s} stale setpoints after the onset "
            f"(at least {ex['stale_min']})")
    if "tracking_max_rad_max" in ex:
        e = m.details.get("tracking_max_rad")
        add("tracking", e is not None and e < ex["tracking_max_rad_max"],
            f"largest tracking error while running {e} rad (less than {ex['tracking_max_rad_max']:g})")
    if ex.get("setpoint_unchanged") and m.detected_at_ms is not None:
        t = data.cycles.t_ms
        before = np.nonzero(t <= m.detected_at_ms)[0]
        after = np.nonzero(t > m.detected_at_ms)[0]
        ok = len(before) > 0 and len(after) > 0 and bool(
            np.all(data.setpoint[after] == data.setpoint[before[-1]]))
        add("setpoint_unchanged", ok, f"the {len(after)} cycles after it applied the setpoint "
            f"held before: {ok}")
    if "refusal_mentions" in ex:
        text = m.details.get("refusal", "")
        add("refusal", ex["refusal_mentions"] in text, f"refusal: {text!r}")
    add("records_lost", m.records_lost <= ex.get("records_lost_max", 0),
        f"{m.records_lost} messages missing from the recording")
    return checks
