"""What ``v15 --help`` and ``v15 COMMAND --help`` load: the parsers come from
modules that import only what registering the arguments needs, so that the
help and every command that does not plan start without the planner stack
(docs/runtime.md, Start-up). Each case is a fresh interpreter; the test
compares the set of modules loaded, never a time."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from v15hil.cli import COMMAND_MODULES

# the commands that plan (their handlers load the planner), and those that do not
PLANNING = ("evaluate", "plan", "study", "validate", "report", "identify", "demo")
NOT_PLANNING = ("fmu", "urdf", "io", "control", "run", "process", "export", "credentials",
                "faults", "ui")
# never loaded to build a parser (the top-level package: every module of it)
HEAVY = ("scipy", "casadi", "pinocchio", "fmpy", "zenoh", "can", "matplotlib")
# the planner modules a parser may need: the registering modules, their packages, and
# the light modules their choices and defaults come from
PLANNER_PARSERS = (
    {"planner", "planner.validation", "planner.identify"}
    | {m for m in COMMAND_MODULES if m.startswith("planner.")}
    | {"planner.names", "planner.validation.profiles", "planner.identify.excitation"})

# `v15 ARGV...` as the console script runs it, its output discarded; then the loaded modules
_CODE = """
import contextlib, io, json, runpy, sys
sys.argv = ["v15"] + json.loads(sys.argv[1])
with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
    runpy.run_module("v15hil.cli", run_name="__main__")
print(json.dumps(sorted(sys.modules)))
"""


def _loaded(argv: list[str]) -> set[str]:
    out = subprocess.run([sys.executable, "-c", _CODE, json.dumps(argv)], capture_output=True,
                         text=True, check=True, timeout=60)
    return set(json.loads(out.stdout))


def _module_of(command: str) -> str:
    return next(m for m, commands in COMMAND_MODULES.items() if command in commands)


def _of(modules: set[str], packages) -> list[str]:
    return sorted(m for m in modules if m.split(".")[0] in packages)


def test_every_command_is_planning_or_not():
    every = {c for commands in COMMAND_MODULES.values() for c in commands}
    assert every == set(PLANNING) | set(NOT_PLANNING)
    assert not set(PLANNING) & set(NOT_PLANNING)


def test_v15_help_loads_no_planner_stack():
    loaded = _loaded(["--help"])
    assert set(COMMAND_MODULES) <= loaded          # every parser was built
    assert _of(loaded, HEAVY) == []
    assert sorted(m for m in _of(loaded, ("planner",)) if m not in PLANNER_PARSERS) == []


@pytest.mark.parametrize("command", NOT_PLANNING)
def test_a_command_that_does_not_plan_loads_no_planner(command):
    loaded = _loaded([command, "--help"])
    assert _module_of(command) in loaded
    assert _of(loaded, HEAVY + ("planner",)) == []


@pytest.mark.parametrize("command", PLANNING)
def test_a_planning_commands_parser_loads_only_the_light_planner_modules(command):
    loaded = _loaded([command, "--help"])
    assert _module_of(command) in loaded
    assert _of(loaded, HEAVY) == []
    assert sorted(m for m in _of(loaded, ("planner",)) if m not in PLANNER_PARSERS) == []
