"""``v15 io``: the emulated I/O hardware from the command line.

- ``v15 io run SCRIPT [--json]``: run a register script (docs/io_script.md)
  against a fresh emulator in virtual time;
- ``v15 io map [--json]``: list every register (address, width, direction);
- ``v15 io serve --listen tcp/127.0.0.1:PORT``: serve an emulator over the
  Zenoh CAN bus to other processes.
"""

from __future__ import annotations

import json
import os
import sys

from v15base.errors import UserError
from v15base.text_file import decode_text, read_text_file

__all__ = ["register"]


def _read_script(path: str) -> tuple[str, str]:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from io_emulator.script import MAX_TEXT

    if path == "-":
        stream = getattr(sys.stdin, "buffer", None)      # text only when replaced (tests)
        data = stream.read(MAX_TEXT + 1) if stream is not None else \
            sys.stdin.read(MAX_TEXT + 1).encode("utf-8", "surrogatepass")
        return decode_text(data, "<stdin>", MAX_TEXT, "a script"), "<stdin>"
    return read_text_file(path, MAX_TEXT, "a script"), str(path)


def _format(record: dict) -> str:
    if "summary" in record:
        s = record["summary"]
        q = ", ".join(f"{x:.4f}" for x in s["q"])
        return (f"t={s['t_ms']} ms: {s['reads']} reads ({s['read_errors']} refused), "
                f"{s['writes']} writes ({s['refused_writes']} refused); servo power "
                f"{'on' if s['servo_powered'] else 'off'}; q = [{q}] rad")
    if "error" in record:
        return f"0x{record['addr']:08x}: bus error: {record['error']}"
    digits = 2 if record["width"] == 8 else 4
    return (f"t={record['t_ms']} ms  read 0x{record['addr']:08x}/{record['width']} = "
            f"0x{record['value']:0{digits}x} ({record['value']})")


def _run(args) -> int:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from io_emulator.fault_injection import load_faults
    from io_emulator.hardware import HardwareEmulator
    from io_emulator.script import parse_script, run_script

    text, source = _read_script(args.script)
    commands = parse_script(text, source)
    faults = load_faults(args.faults) if args.faults else None
    with HardwareEmulator(args.robot, seed=args.seed, faults=faults) as hw:
        for record in run_script(commands, hw):
            print(json.dumps(record) if args.json else _format(record), flush=False)
    sys.stdout.flush()
    return 0


def _map(args) -> int:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from io_emulator.hardware import HardwareEmulator

    with HardwareEmulator(args.robot) as hw:
        rows = hw.describe()
    rows.sort(key=lambda r: (r["addr"], r["width"], r["direction"]))
    for r in rows:
        if args.json:
            print(json.dumps(r))
        else:
            print(f"0x{r['addr']:08x} {r['width']:>2} {r['direction']}  {r['name']:<26} "
                  f"{r['description']}")
    return 0


def _serve(args) -> int:

    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from hil_interface.zenoh_config import (
        ROUTER_ENV,
        check_channel,
        check_endpoint,
        check_listen_free,
        check_router_endpoint,
    )
    from io_emulator.server import serve

    listen = [check_endpoint(e) for e in args.listen]
    connect = [check_endpoint(e) for e in args.connect]
    router = None
    if args.zenoh_router:
        router = os.environ[ROUTER_ENV] = check_router_endpoint(args.zenoh_router)
    elif os.environ.get(ROUTER_ENV, "").strip():
        router = check_router_endpoint(os.environ[ROUTER_ENV].strip())
    if router is not None and (listen or connect):
        raise UserError("serve: --listen / --connect have no effect with a Zenoh router "
                        f"({router}): give one or the other")
    if router is None and not listen and not connect:
        raise UserError("serve: give --listen tcp/127.0.0.1:PORT (or --connect, or "
                        "--zenoh-router tcp/HOST:PORT)")
    if not 0 <= args.node <= 127:
        raise UserError(f"--node {args.node}: a CAN node number is 0..127")
    check_channel(args.channel)
    for e in listen:
        check_listen_free(e, f"--listen {e}")
    print(json.dumps({"serving": args.channel, "listen": listen, "connect": connect,
                      "router": router, "relay": args.relay}), flush=True)
    try:
        stats = serve(args.channel, listen, connect, args.robot, args.seed,
                      args.realtime, args.node, relay=args.relay)
    except KeyboardInterrupt:
        return 0
    print(json.dumps({"stats": stats.as_dict()}))
    return 0


def register(sub) -> None:
    io = sub.add_parser("io", help="the emulated I/O hardware (Reis cards, RTI-600, force board)")
    io_sub = io.add_subparsers(dest="io_command", metavar="ACTION")
    io_sub.required = True

    r = io_sub.add_parser("run", help="run a register script against a fresh emulator",
                          description="Run a register script (write/read/advance/set-input/"
                                      "set-force/fault lines; docs/io_script.md) in virtual time.")
    r.add_argument("script", help="script file ('-' for standard input)")
    r.add_argument("--json", action="store_true",
                   help="one JSON object per read and refused write, then a summary object")
    r.add_argument("--robot", default="v15", help="robot of robots.toml (default v15)")
    r.add_argument("--seed", type=int, default=0, help="seed of power-up counts and noise")
    r.add_argument("--faults", metavar="FILE", help="faults to apply (TOML or JSON, docs/faults.md)")
    r.set_defaults(func=_run)

    m = io_sub.add_parser("map", help="list every register of the bus")
    m.add_argument("--json", action="store_true", help="one JSON object per register")
    m.add_argument("--robot", default="v15")
    m.set_defaults(func=_map)

    s = io_sub.add_parser("serve", help="serve an emulator over the Zenoh CAN bus")
    s.add_argument("--channel", default="v15/can0", help="Zenoh key prefix of the bus")
    s.add_argument("--listen", action="append", default=[], metavar="tcp/127.0.0.1:PORT")
    s.add_argument("--connect", action="append", default=[], metavar="tcp/127.0.0.1:PORT")
    s.add_argument("--robot", default="v15")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--node", type=int, default=1, help="node number of the emulator (0-127)")
    s.add_argument("--realtime", action="store_true",
                   help="advance virtual time with the wall clock")
    s.add_argument("--zenoh-router", metavar="tcp/HOST:PORT",
                   help="be a client of this Zenoh router instead of --listen / --connect "
                        "(sets V15_ZENOH_ROUTER; every bus of the channel sees every frame)")
    s.add_argument("--no-relay", dest="relay", action="store_false",
                   help="do not forward frames between the buses connected to this one (by "
                        "default the server's bus is the channel's hub: a logger connected to it "
                        "sees the requests of the other buses too)")
    s.set_defaults(func=_serve)
