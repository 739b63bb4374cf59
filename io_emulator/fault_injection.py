"""Fault injection as configuration: each fault is a small declarative snippet
(a kind, its parameters, a start time and a duration), validated before
anything is applied, and active over [start_ms, start_ms + duration_ms) of the
emulator's virtual time. docs/faults.md lists every kind.

>>> spec = FaultSpec.parse({"kind": "adc_offset", "channel": 3, "offset_V": 0.5,
...                         "start_ms": 100, "duration_ms": 50})
>>> spec.kind, spec.params["offset_V"], spec.end_ms
('adc_offset', 0.5, 150)
>>> FaultSpec.parse({"kind": "adc_offset", "channel": 3})
Traceback (most recent call last):
...
v15base.errors.UserError: fault adc_offset: missing parameter 'offset_V'
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from hil_interface.binary_io import INPUT_BITS
from v15base.errors import UserError
from v15base.text_file import parse_json, parse_toml, read_text_file
from v15base.toml_fields import is_number, is_whole

__all__ = ["FAULT_KINDS", "FaultSchedule", "FaultSpec", "load_faults", "parse_faults"]


def _channel(v):
    if not is_whole(v, 0, 31):
        raise ValueError("an RTI-600 channel number 0-31")
    return v


def _joint(v):
    if not is_whole(v, 1, 3):
        raise ValueError("a modelled joint number 1-3")
    return v


def _encoder(v):
    if not is_whole(v, 1, 6):
        raise ValueError("a joint number 1-6")
    return v


def _card(v):
    if not is_whole(v, 0, 1):
        raise ValueError("card 0 or 1")
    return v


# the bound of every number of a fault (docs/faults.md, "bounds")
MAX_VOLTS = 100.0           # V: value_V, offset_V, sigma_V (the RTI-600 reads +-10 V)
MAX_VOLTS_PER_S = 1000.0    # V/s: rate_V_per_s
MAX_FORCE_N = 1.0e4         # N: sigma_N
MAX_TORQUE_NM = 1.0e3       # N m: sigma_Nm
MAX_MS = 10**9              # ms: start_ms, duration_ms, delay_ms (about 11.6 days)
MAX_EVERY = 10**9
MAX_TEXT = 1024 * 1024      # characters of a fault file
MAX_FAULTS = 10_000


def _real(v, bound: float = MAX_VOLTS, unit: str = "V"):
    if not is_number(v):
        raise ValueError("a finite number")
    if abs(v) > bound:
        raise ValueError(f"a number within +-{bound:g} {unit}")
    return float(v)


def _nonneg(v, bound: float = MAX_VOLTS, unit: str = "V"):
    v = _real(v, bound, unit)
    if v < 0:
        raise ValueError("a number >= 0")
    return v


def _rate(v):
    return _real(v, MAX_VOLTS_PER_S, "V/s")


def _sigma_N(v):
    return _nonneg(v, MAX_FORCE_N, "N")


def _sigma_Nm(v):
    return _nonneg(v, MAX_TORQUE_NM, "N m")


def _fraction(v):
    v = _real(v, 1.0, "")
    if not 0.0 <= v <= 1.0:
        raise ValueError("a fraction in [0, 1]")
    return v


def _count(v):
    if not is_whole(v, -32768, 32767):
        raise ValueError("an integer count in -32768..32767")
    return v


def _every(v):
    if not is_whole(v, 1, MAX_EVERY):
        raise ValueError(f"an integer in 1..{MAX_EVERY}")
    return v


def _ms(v):
    if not is_whole(v, 0, MAX_MS):
        raise ValueError(f"whole milliseconds in 0..{MAX_MS}")
    return v


def _input(v):
    if not isinstance(v, str) or v not in INPUT_BITS:
        raise ValueError(f"one of {', '.join(INPUT_BITS)}")
    return v


def _level(v):
    if v in (0, 1, True, False):
        return bool(v)
    raise ValueError("0 or 1")


# kind -> (required parameters, optional parameters with defaults), validators
FAULT_KINDS: dict[str, tuple[dict[str, Any], dict[str, tuple[Any, Any]], str]] = {
    "adc_stuck": ({"channel": _channel}, {"value_V": (_real, None)},
                  "an RTI-600 channel reads a fixed voltage (default: its voltage at the start)"),
    "adc_offset": ({"channel": _channel, "offset_V": _real}, {},
                   "an RTI-600 channel reads offset_V too high"),
    "adc_noise": ({"channel": _channel, "sigma_V": _nonneg}, {},
                  "Gaussian noise of sigma_V on every conversion of a channel"),
    "adc_drift": ({"channel": _channel, "rate_V_per_s": _rate}, {},
                  "an offset growing at rate_V_per_s from the fault's start"),
    "encoder_missing": ({"joint": _joint, "fraction": _fraction}, {},
                        "the joint's counter misses this fraction of its pulses (lost for good)"),
    "encoder_glitch": ({"joint": _encoder, "counts": _count}, {},
                       "the counter reads `counts` off while the fault lasts"),
    "interface_failure": ({}, {"card": (_card, 0)},
                          "status bit 0 set: the card's amplifier power is cut"),
    "can_drop": ({}, {"probability": (_fraction, None), "every": (_every, None)},
                 "request frames lost on the CAN bus (at random, or every n-th)"),
    "can_delay": ({"delay_ms": _ms}, {},
                  "responses held back for delay_ms of virtual time"),
    "binary_input": ({"name": _input}, {"value": (_level, True)},
                     "a binary input forced to value"),
    "force_noise": ({"sigma_N": _sigma_N}, {"sigma_Nm": (_sigma_Nm, None)},
                    "force-sensor noise level (standard deviation, N and N m)"),
}
COMMON = ("kind", "start_ms", "duration_ms")


@dataclass(frozen=True)
class FaultSpec:
    """One fault: kind, parameters, start (absolute virtual ms; None = when
    applied) and duration (None = until the end of the run)."""

    kind: str
    params: dict = field(default_factory=dict)
    start_ms: int | None = None
    duration_ms: int | None = None

    @property
    def end_ms(self) -> int | None:
        if self.start_ms is None or self.duration_ms is None:
            return None
        return self.start_ms + self.duration_ms

    @classmethod
    def parse(cls, snippet: dict) -> "FaultSpec":
        """A validated spec from a mapping; a bad snippet is refused with a
        message naming the kind and the parameter."""
        if isinstance(snippet, FaultSpec):
            return snippet
        if not isinstance(snippet, dict):
            raise UserError(f"fault: expected a table of parameters, got {snippet!r}")
        kind = snippet.get("kind")
        if not isinstance(kind, str) or kind not in FAULT_KINDS:
            raise UserError(f"fault kind {kind!r} unknown; known: {', '.join(FAULT_KINDS)}")
        required, optional, _ = FAULT_KINDS[kind]
        unknown = [k for k in snippet if k not in COMMON and k not in required
                   and k not in optional]
        if unknown and not isinstance(unknown[0], str):
            raise UserError(f"fault {kind}: a parameter name must be a word, got {unknown[0]!r}")
        if unknown:
            allowed = list(required) + list(optional) + ["start_ms", "duration_ms"]
            raise UserError(f"fault {kind}: unknown parameter {unknown[0]!r}; "
                            f"allowed: {', '.join(allowed)}")
        params = {}
        for name, check in required.items():
            if name not in snippet:
                raise UserError(f"fault {kind}: missing parameter {name!r}")
            params[name] = cls._checked(kind, name, check, snippet[name])
        for name, (check, default) in optional.items():
            params[name] = (cls._checked(kind, name, check, snippet[name])
                            if name in snippet else default)
        if kind == "can_drop" and (params["probability"] is None) == (params["every"] is None):
            raise UserError("fault can_drop: give exactly one of 'probability' and 'every'")
        start = snippet.get("start_ms")
        if start is not None:
            start = cls._checked(kind, "start_ms", _ms, start)
        duration = snippet.get("duration_ms")
        if duration is not None:
            duration = cls._checked(kind, "duration_ms", _ms, duration)
            if duration == 0:
                raise UserError(f"fault {kind}: duration_ms must be at least 1")
        return cls(kind, params, start, duration)

    @staticmethod
    def _checked(kind, name, check, value):
        try:
            return check(value)
        except ValueError as exc:
            raise UserError(f"fault {kind}: {name} = {value!r} is not {exc}") from None

    def at(self, now_ms: int) -> "FaultSpec":
        """This spec with its start fixed (now, if it had none)."""
        if self.start_ms is not None:
            return self
        return FaultSpec(self.kind, self.params, now_ms, self.duration_ms)

    def to_dict(self) -> dict:
        d = {"kind": self.kind, **{k: v for k, v in self.params.items() if v is not None}}
        if self.start_ms is not None:
            d["start_ms"] = self.start_ms
        if self.duration_ms is not None:
            d["duration_ms"] = self.duration_ms
        return d


def parse_faults(obj) -> list[FaultSpec]:
    """Specs from a list of snippets, a ``{"fault": [...]}`` table, TOML or JSON
    text; all are validated before any is returned."""
    if isinstance(obj, str):
        text = obj.strip()
        if len(text) > MAX_TEXT:
            raise UserError(f"fault description: {len(text)} characters, more than "
                            f"{MAX_TEXT}")
        if not text:
            raise UserError("fault description: empty (expected a list of faults)")
        try:
            obj = parse_json(text, "fault description")
        except json.JSONDecodeError as json_exc:
            try:
                obj = tomllib.loads(text)
            except tomllib.TOMLDecodeError as toml_exc:
                raise UserError(f"fault description: not valid JSON ({json_exc}) or TOML "
                                f"({toml_exc})") from None
            except (RecursionError, ValueError):
                obj = parse_toml(text, "fault description")   # says why, in one line
    if isinstance(obj, dict) and "kind" not in obj:
        if set(obj) - {"fault"}:
            raise UserError(f"fault description: unknown keys {sorted(set(obj) - {'fault'})}; "
                            "expected a list under 'fault'")
        obj = obj.get("fault", [])
    if isinstance(obj, (dict, FaultSpec)):
        obj = [obj]
    if not isinstance(obj, (list, tuple)):
        raise UserError(f"fault description: expected a list of faults, got {type(obj).__name__}")
    if len(obj) > MAX_FAULTS:
        raise UserError(f"fault description: {len(obj)} faults, more than {MAX_FAULTS}")
    specs = []
    for i, snippet in enumerate(obj):
        try:
            specs.append(FaultSpec.parse(snippet))
        except UserError as exc:
            raise UserError(f"fault #{i + 1}: {exc}") from None
    return specs


def load_faults(path: str | Path) -> list[FaultSpec]:
    """Specs from a .toml or .json file (``[[fault]]`` tables or a JSON list)."""
    p = Path(path)
    text = read_text_file(p, MAX_TEXT, "a fault file")
    if not text.strip():
        raise UserError(f"{p}: empty (expected [[fault]] tables or a JSON list of faults)")
    try:
        return parse_faults(text)
    except UserError as exc:
        raise UserError(f"{p}: {exc}") from None


class FaultSchedule:
    """The applied faults and which are active now. The emulator calls
    :meth:`update` at every event time; :meth:`next_event` tells it where to
    split the plant interval."""

    def __init__(self) -> None:
        self.specs: list[FaultSpec] = []
        self.active: dict[str, list[FaultSpec]] = {}
        self.now = 0

    def add(self, specs: Iterable[FaultSpec], now_ms: int) -> list[FaultSpec]:
        fixed = []
        for spec in specs:
            spec = spec.at(now_ms)
            if spec.end_ms is not None and spec.end_ms <= now_ms:
                raise UserError(f"fault {spec.kind}: its window {spec.start_ms}-{spec.end_ms} ms "
                                f"has already passed (now {now_ms} ms)")
            fixed.append(spec)
        self.specs.extend(fixed)
        return fixed

    def is_active(self, spec: FaultSpec, now_ms: int) -> bool:
        return spec.start_ms <= now_ms and (spec.end_ms is None or now_ms < spec.end_ms)

    def update(self, now_ms: int) -> tuple[list[FaultSpec], list[FaultSpec]]:
        """Recompute the active set; return (started, ended) since the last update."""
        before = {id(s) for group in self.active.values() for s in group}
        active: dict[str, list[FaultSpec]] = {}
        for s in self.specs:
            if self.is_active(s, now_ms):
                active.setdefault(s.kind, []).append(s)
        now_ids = {id(s) for group in active.values() for s in group}
        started = [s for g in active.values() for s in g if id(s) not in before]
        ended = [s for g in self.active.values() for s in g if id(s) not in now_ids]
        self.active = active
        self.now = now_ms
        # drop faults that are over for good
        self.specs = [s for s in self.specs if s.end_ms is None or s.end_ms > now_ms]
        return started, ended

    def next_event(self, after_ms: int) -> int | None:
        times = []
        for s in self.specs:
            if s.start_ms > after_ms:
                times.append(s.start_ms)
            elif s.end_ms is not None and s.end_ms > after_ms:
                times.append(s.end_ms)
        return min(times) if times else None

    def of(self, kind: str) -> list[FaultSpec]:
        return self.active.get(kind, ())
