"""The impedance scenarios on the command line, as options of ``v15 run``::

    v15 run --controller impedance --scenario step-force --json
    v15 run --controller impedance --scenario table-contact --param b=1000
    v15 run --controller impedance --scenario adaptive-contact --param world_model=true
    v15 run --controller impedance --param b=1000 --lockstep --duration 5

``--param NAME=VALUE`` (repeatable) sets a scenario parameter (duration_s,
t_event, step_N, gap_m, noise_N, ...) or one of the impedance law's (m, b, k,
b_z, adaptation, threshold_N, b_raise, b_hold, decay_s, world_model, ...);
docs/impedance.md lists them. A scenario always runs in lockstep, in one
process (the emulated hardware, CPU_0's force chain and CPU_2's controller);
``--duration`` and ``--seed`` of ``v15 run`` apply to it. Without
``--scenario`` the four processes run with the law in CPU_2, and ``--param``
sets its parameters (the PI law's K_P, K_I, limit with ``--controller pi``).
"""

from __future__ import annotations

from station.process_cli import parse_params
from v15base.errors import UserError
from v15base.json_text import json_text

__all__ = ["SCENARIO_HELP", "add_scenario_options", "scenario_command"]

# (not imported from scenarios.py: building the parser should stay light)
SCENARIO_HELP = "step-force, step-position, table-contact, padded-contact, adaptive-contact"


def add_scenario_options(p) -> None:
    """--scenario and --param on a ``v15 run`` parser."""
    p.add_argument("--scenario", metavar="NAME",
                   help="with --controller impedance: run an impedance experiment in lockstep "
                        f"and print its metrics ({SCENARIO_HELP})")
    p.add_argument("--param", dest="impedance_params", action="append", default=[],
                   metavar="NAME=VALUE", help="a scenario or controller law parameter, e.g. "
                                              "--param b=130 (docs/impedance.md); without "
                                              "--scenario: the law's in CPU_2")


def scenario_command(args) -> int:
    """Run the scenario of ``args.scenario``; print its metrics."""
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from experiments.impedance.scenarios import run_scenario

    if getattr(args, "scenario", None) is None:
        raise UserError("no --scenario NAME given (with --controller impedance)")
    if getattr(args, "controller", "impedance") != "impedance":
        raise UserError(f"--scenario needs --controller impedance (got {args.controller!r})")
    params = parse_params(getattr(args, "impedance_params", []))
    if getattr(args, "duration", None) is not None:
        params.setdefault("duration_s", args.duration)
    if getattr(args, "seed", None):
        params.setdefault("seed", args.seed)
    metrics = run_scenario(args.scenario, params, lockstep=True)
    if getattr(args, "json", False):
        print(json_text(metrics))
    else:
        print(f"scenario {args.scenario}: "
              + ", ".join(f"{k} {'-' if v is None else v}" for k, v in metrics.items()))
    return 0
