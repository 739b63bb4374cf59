"""The ``v15`` command line. Each package adds its own subcommands through a
``register(subparsers)`` function in its ``cli`` module, listed here; a package
whose optional dependency is missing fails only when its command is used."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from v15base import log
from v15base.errors import UserError

__all__ = ["main"]

# the modules that register subcommands, in the order they appear in --help, with the
# commands each registers: ``v15 COMMAND ...`` imports only COMMAND's module, ``v15 --help``
# and an unknown command all of them (tests/test_cli.py keeps the table equal to what the
# modules register). Each imports only what its parsers need; its handlers import the rest
# (docs/runtime.md, Start-up; tests/test_cli_imports.py)
COMMAND_MODULES = {
    "plant_fmu.cli": ("fmu", "urdf"),
    "io_emulator.cli": ("io",),
    "station.control_cli": ("control",),
    "v15hil.run_cli": ("run", "process", "export", "credentials"),
    "planner.cli": ("evaluate", "plan", "study"),
    "planner.validation.cli": ("validate", "report"),
    "planner.identify.cli": ("identify",),
    "experiments.fault_scenarios.cli": ("faults",),
    "v15hil.demo": ("demo",),
    "v15hil.ui.cli": ("ui",),
}


def command_word(argv: list[str]) -> str | None:
    """The command ``argv`` names (its first word that is not an option or the
    value of ``--log-level``); None when it names none."""
    words = iter(argv)
    for word in words:
        if word == "--log-level":
            next(words, None)
        elif word == "--":
            return next(words, None)
        elif not word.startswith("-"):
            return word
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or of ``command`` alone when it is known
    (the same parser for it: only the other commands' modules are not imported)."""
    parser = argparse.ArgumentParser(
        prog="v15",
        description="Reis V15 hardware-in-the-loop emulator and minimum-energy planner",
    )
    parser.add_argument("--log-level", metavar="LEVEL", type=str.upper, choices=log.LEVELS,
                        default=None, help="diagnostics shown on stderr from this level up, in "
                        "this process and the ones it starts: DEBUG, INFO, WARNING (default), "
                        "ERROR, CRITICAL (docs/runtime.md, Logging)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    modules = [m for m, commands in COMMAND_MODULES.items() if command in commands]
    for name in modules or COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
                continue  # that package (or its cli module) is not installed
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_word(argv))
    args = parser.parse_args(argv)
    before = os.environ.get(log.LEVEL_ENV)
    if args.log_level is not None:
        os.environ[log.LEVEL_ENV] = args.log_level     # the processes this one starts
    log.configure("v15", args.log_level)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except UserError as exc:      # one clear line for the user, not a traceback
        log.logger().error("error: %s", exc, extra=log.SHOWN)
        return 2
    finally:
        if args.log_level is not None:
            if before is None:
                os.environ.pop(log.LEVEL_ENV, None)
            else:
                os.environ[log.LEVEL_ENV] = before


if __name__ == "__main__":
    sys.exit(main())
