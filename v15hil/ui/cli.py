"""``v15 ui``: the operator interface as a local web page (docs/ui.md).

Attaches to the system running on ``--base-port N`` (default 7447) when one
answers there; otherwise starts one itself (the options of ``v15 run``; real
time by default, ``--lockstep`` with ``--duration``). Serves on
``127.0.0.1:--port``; a remote bind needs ``--host ADDRESS --allow-remote
--token TOKEN`` (``--token auto`` makes one). Stops on Ctrl-C or SIGTERM (an own
system is stopped in order: servo power off first).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from v15base.errors import UserError

__all__ = ["register", "serve"]

DEFAULT_PORT = 8047


def _bridge(args):
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from runtime.run_config import Ports
    from station.process_cli import config_from_args, zenoh_access_from_args
    from v15hil.ui.bridge import Bridge, probe

    if args.system != "new":
        ports = Ports.from_base(args.base_port if args.base_port is not None else 7447)
        session = probe(ports, args.prefix, timeout_s=args.probe_s,
                        credentials=zenoh_access_from_args(args))
        if session is not None:
            return Bridge.attach(session, args.prefix, args.robot)
        if args.system == "attach":
            raise UserError(f"no system answers on ports {ports.hardware}..{ports.cpu2} (prefix "
                            f"{args.prefix!r}) to these credentials: start one with `v15 run "
                            f"--base-port {ports.supervisor} --credentials FILE` and give the "
                            "same --credentials FILE here, or leave out --attach")
    cfg = config_from_args(args, supervised=True)
    if args.base_port is None:
        cfg = cfg.replace(ports=Ports.free())
    record = Path(args.record) if args.record else None
    return Bridge.own(cfg, record=record)


async def serve(args) -> int:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    import asyncio

    from v15hil.ui.operator import Operator
    from v15hil.ui.server import UiServer, check_bind, new_token

    token = new_token() if args.token == "auto" else args.token
    host = check_bind(args.host, args.allow_remote, token)
    bridge = await asyncio.to_thread(_bridge, args)
    operator = Operator(bridge, Path(args.setpoints_dir), Path(args.data_dir))
    server = UiServer(bridge, operator, host, args.port, token)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for s in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(s, stop.set)
    try:
        try:
            await server.start()
        except OSError as exc:
            raise UserError(f"cannot serve on {host}:{args.port}: {exc.strerror}") from None
        print(f"v15 ui: {server.url()}  ({bridge.system_text}; Ctrl-C to stop)", flush=True)
        await stop.wait()
    finally:
        print("v15 ui: stopping", file=sys.stderr, flush=True)
        await server.stop()
        await asyncio.to_thread(bridge.close)
        if bridge.summary is not None:
            print(f"v15 ui: {bridge.system_text}", flush=True)
    return 0


def _ui(args) -> int:
    if not 1 <= args.port <= 65535:
        raise UserError(f"--port {args.port}: expected 1..65535")
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    import asyncio

    return asyncio.run(serve(args))


def register(sub) -> None:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from station.process_cli import add_law_param_option, add_run_options

    p = sub.add_parser("ui", help="the operator interface as a local web page",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"HTTP port (default {DEFAULT_PORT})")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1; another needs --allow-remote "
                        "and --token)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a non-loopback --host (with an access token)")
    p.add_argument("--token", metavar="TOKEN",
                   help="access token every request must carry ('auto': make one)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--attach", dest="system", action="store_const", const="attach",
                       help="only attach to a running system (error if none answers)")
    which.add_argument("--new", dest="system", action="store_const", const="new",
                       help="always start a system of its own")
    p.set_defaults(system="auto")
    p.add_argument("--probe-s", type=float, default=1.5, metavar="S",
                   help="how long to look for a running system (default 1.5 s)")
    p.add_argument("--setpoints-dir", default=".", metavar="DIR",
                   help="folder whose setpoint files (*.sp, *.txt, *.csv) the file planner "
                        "offers (default .)")
    p.add_argument("--data-dir", default="ui-data", metavar="DIR",
                   help="folder of F/T data collections (default ui-data)")
    p.add_argument("--record", metavar="PATH",
                   help="an own system's recording (default recordings/run-<time>.mcap)")
    add_run_options(p, process=False)
    add_law_param_option(p)
    p.set_defaults(func=_ui)
