"""Fault scenarios as declarative files (docs/fault_scenarios.md): what to
run, what to do to it and when, and what must happen.

A scenario is a TOML file with three tables and a list::

    [scenario]   name, description, expected (the reaction, in words)
    [run]        the run: duration_s, planner (hold | sinewave | file),
                 planner_params, move (a generated setpoint file) or
                 setpoints (a file), and run options
    [[inject]]   at_ms, action = fault | input | kill | stop | planner, ...
    [expect]     the pass criteria

Every field is checked when the file is read; an error names the file, the
table and the field (``cpu2-killed.toml: [[inject]] #1: process: 'cpu9' is
not one of ...``) and nothing runs.

>>> s = parse_scenario({"scenario": {"name": "x"}, "run": {"duration_s": 1.0},
...                     "inject": [{"at_ms": 500, "action": "kill", "process": "cpu1"}],
...                     "expect": {"detected_by": "planner_lost"}}, "x.toml")
>>> s.name, s.injections[0].process, s.expect["detected_by"]
('x', 'cpu1', 'planner_lost')
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from io_emulator.fault_injection import FaultSpec
from v15base.errors import UserError
from v15base.text_file import parse_toml, read_text_file
from v15base.toml_fields import Fields

__all__ = ["ACTIONS", "CATALOGUE", "DETECTORS", "Injection", "SAFE_STATES", "Scenario",
           "ScenarioError", "catalogue_names", "find_scenarios", "load_scenario", "parse_scenario"]

ACTIONS = ("fault", "input", "kill", "stop", "planner", "delay")
PROCESSES = ("cpu0", "cpu1", "cpu2")
DETECTORS = ("watchdog", "controller", "planner_lost", "stale", "measurement", "refused",
             "lost_transactions")
SAFE_STATES = ("servo_off", "hold", "running")
PLANNERS = ("hold", "sinewave", "file")
CATALOGUE = Path(__file__).with_name("catalogue")


class ScenarioError(UserError, ValueError):
    """A scenario file is malformed; the message names the file and field."""


def _table(source: str, where: str, table) -> Fields:
    """One table of a scenario file; errors name ``source: where: key``."""
    return Fields(source, table, where, ScenarioError)


@dataclass(frozen=True)
class Injection:
    """One thing done to the run at ``at_ms`` of virtual time."""

    at_ms: int
    action: str
    process: str | None = None     # kill, stop
    fault: dict | None = None      # fault (an emulator fault snippet), input
    planner: dict | None = None    # planner: {"name", "params", "setpoints"}
    delay: dict | None = None      # delay: {"delay_ms", "jitter_ms", "start_ms"[, "duration_ms"]}


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    expected: str
    source: str
    run: dict
    injections: tuple[Injection, ...]
    expect: dict
    folder: Path = field(default=Path("."))

    @property
    def onset(self) -> Injection:
        """The injection the reaction is measured from (the first)."""
        return min(self.injections, key=lambda i: i.at_ms)

    def resolve(self, path: str) -> Path:
        """A path of the scenario file, relative to its folder."""
        p = Path(path)
        return p if p.is_absolute() else self.folder / p


def _run_table(src: str, t: Fields) -> dict:
    run = {"duration_s": t.number("duration_s", minimum=0.05, maximum=120.0),
           "planner": t.string("planner", "hold", PLANNERS),
           "mode": t.string("mode", "lockstep", ("lockstep", "realtime")),
           "seed": t.integer("seed", 0, minimum=0)}
    params = t.get("planner_params", {})
    if not isinstance(params, dict):
        t.fail("planner_params", "expected a table")
    run["planner_params"] = params
    if t.has("move"):
        m = _table(src, "[run.move]", t.get("move"))
        run["move"] = {"dq": m.numbers("dq", 3), "seconds": m.number("seconds", minimum=0.01),
                       "hold_s": m.number("hold_s", 0.5, minimum=0.0)}
        m.done()
    if t.has("setpoints"):
        run["setpoints"] = t.string("setpoints")
    if run["planner"] == "file" and "move" not in run and "setpoints" not in run:
        t.fail("planner", "the file planner needs [run.move] or run.setpoints")
    if "move" in run and "setpoints" in run:
        t.fail("move", "give [run.move] or setpoints, not both")
    for key in ("controller_phase_ms", "can_timeout_ms", "loop_period_ms"):
        if t.has(key):
            run[key] = t.integer(key, minimum=0 if key == "controller_phase_ms" else 1)
    if t.has("task_timeout_s"):
        run["task_timeout_s"] = t.number("task_timeout_s", minimum=0.1)
    if t.has("loopread"):
        lr = t.get("loopread")
        if not isinstance(lr, list) or not all(x in ("rti600", "motor", "hand", "force")
                                               for x in lr):
            t.fail("loopread", f"expected a list of CPU_0 devices, got {lr!r}")
        run["loopread"] = list(lr)
    t.done()
    return run


def _injection(src: str, k: int, raw) -> Injection:
    t = _table(src, f"[[inject]] #{k}", raw)
    at = t.integer("at_ms", minimum=0)
    action = t.string("action", choices=ACTIONS)
    if action in ("kill", "stop"):
        proc = t.string("process", choices=PROCESSES)
        t.done()
        return Injection(at, action, process=proc)
    if action in ("fault", "input"):
        if action == "fault":
            if not isinstance(t.get("fault"), dict):
                t.fail("fault", "expected a fault snippet table (docs/faults.md)")
            snippet = dict(t.get("fault"))
        else:
            snippet = {"kind": "binary_input", "name": t.string("name"),
                       "value": t.get("value", 1)}
            if t.has("duration_ms"):
                snippet["duration_ms"] = t.integer("duration_ms", minimum=1)
        if "start_ms" in snippet:
            t.fail("fault", "start_ms comes from at_ms")
        snippet["start_ms"] = at
        try:
            FaultSpec.parse(snippet)
        except UserError as exc:
            t.fail("fault" if action == "fault" else "name", str(exc))
        t.done()
        return Injection(at, action, fault=snippet)
    if action == "delay":
        d = {"delay_ms": t.integer("delay_ms", minimum=0),
             "jitter_ms": t.integer("jitter_ms", 0, minimum=0), "start_ms": at}
        dur = t.integer("duration_ms", None, minimum=1)
        if dur is not None:
            d["duration_ms"] = dur
        t.done()
        return Injection(at, action, delay=d)
    spec = {"name": t.string("planner", choices=PLANNERS), "params": t.get("params", {})}
    if not isinstance(spec["params"], dict):
        t.fail("params", "expected a table")
    if t.has("setpoints"):
        spec["setpoints"] = t.string("setpoints")
    t.done()
    return Injection(at, action, planner=spec)


EXPECT_KEYS = {
    "detected": "bool", "detected_by": "str", "detection_ms": "range", "safe_state": "str",
    "safe_state_ms_max": "num", "motion_after_rad_max": "num", "motion_joints": "joints",
    "motion_settle_ms": "int", "fault": "str", "latched_until_ack_ms": "int",
    "lost_transactions_min": "int", "flagged_channels": "ints", "stale_every_cycle_after": "bool",
    "stale_min": "int", "tracking_max_rad_max": "num", "brakes_engaged": "bool",
    "refusal_mentions": "str", "records_lost_max": "int", "servo_on_at_end": "bool",
    "setpoint_unchanged": "bool",
}


def _expect(src: str, raw) -> dict:
    t = _table(src, "[expect]", raw)
    out = {}
    for key in list(t.t):
        kind = EXPECT_KEYS.get(key)
        if kind is None:
            t.fail(key, f"unknown criterion (known: {', '.join(sorted(EXPECT_KEYS))})")
        if kind == "bool":
            out[key] = t.boolean(key)
        elif kind == "str":
            choices = {"detected_by": DETECTORS, "safe_state": SAFE_STATES}.get(key)
            out[key] = t.string(key, choices=choices)
        elif kind == "num":
            out[key] = t.number(key, minimum=0.0)
        elif kind == "int":
            out[key] = t.integer(key, minimum=0)
        elif kind == "range":
            v = t.numbers(key, 2)
            if v[0] > v[1]:
                t.fail(key, f"[min, max] with min <= max, got {v}")
            out[key] = v
        elif kind in ("ints", "joints"):
            lo, hi = (1, 3) if kind == "joints" else (0, 31)
            out[key] = t.integers(key, minimum=lo, maximum=hi)
    t.done()
    out.setdefault("records_lost_max", 0)
    return out


MAX_NAME = 100      # characters of a scenario's name: a file name part, well inside NAME_MAX


def parse_scenario(doc: dict, source: str = "<scenario>", folder: Path | None = None) -> Scenario:
    """A checked scenario from a parsed TOML document."""
    top = _table(source, "the file", doc)
    s = _table(source, "[scenario]", top.get("scenario"))
    name = s.string("name")
    if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name):
        s.fail("name", f"{name[:40]!r}{'...' if len(name) > 40 else ''}: letters, digits, '-', "
                       "'.' and '_' only (it names the recording)")
    if len(name) > MAX_NAME:
        s.fail("name", f"{len(name)} characters, more than {MAX_NAME} (it names the recording)")
    description = s.string("description", "")
    expected = s.string("expected", "")
    s.done()
    run = _run_table(source, _table(source, "[run]", top.get("run")))
    raw = top.get("inject")
    if not isinstance(raw, list) or not raw:
        top.fail("inject", "expected at least one [[inject]] table")
    injections = tuple(_injection(source, k + 1, x) for k, x in enumerate(raw))
    if sum(i.action == "delay" for i in injections) > 1:
        top.fail("inject", "at most one delay injection (the setpoint path has one delay)")
    for inj in injections:
        if inj.at_ms >= run["duration_s"] * 1000.0:
            raise ScenarioError(f"{source}: [[inject]] at_ms = {inj.at_ms}: after the run's end "
                                f"({run['duration_s']:g} s)")
    expect = _expect(source, top.get("expect"))
    top.done()
    return Scenario(name, description, expected, source, run, injections, expect,
                    folder or Path("."))


MAX_TEXT = 1024 * 1024      # bytes of a scenario file


def load_scenario(path) -> Scenario:
    """Read and check a scenario file."""
    p = Path(path)
    if not p.exists():
        raise ScenarioError(f"{p}: no such scenario file")
    text = read_text_file(p, MAX_TEXT, "a scenario file", ScenarioError)
    doc = parse_toml(text, p.name, ScenarioError)
    return parse_scenario(doc, p.name, p.parent)


def catalogue_names() -> list[str]:
    """The scenarios shipped with the project (file stems of catalogue/)."""
    return sorted(p.stem for p in CATALOGUE.glob("*.toml"))


def find_scenarios(names) -> list[Scenario]:
    """Scenarios by catalogue name or file path (all of the catalogue when
    ``names`` is empty), every one checked before any runs."""
    names = list(names) or catalogue_names()
    out = []
    for name in names:
        p = Path(name)
        if p.suffix == ".toml" or p.exists():
            out.append(load_scenario(p))
        elif (CATALOGUE / f"{name}.toml").exists():
            out.append(load_scenario(CATALOGUE / f"{name}.toml"))
        else:
            raise ScenarioError(f"unknown fault scenario {name!r}: not a file, and the catalogue "
                                f"has {', '.join(catalogue_names())}")
    seen = set()
    for s in out:
        if s.name in seen:
            raise ScenarioError(f"scenario {s.name!r} named twice (each has its own recording)")
        seen.add(s.name)
    return out
