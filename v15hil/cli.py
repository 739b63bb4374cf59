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

# modules that register subcommands, in the order they appear in --help
COMMAND_MODULES = (
    "plant_fmu.cli",
    "io_emulator.cli",
    "station.control_cli",
    "v15hil.run_cli",
    "planner.cli",
    "planner.validation.cli",
    "planner.identify.cli",
    "experiments.fault_scenarios.cli",
    "v15hil.demo",
    "v15hil.ui.cli",
)


def build_parser() -> argparse.ArgumentParser:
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
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
                continue  # that package (or its cli module) is not installed
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
