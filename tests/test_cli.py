"""v15hil/cli.py: ``v15 COMMAND`` imports only the module of COMMAND, and the
table that says which module that is matches what the modules register."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from v15hil.cli import COMMAND_MODULES, build_parser, command_word


def test_the_table_names_what_each_module_registers():
    for name, commands in COMMAND_MODULES.items():
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(name).register(sub)
        assert tuple(sub.choices) == commands, name


@pytest.mark.parametrize("argv, word", [
    (["run", "--lockstep"], "run"),
    (["--log-level", "INFO", "run", "--duration", "2"], "run"),
    (["--log-level=DEBUG", "faults"], "faults"),
    (["--", "demo"], "demo"),
    (["--help"], None),
    ([], None),
])
def test_the_command_word_skips_the_options_before_it(argv, word):
    assert command_word(argv) == word


def test_one_command_gets_the_same_parser_as_from_the_whole_table():
    argv = ["run", "--lockstep", "--duration", "2", "--planner", "sinewave"]
    assert vars(build_parser("run").parse_args(argv)) == vars(build_parser().parse_args(argv))
    assert set(build_parser("run")._subparsers._group_actions[0].choices) == {
        "run", "process", "export", "credentials"}
    every = {c for commands in COMMAND_MODULES.values() for c in commands}
    assert set(build_parser("nosuch")._subparsers._group_actions[0].choices) == every


def test_v15_run_does_not_import_the_planner_or_the_impedance_law():
    # a fresh interpreter: what `v15 run` imports before its processes start (pinocchio
    # comes with CPU_1's hand controller, which the run checks)
    code = ("import sys; from v15hil.cli import build_parser; build_parser('run'); "
            "import station.run; "
            "print(sorted(m for m in ('scipy', 'fmpy', 'planner', 'casadi', "
            "'controller.impedance.law', 'controller.impedance.model') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
