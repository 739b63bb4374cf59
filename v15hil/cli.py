"""The ``v15`` command line. Each package adds its own subcommands through a
``register(subparsers)`` function in its ``cli`` module, listed here; a package
whose optional dependency is missing fails only when its command is used."""

from __future__ import annotations

import argparse
import importlib
import sys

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
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # noqa: BLE001 - one clear line for the user, not a traceback
        from v15base.errors import UserError

        if isinstance(exc, UserError):
            print(f"v15: error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
