"""``v15 control run``: CPU_2's controller on the emulated hardware in
lockstep, with setpoints from a file, the sinewave planner or a hold; prints a
summary (``--json``) and optionally saves the recording (``--out FILE.npz``).

Examples::

    v15 control run --hold --duration 2 --json
    v15 control run --sinewave --amplitude 0.2,0.1,0.1 --frequency 0.25,0.2,0.4 --duration 10
    v15 control run --setpoints pick.sp --homing run --out rec.npz

``--setpoints`` takes a setpoint file (docs/setpoint_files.md: what
``v15 plan --out`` writes and the file path planner replays), read and checked
by the one loader, :func:`controller.processes.cpu1.file_planner.load_setpoint_file`;
its period must be the controller period, one line per cycle.
"""

from __future__ import annotations

from pathlib import Path

from v15base.errors import UserError
from v15base.json_text import json_text

__all__ = ["register"]


def _triple(text: str, name: str) -> list[float]:
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise UserError(f"--{name} {text!r}: expected numbers separated by commas") from None
    if len(v) == 1:
        v = v * 3
    if len(v) != 3:
        raise UserError(f"--{name} {text!r}: expected 1 or 3 values, got {len(v)}")
    return v


def _setpoint_rows(path, robot: str, period_ms: int):
    """The joint angles of a setpoint file, one row per controller cycle (an array)."""
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from controller.processes.cpu1.file_planner import load_setpoint_file

    sp, file_period_ms = load_setpoint_file(path, robot, period_ms)
    if file_period_ms != period_ms:
        raise UserError(f"{path}: header: period_s = {sp.period:g} s is not the controller "
                        f"period ({period_ms} ms, --period-ms): one line is one cycle")
    return sp.q


def _run(args) -> int:
    # deferred: start-up cost (numpy, the controller, the FMU's runner: `v15` builds every
    # command's parser; docs/architecture.md)
    import numpy as np

    from controller import signals
    from controller.pi_law import PiGains, PiLaw
    from station.in_process import InProcessRunner

    sources = [args.setpoints is not None, args.sinewave, args.hold]
    if sum(sources) != 1:
        raise UserError("give exactly one of --setpoints FILE, --sinewave, --hold")
    q_start = _triple(args.q_start, "q-start") if args.q_start else None
    gains = PiGains(K_P=_triple(args.kp, "kp"), K_I=_triple(args.ki, "ki"),
                    period=args.period_ms / 1000.0).validated()
    if args.setpoints is not None:
        sp = _setpoint_rows(args.setpoints, args.robot, args.period_ms)
    duration = args.duration
    with InProcessRunner(args.robot, q_start=q_start, period_ms=args.period_ms,
                         transport=args.transport, homing=args.homing, seed=args.seed,
                         law=PiLaw.for_robot(args.robot, gains)) as run:
        home = run.home() if args.homing == "run" else None
        q0 = run.cycle.q if home is not None else run.q_start
        if args.setpoints is None:
            if duration is None:
                raise UserError("--duration is needed with --sinewave or --hold")
            n = max(1, int(round(duration * 1000 / args.period_ms)))
            if args.sinewave:
                centre = _triple(args.centre, "centre") if args.centre else q0
                sp = signals.sinewave(centre, _triple(args.amplitude, "amplitude"),
                                _triple(args.frequency, "frequency"), _triple(args.phase, "phase"),
                                n, args.period_ms)
            else:
                sp = signals.hold(q0, n)
        rec = run.run(sp, duration)
        summary = {"robot": args.robot, "period_ms": args.period_ms, "transport": args.transport,
                   "homing": args.homing, **rec.summary()}
        if home is not None:
            summary["homing_s"] = float(len(home.t) * args.period_ms / 1000.0)
        if args.out:
            np.savez(args.out, **rec.arrays(), energy_end=rec.energy_end)
            summary["out"] = str(Path(args.out).resolve())
        if args.messages:
            summary["messages"] = [f"{m.t_ms} ms [{m.channel}] {m.text}" for m in run.messages]
    if args.json:
        print(json_text(summary))
    else:
        for k, v in summary.items():
            if k == "messages":
                print("\n".join(v))
            else:
                print(f"{k}: {v}")
    return 0


def register(sub) -> None:
    ctl = sub.add_parser("control", help="CPU_2's controller on the emulated hardware")
    ctl_sub = ctl.add_subparsers(dest="control_command", metavar="ACTION")
    ctl_sub.required = True
    r = ctl_sub.add_parser("run", help="run the controller in lockstep and summarise",
                           description=__doc__.split("\n\n")[0])
    src = r.add_argument_group("setpoints (one of)")
    src.add_argument("--setpoints", metavar="FILE",
                     help="setpoint file (docs/setpoint_files.md) at the controller period")
    src.add_argument("--sinewave", action="store_true", help="the sinewave planner")
    src.add_argument("--hold", action="store_true", help="hold the posture")
    sw = r.add_argument_group("sinewave (per joint: one value or three, comma separated)")
    sw.add_argument("--centre", help="rad (default: the start posture)")
    sw.add_argument("--amplitude", default="0.1,0.1,0.1", help="rad")
    sw.add_argument("--frequency", default="0.2", help="Hz")
    sw.add_argument("--phase", default="0", help="rad")
    r.add_argument("--duration", type=float, help="s (default: the file's length)")
    r.add_argument("--robot", default="v15")
    r.add_argument("--q-start", help="start posture, rad (default: pick-and-place start)")
    r.add_argument("--period-ms", type=int, default=10, help="controller period (default 10)")
    r.add_argument("--kp", default="5000", help="K_P per joint")
    r.add_argument("--ki", default="100", help="K_I per joint")
    r.add_argument("--homing", choices=("skip", "run"), default="skip",
                   help="skip: start homed at the start posture; run: io.md homing first")
    r.add_argument("--transport", choices=("inprocess", "virtual-can"), default="inprocess")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", metavar="FILE.npz", help="save the recording")
    r.add_argument("--messages", action="store_true", help="include the operator messages")
    r.add_argument("--json", action="store_true", help="one JSON object on stdout")
    r.set_defaults(func=_run)
