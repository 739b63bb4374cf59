"""The parsers and loaders of the project as fuzz targets: one function per
input format, taking one fuzzed input, returning the outcome ("ok" or
"refused"). A refusal is the project's UserError (one line naming the file
and the field); anything else escaping - a traceback - is a defect, and so is
a refused request that changed the registers, or motion (tested by the
invariants below). Used by the hypothesis tests (tests/reliability/
test_fuzz.py) and by benchmarks/fuzz.py (N inputs each, timed).

Each target has a hypothesis strategy (:data:`STRATEGIES`): mutations of a
valid input (numbers replaced by extreme values, lines dropped, doubled or
cut, bytes flipped) and plain random text or bytes, so that inputs reach past
the first check.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import tempfile
import tomllib
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from v15base.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
TMP = Path(tempfile.mkdtemp(prefix="v15-fuzz-"))
atexit.register(shutil.rmtree, TMP, True)

# values a number in a file may be replaced by
NASTY_NUMBERS = ["0", "-0", "1", "-1", "3.0", "1e308", "-1e308", "1e-300", "nan", "inf", "-inf",
                 "100000000000", "-100000000000", "0x7fffffff", "1e6", "2.9", "80", "true",
                 '"x"', "[]", "{}", "[[[[1]]]]", "1_000", "9" * 400, "0.0000001", "-3.0"]


# ---------------------------------------------------------------- mutations

class HypothesisChoices:
    """Choices drawn by hypothesis (the suite: shrinking, reproducible)."""

    def __init__(self, draw) -> None:
        self.draw = draw

    def integer(self, lo: int, hi: int) -> int:
        return self.draw(st.integers(lo, hi))

    def choice(self, seq):
        return self.draw(st.sampled_from(list(seq)))

    def text(self, n: int) -> str:
        return self.draw(st.text(max_size=n))

    def binary(self, n: int) -> bytes:
        return self.draw(st.binary(max_size=n))


class RandomChoices:
    """The same choices from a seeded random.Random (benchmarks/fuzz.py:
    10^5 inputs per parser, without hypothesis's bookkeeping)."""

    ALPHABET = "abcdefghijklmnopqrstuvwxyz0123456789 _-=[]{}\"',.#:/\n\t\u00e9\u4e2d\x00"

    def __init__(self, rng) -> None:
        self.rng = rng

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def choice(self, seq):
        seq = list(seq)
        return seq[self.rng.randrange(len(seq))]

    def text(self, n: int) -> str:
        k = self.rng.randint(0, n)
        return "".join(self.rng.choice(self.ALPHABET) for _ in range(k))

    def binary(self, n: int) -> bytes:
        return self.rng.randbytes(self.rng.randint(0, n))


def mutate_text(c, text: str) -> str:
    """1-4 mutations of a text: a number replaced by an extreme one, a line
    dropped, doubled, cut or replaced, deep nesting, an unknown key."""
    lines = text.splitlines()
    for _ in range(c.integer(1, 4)):
        if not lines:
            break
        k = c.integer(0, len(lines) - 1)
        what = c.choice(["number", "number", "drop", "double", "cut", "garbage", "nest", "key"])
        line = lines[k]
        if what == "number":
            words = line.replace(",", " , ").replace("[", " [ ").replace("]", " ] ").split(" ")
            idx = [i for i, w in enumerate(words) if _numberish(w)]
            if idx:
                words[c.choice(idx)] = c.choice(NASTY_NUMBERS)
                line = " ".join(words).replace(" , ", ",").replace(" [ ", "[").replace(" ] ", "]")
            lines[k] = line
        elif what == "drop":
            del lines[k]
        elif what == "double":
            lines.insert(k, line)
        elif what == "cut":
            lines[k] = line[:c.integer(0, len(line))]
        elif what == "garbage":
            lines[k] = c.text(40)
        elif what == "nest":
            depth = c.choice([5, 50, 2000])
            lines[k] = (line.split("=")[0] + "= " + "[" * depth + "1" + "]" * depth
                        if "=" in line else "[" * depth)
        else:
            lines[k] = c.choice(["bogus", "x_y", "seed", "period", "kind"]) + " = " + \
                c.choice(NASTY_NUMBERS)
    return "\n".join(lines) + ("\n" if c.integer(0, 1) else "")


def _numberish(w: str) -> bool:
    try:
        float(w)
        return True
    except ValueError:
        return False


def mutated_input(c, seeds: list[str], binary: bool = True):
    """A mutated seed text; now and then random text or bytes instead."""
    kind = c.choice(["mutate"] * 6 + ["text", "bytes"] if binary else ["mutate"] * 6 + ["text"])
    if kind == "text":
        return c.text(300)
    if kind == "bytes":
        return c.binary(300)
    return mutate_text(c, c.choice(seeds))


def mutated(seeds: list[str], binary: bool = True):
    """The hypothesis strategy of :func:`mutated_input`."""
    return st.composite(lambda draw: mutated_input(HypothesisChoices(draw), seeds, binary))()


def special_files() -> list[Path]:
    """Inputs that are not regular files, for every file loader: a FIFO
    without a writer (reading it blocks), character devices (one endless,
    one empty), a folder."""
    fifo = TMP / f"fifo-{os.getpid()}"
    if not fifo.exists():
        os.mkfifo(fifo)
    return [fifo, Path("/dev/zero"), Path("/dev/null"), TMP]


def _write(data, suffix: str) -> Path:
    if isinstance(data, Path):          # a special file of special_files(): loaded as it is
        return data
    path = TMP / f"in-{os.getpid()}{suffix}"
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    path.write_bytes(data)
    return path


def _text(data) -> str:
    return data if isinstance(data, str) else data.decode("utf-8", "replace")


def _refused(fn, *args):
    try:
        fn(*args)
    except UserError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "Traceback" not in msg, msg
        return "refused"
    return "ok"


# ---------------------------------------------------------------- targets

PROBLEMS = [p.read_text() for p in sorted((ROOT / "planner" / "problems").glob("*.toml"))]


def problem_toml(data) -> str:
    from planner.problem import parse_problem

    return _refused(parse_problem, _text(data), "fuzz.toml")


def problem_file(data) -> str:
    from planner.problem import load_problem

    return _refused(load_problem, _write(data, ".toml"))


def _setpoint_seed() -> str:
    from controller.setpoint_file import write_setpoints

    path = TMP / "seed.sp"
    t = np.arange(6) * 0.01
    q = np.array([0.7853, -0.7853, -0.524]) + np.outer(np.arange(6) ** 2 * 1e-4, [1, 0.5, -0.5])
    write_setpoints(path, t, q, header={"robot": "v15", "period_s": 0.01})
    return path.read_text()


SETPOINTS = [_setpoint_seed()]


def setpoint_file(data) -> str:
    from controller.setpoint_file import read_setpoints

    return _refused(read_setpoints, _write(data, ".sp"))


IO_SCRIPTS = [p.read_text() for p in sorted((ROOT / "tests" / "files" / "io_scripts").glob("*"))]


def io_script(data) -> str:
    """Parse; a script that parses and advances at most 200 ms also runs on
    a fresh emulator (its refusals are results, never an exception)."""
    from io_emulator.script import parse_script

    if isinstance(data, Path):          # a special file: through the command's own loader
        from io_emulator.cli import _read_script

        return _refused(_read_script, str(data))
    text = _text(data)
    try:
        cmds = parse_script(text, "fuzz.txt")
    except UserError as exc:
        assert "\n" not in str(exc)
        return "refused"
    if sum(c.args[0] for c in cmds if c.op == "advance") <= 200 and len(cmds) <= 200:
        from io_emulator.hardware import HardwareEmulator
        from io_emulator.script import run_script

        with _EMULATOR_LOCK:
            emu = _emulator()
            try:
                list(run_script(cmds, emu))
            except UserError as exc:
                assert "\n" not in str(exc)
                return "refused"
            finally:
                _reset_emulator()
        del HardwareEmulator
    return "ok"


FAULTS = [p.read_text() for p in sorted((ROOT / "tests" / "files" / "faults").glob("*"))]


def fault_file(data) -> str:
    from io_emulator.fault_injection import load_faults

    if isinstance(data, Path):
        return _refused(load_faults, data)
    suffix = ".json" if _text(data).lstrip().startswith(("[", "{")) else ".toml"
    return _refused(load_faults, _write(data, suffix))


SCENARIOS = [p.read_text() for p in
             sorted((ROOT / "experiments" / "fault_scenarios" / "catalogue").glob("*.toml"))]


def scenario_file(data) -> str:
    from experiments.fault_scenarios.scenario import load_scenario

    return _refused(load_scenario, _write(data, ".toml"))


def _robot_overrides():
    from robot_model.parameters import robot_table

    t = robot_table("v15")
    return [json.dumps({k: t[k] for k in ("links", "drives", "friction", "amplifier",
                                          "postures", "simulation") if k in t})]





def robot_table_fuzz(data) -> str:
    """A robot laid over the v15 (robots.toml's ``base``): overrides as JSON
    text (numbers, shapes, types mutated)."""
    from robot_model.parameters import derived_robot

    try:
        overrides = json.loads(_text(data))
    except (ValueError, RecursionError):
        return "refused"           # not a table at all: nothing reaches the loader
    if not isinstance(overrides, dict):
        return "refused"
    return _refused(derived_robot, "fuzz", "v15", overrides)


ROBOTS = _robot_overrides()


# ---- the emulator of the register targets (one, reset between inputs) ----

import threading  # noqa: E402 - belongs with the emulator helpers

_EMULATOR_LOCK = threading.RLock()
_EMU = {}


def _emulator():
    from io_emulator.hardware import HardwareEmulator

    if "emu" not in _EMU:
        _EMU["emu"] = HardwareEmulator("v15", q_start=[0.7853, -0.7853, -0.524], seed=1)
    return _EMU["emu"]


def _reset_emulator() -> None:
    emu = _EMU.pop("emu", None)
    if emu is not None:
        emu.close()


def register_state(emu) -> tuple:
    """What a refused request must not change: the cards' drivers, relays,
    watchdogs and home latches, the binary outputs, the RTI-600 selection,
    the tool force and the plant's state."""
    cards = tuple((tuple(c.drivers), c.relays_closed, c.locked_out, c.watchdog.expires_at,
                   c.watchdog.expired, repr(vars(c.home)) if hasattr(c.home, "__dict__") else "")
                  for c in emu.cards)
    o = emu.plant.outputs()
    return (cards, tuple(sorted(emu.outputs().items())), emu.rti600.channel,
            tuple(emu._tool_force), tuple(np.round(o.q, 12)), emu.time_ms)


def register_request(data) -> str:
    """A register request as a client would make it (``["r", addr, width]``
    or ``["w", addr, width, value]`` with fields of any type): refused when
    the op is made, or executed on the emulator; a request the emulator
    refuses leaves every register as it was."""
    from hil_interface.registers import BusError, RegisterRead, RegisterWrite

    try:
        fields = json.loads(_text(data))
    except (ValueError, RecursionError):
        return "refused"
    kinds = {"r": (RegisterRead, 3), "w": (RegisterWrite, 4)}
    if not isinstance(fields, list) or not fields or not isinstance(fields[0], str) \
            or fields[0] not in kinds or len(fields) != kinds[fields[0]][1]:
        return "refused"
    try:
        op = kinds[fields[0]][0](*fields[1:])
    except UserError as exc:
        assert "\n" not in str(exc)
        return "refused"
    with _EMULATOR_LOCK:
        emu = _emulator()
        before = register_state(emu)
        try:
            if isinstance(op, RegisterRead):
                emu.read(op.addr, op.width)
            else:
                emu.write(op.addr, op.width, op.value)
        except BusError:
            assert register_state(emu) == before, f"refused {op} changed the registers"
            return "refused"
        if isinstance(op, RegisterWrite):
            _reset_emulator()          # an accepted write changed it: start afresh
    return "ok"


_SERVER = {}


def can_frame(data) -> str:
    """A CAN frame (arbitration id, flags, data bytes) served by the
    emulator's register server on a python-can virtual bus: a malformed or
    refused frame is answered with an error response and changes nothing."""
    import can

    from hil_interface import protocol as P
    from io_emulator.server import CanRegisterServer

    if isinstance(data, str):
        data = data.encode("utf-8", "surrogatepass")
    raw = bytes(data)
    if len(raw) < 5:
        raw = raw + b"\x00" * (5 - len(raw))
    arb = int.from_bytes(raw[:4], "big") & 0x1FFFFFFF
    flags = raw[4] & 0x07
    body = raw[5:]
    with _EMULATOR_LOCK:
        emu = _emulator()
        key = id(emu)
        if _SERVER.get("key") != key:
            bus = _SERVER.get("bus")
            if bus is None:
                import atexit

                bus = can.Bus(interface="virtual", channel="v15-fuzz", receive_own_messages=False)
                atexit.register(bus.shutdown)
            _SERVER.update(key=key, bus=bus, server=CanRegisterServer(emu, bus))
        server = _SERVER["server"]
        before = register_state(emu)
        out: list = []
        served = server._serve_record(arb, flags, body, out)
        if not served:
            assert register_state(emu) == before, "an ignored frame changed the registers"
            return "refused"
        if not out:
            return "ok"
        resp = P.decode_response(out[0][0], out[0][1])
        if resp.status == P.STATUS_ERROR:
            assert register_state(emu) == before, f"a refused frame {raw.hex()} changed the registers"
            return "refused"
        if resp.status == P.STATUS_WRITE_OK:
            _reset_emulator()
    return "ok"


# ---- UI commands ----

def _bridge():
    """The operator page's bridge to a running system, as a unit test of the
    operator needs it: the real Bridge, with only its Zenoh requests
    answered here (every request ok; what was asked is kept). No session:
    the actions that talk to processes directly (collect, scenario) refuse."""
    from runtime.zenoh_layout import Layout
    from v15hil.ui.bridge import Bridge

    class UnitBridge(Bridge):
        connected = True

        def request(self, key, message, timeout_s=5.0):
            self.requests.append((key, message))
            return {"ok": True, "switching_to": "x", "params": {}, "period_ms": 10}

    b = UnitBridge(Layout("v15fuzz"), "v15")
    b.requests = []
    b.system, b.system_text = "running", "running"
    b.cpu1 = {"planner": "sinewave", "period_ms": 10}
    b.state = {"q": [0.7853, -0.7853, -0.524]}
    return b


_OPERATOR = {}


def _operator():
    if "op" not in _OPERATOR:
        from v15hil.ui.operator import Operator

        (TMP / "setpoints").mkdir(exist_ok=True)
        _OPERATOR["op"] = Operator(_bridge(), TMP / "setpoints", TMP / "data")
    return _OPERATOR["op"]


UI_SEEDS = [json.dumps(m) for m in (
    {"action": "sinewave", "params": {"amplitude": [0.05, 0, 0], "frequency": 0.5}},
    {"action": "gains", "params": {"K_P": [1, 1, 1]}},
    {"action": "planner", "name": "file", "setpoints": "a.sp"},
    {"action": "planner_period", "period_ms": 10},
    {"action": "input", "name": "emergency_stop", "level": True},
    {"action": "force", "force": [0, 0, -20]},
    {"action": "hand", "axes": [0, 0, 0, 0, 0, 0]},
    {"action": "impedance", "params": {"b": 20}},
    {"action": "controller", "name": "pi"},
    {"action": "collect", "seconds": 1},
)]


def ui_command(data) -> str:
    """A command of the operator page (the JSON body of /api/command):
    answered, never an exception."""
    try:
        msg = json.loads(_text(data))
    except (ValueError, RecursionError):
        return "refused"            # the server answers 400 before the operator
    reply = _operator().handle(msg)
    assert isinstance(reply, dict) and "ok" in reply, reply
    return "ok" if reply["ok"] else "refused"


# ---------------------------------------------------------------- strategies

def frame_input(c) -> bytes:
    """A CAN frame record: 4 bytes arbitration id, 1 byte flags, the data."""
    from hil_interface import protocol as P

    if c.integer(0, 4) == 0:
        return c.binary(16)
    node = c.choice([1, 1, 1, 0, 2, 127])
    tag = c.integer(0, 0xFFFF)
    arb = P.request_id(node, tag) if c.integer(0, 9) else c.integer(0, 2**29 - 1)
    flags = c.choice([1, 1, 1, 0, 3, 5, 7])
    head = c.choice([0x12, 0x11, 0x21, 0x22, 0x12, 0x11, 0x21, 0x22, 0x00, 0x13, 0x31, 0xF2])
    addr = c.choice(REGISTERS) if c.integer(0, 1) else c.integer(0, 2**32 - 1)
    value = 0 if head >> 4 == 1 and c.integer(0, 4) else c.integer(0, 0xFFFF)
    last = c.choice([0, 0, 0, 0, 0, 1, 0xFF])
    body = bytes([head]) + addr.to_bytes(4, "big") + value.to_bytes(2, "big") + bytes([last])
    if c.integer(0, 5) == 0:
        body = body[:c.integer(0, 8)]
    return arb.to_bytes(4, "big") + bytes([flags]) + body


REGISTERS = [0x00FC0000, 0x00FC0080, 0x00FC0281, 0x00FC0301, 0xFFFFB400, 0x00FC0201,
             0x00FC0207, 0x00FC0001, 0x00FC0082, 0x00FC0200, 0x00FC0302]


def op_input(c) -> str:
    """A register request as JSON: ["r", addr, width] or ["w", addr, width, value]."""
    addr = c.choice(REGISTERS) if c.integer(0, 2) else c.integer(-2, 2**33)
    width = c.choice([8, 16, 16, 0, 32, 7])
    value = c.choice([c.integer(-70000, 70000), c.integer(0, 255), 1e308, None, "1", True])
    op = c.choice(["r", "w", "w", "x"])
    v = [op, addr, width] + ([value] if op != "r" or c.integer(0, 5) == 0 else [])
    if c.integer(0, 8) == 0:
        v = [c.choice([1, -1, 2**70, "r", "w", None, 8.5]) for _ in range(c.integer(0, 5))]
    return json.dumps(v)


def _strategy(gen):
    return st.composite(lambda draw: gen(HypothesisChoices(draw)))()


# name -> (target, input generator from a chooser); the hypothesis strategies follow
GENERATORS = {
    "problem": (problem_toml, lambda c: mutated_input(c, PROBLEMS, binary=False)),
    "problem_file": (problem_file, lambda c: mutated_input(c, PROBLEMS)),
    "setpoints": (setpoint_file, lambda c: mutated_input(c, SETPOINTS)),
    "io_script": (io_script, lambda c: mutated_input(c, IO_SCRIPTS)),
    "faults": (fault_file, lambda c: mutated_input(c, FAULTS)),
    "scenario": (scenario_file, lambda c: mutated_input(c, SCENARIOS)),
    "robot": (robot_table_fuzz, lambda c: mutated_input(c, ROBOTS, binary=False)),
    "register_request": (register_request, op_input),
    "can_frame": (can_frame, frame_input),
    "ui_command": (ui_command, lambda c: mutated_input(c, UI_SEEDS, binary=False)),
}
TARGETS = {name: (fn, _strategy(gen)) for name, (fn, gen) in GENERATORS.items()}
