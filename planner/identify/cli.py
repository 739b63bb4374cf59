"""``v15 identify``: identify the robot from its recorded runs
(docs/identification.md)."""

from __future__ import annotations

import sys

from planner.identify.excitation import ADC_NOISE_V, EXCITATIONS, HELD_OUT
from v15base.errors import UserError
from v15base.json_text import json_text

__all__ = ["print_identification", "register"]


def print_identification(ident, out=None) -> None:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from planner.identify.fit import Z95
    from planner.identify.robot_file import written_parameters

    out = out or sys.stdout
    p = lambda *a: print(*a, file=out)  # noqa: E731
    fit = ident.fit
    par = written_parameters(fit)
    se = fit.stderr
    src = f"truth {ident.truth}" if ident.truth else "recordings"
    p(f"identify: {len(ident.recordings)} runs ({', '.join(ident.excitations)}; {src}), "
      f"{int(fit.equations.sum())} equations, {ident.wall_s:.1f} s")
    p(f"  base parameters  {fit.structure.size} (condition number of the excitations "
      f"{fit.condition_number:.3g}); estimate +- standard error (95 %: +- {Z95:.2f} of it)")
    for b in fit.base_parameters():
        p(f"    {b['name']:<64} {b['value']:>12.6g} +- {b['stderr']:.2g}")
    p("  consistent robot (links 1 and 2 the base robot's where the currents cannot tell):")
    p("    link masses    " + ", ".join(f"{m:.4g}" for m in par["mass"]) + " kg (link 3 +- "
      f"{se['mass_3']:.2g})")
    p(f"    link 3 centre  {', '.join(f'{c:.4g}' for c in par['com'][2])} m")
    p("    rotor inertia  " + ", ".join(f"{x:.4g}" for x in par["J_a"]) + " kg m^2")
    for key, unit in (("tau_mu", "N m"), ("K_f", "N m s"), ("K_f2", "N m s^2")):
        cells = [f"{v:.4g} +- {s:.2g}" for v, s in zip(par[key], se[key])]
        p(f"    {key:<7} {unit:<7}" + "".join(f"{c:<24}" for c in cells))
    before = fit.before_rms_A
    p("  residual rms     " + ", ".join(f"{x * 1000:.1f}" for x in fit.residual_rms_A)
      + " mA per current monitor (the nominal model: "
      + ", ".join(f"{x * 1000:.0f}" for x in before) + " mA)")
    p(f"  held out         {ident.held_out.verdict()}")
    for path in ident.plots:
        p(f"  plot             {path}")
    p(f"  robot file       {ident.robot_file}")


def _identify(args) -> int:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from planner.identify.identify import identify
    from planner.validation.report import progress_printer
    if args.from_ and args.truth is not None:
        raise UserError("--from fits recordings that exist: it takes no --truth")
    say = progress_printer(args.quiet or args.json)
    names = [n for n in (args.excitations or "").split(",") if n]
    held = [n for n in (args.held_out or "").split(",") if n]
    ident = identify(args.truth or "nominal", args.from_, args.out, args.dir, names or None,
                     "inprocess", args.adc_noise, args.seed, say, held or None)
    if args.plot:
        # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
        from planner.identify.plots import identification_plots

        ident.plots = [str(p) for p in identification_plots(ident, args.plot)]
    if args.json:
        print(json_text(ident.as_dict()))
    else:
        print_identification(ident)
    if not ident.fit_ok:
        print(f"v15 identify: {ident.held_out.verdict()}", file=sys.stderr)
        return 3
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "identify", help="identify the arm's dynamics from measured currents and motion",
        description="Run excitation trajectories (single-joint moves at several speeds and "
                    "postures, both directions, joints together) on the emulated robot, or "
                    "take existing recordings (--from), fit every base parameter of the arm's "
                    "dynamics (link masses, first moments and inertias, rotor inertias, "
                    "friction) from the RTI-600 current monitors and tachometers and the "
                    "encoders, check the fit on a held-out run, and write a robot file (base "
                    "v15, the identified keys) for --robot. Exit status 3 when the fit does "
                    "not hold. docs/identification.md.")
    p.add_argument("--truth", default=None, metavar="nominal|mismatch|FILE",
                   help="the plant the excitations run on (default nominal)")
    p.add_argument("--from", dest="from_", nargs="+", metavar="RECORDING",
                   help="fit these recordings instead of running anything")
    p.add_argument("--out", metavar="ROBOT.toml", help="the robot file (default DIR/robot.toml)")
    p.add_argument("--dir", metavar="DIR", help="excitation files and recordings "
                                                "(default out/identify-<time>/)")
    p.add_argument("--plot", metavar="DIR", help="measured against model currents, per run")
    p.add_argument("--excitations", metavar="NAME[,NAME...]",
                   help=f"which excitations (default all: {', '.join(EXCITATIONS)}, and "
                        f"{', '.join(HELD_OUT)} held out)")
    p.add_argument("--held-out", metavar="NAME", default=None,
                   help="the run (excitation or recording name) the fit does not use: the "
                        f"identified model predicts it (default {', '.join(HELD_OUT)})")
    p.add_argument("--adc-noise", type=float, default=ADC_NOISE_V, metavar="V",
                   help=f"Gaussian noise on every RTI-600 conversion (default {ADC_NOISE_V} V); "
                        "with --from, the noise figure of the card that recorded them (the "
                        "held-out run's verdict compares with it)")
    p.add_argument("--seed", type=int, default=0, help="seeds the emulator's noise")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_identify)
