"""``v15 process NAME``: one process of a run on its own (hardware, cpu0,
cpu1, cpu2), for running them in separate terminals or on several hosts, and
``v15 process router`` (a Zenoh router for several hosts).

The processes of one run must agree on ``--base-port`` (ports N .. N+6, see
:class:`~runtime.run_config.Ports`), ``--mode``, ``--prefix``,
``--robot`` and ``--q-start``. The hardware starts the run when the
processes of ``--expect`` are ready; in lockstep it also needs
``--duration``. ``--param NAME=VALUE`` sets CPU_2's law parameters as in
``v15 run`` (read by the same :func:`config_from_args`). Every process, and
the router, is given the same ``--credentials FILE`` (``v15 credentials
FILE`` makes one): a session without it is not admitted (docs/zenoh_layout.md,
Trust boundary). docs/runtime.md shows whole sessions.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import time
from typing import TYPE_CHECKING

from runtime.run_names import PLANNERS
from v15base import log
from v15base.errors import UserError

if TYPE_CHECKING:
    from runtime.run_config import RunConfig

__all__ = ["add_law_param_option", "add_run_options", "config_from_args", "parse_params",
           "register_process", "zenoh_access_from_args"]


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise UserError(f"{what} {text!r}: expected {n} comma-separated numbers") from None
    if len(v) != n:
        raise UserError(f"{what} {text!r}: expected {n} comma-separated numbers")
    return v


def _param(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise UserError(f"--set {text!r}: expected NAME=VALUE (VALUE in JSON, e.g. "
                        "amplitude=[0.1,0,0])")
    k, v = text.split("=", 1)
    try:
        value = json.loads(v)
    except ValueError:
        value = v
    return k.strip(), value


def add_run_options(p: argparse.ArgumentParser, process: bool) -> None:
    """The options shared by ``v15 run`` and ``v15 process``."""
    time = p.add_mutually_exclusive_group()
    time.add_argument("--realtime", dest="mode", action="store_const", const="realtime",
                      help="pace every periodic task on the monotonic clock (default)")
    time.add_argument("--lockstep", dest="mode", action="store_const", const="lockstep",
                      help="virtual time: deterministic, as fast as the machine allows")
    p.set_defaults(mode="realtime")
    p.add_argument("--no-process-image", dest="process_image", action="store_false",
                   help="lockstep: every register access as a CAN round trip, none with the "
                        "ticks (the same run, slower; docs/runtime.md)")
    p.add_argument("--planner", choices=PLANNERS, default="hold", help="path planner (default hold)")
    p.add_argument("--setpoints", metavar="FILE", help="setpoint file of the file planner")
    p.add_argument("--set", dest="params", action="append", default=[], metavar="NAME=VALUE",
                   help="a planner parameter, e.g. --set amplitude=[0.2,0.1,0] --set frequency=0.5")
    p.add_argument("--controller", default="pi", help="controller law (default pi)")
    p.add_argument("--duration", type=float, metavar="S", help="run length in seconds")
    p.add_argument("--period-ms", type=int, default=10, help="controller period (default 10 ms)")
    p.add_argument("--planner-period-ms", type=int, default=10,
                   help="path planner period (default 10 ms; a setpoint file sets its own)")
    p.add_argument("--homing", choices=("skip", "run"), default="skip",
                   help="skip: the arm starts homed at the start posture; run: home first")
    p.add_argument("--robot", default="v15")
    p.add_argument("--q-start", metavar="Q1,Q2,Q3", help="start posture (rad)")
    p.add_argument("--seed", type=int, default=0, help="seeds the emulator's noise")
    p.add_argument("--loopread", default="motor", metavar="DEV,...",
                   help="CPU_0 devices looped from the start (default motor; '' for none)")
    p.add_argument("--prefix", default="v15", help="Zenoh key prefix (default v15)")
    p.add_argument("--nice", type=int, default=0, metavar="N",
                   help="real time: change the processes' niceness by N (e.g. -10 for a "
                        "higher priority; needs the privilege)")
    p.add_argument("--rt-priority", type=int, default=-1, metavar="N",
                   help="real time: run the processes under the SCHED_FIFO scheduler at "
                        "priority N (1..99; needs root or CAP_SYS_NICE; 0: the normal "
                        "scheduler; default: 20 where permitted, else 0)")
    p.add_argument("--base-port", type=int, metavar="N",
                   help="loopback ports N..N+6" + (" (default 7447)" if process else
                                                   " (default: free ports)"))
    p.add_argument("--zenoh-router", metavar="tls/HOST:PORT",
                   help="several hosts: every session is a client of this Zenoh router "
                        "(sets V15_ZENOH_ROUTER; see docs/runtime.md)")
    p.add_argument("--credentials", metavar="FILE",
                   help="the run's Zenoh credentials (USER:PASSWORD, mode 0600; sets "
                        "V15_ZENOH_CREDENTIALS; `v15 credentials FILE` makes one)"
                        + ("; required" if process else "; default: new ones for this run")
                        + " (docs/zenoh_layout.md, Trust boundary)")
    p.add_argument("--zenoh-tls", metavar="DIR",
                   help="several hosts: the TLS keys (ca.pem, cert.pem, key.pem) of the "
                        "router's tls/ endpoint (sets V15_ZENOH_TLS)")


def add_law_param_option(p: argparse.ArgumentParser) -> None:
    """``--param NAME=VALUE`` of ``v15 process``: the controller law's
    parameters, the option ``v15 run`` has (with ``--scenario`` there), into
    the same ``impedance_params`` that :func:`config_from_args` reads."""
    p.add_argument("--param", dest="impedance_params", action="append", default=[],
                   metavar="NAME=VALUE", help="cpu2: a parameter of the controller law, e.g. "
                                              "--param b=130 with --controller impedance, "
                                              "--param K_P=4000 with pi (docs/impedance.md)")


def parse_params(items) -> dict:
    """NAME=VALUE strings -> {NAME: value} (numbers and true/false as JSON)."""
    out = {}
    for text in items:
        if "=" not in text:
            raise UserError(f"--param {text!r}: expected NAME=VALUE, e.g. b=130")
        name, value = (s.strip() for s in text.split("=", 1))
        if not name:
            raise UserError(f"--param {text!r}: no name before '='")
        try:
            out[name] = json.loads(value)
        except ValueError:
            out[name] = value
    return out


def zenoh_access_from_args(args) -> str | None:
    """``--zenoh-router``, ``--zenoh-tls`` and ``--credentials`` checked and
    set in this process's environment (the sessions it opens, its CAN buses
    among them, read them there); the credentials file (or the one
    ``V15_ZENOH_CREDENTIALS`` names), or None."""

    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from hil_interface.zenoh_auth import (CREDENTIALS_ENV, TLS_ENV, credentials_from_env,
                                          read_credentials, read_tls)
    from hil_interface.zenoh_config import ROUTER_ENV, check_router_endpoint

    if args.zenoh_router:
        os.environ[ROUTER_ENV] = check_router_endpoint(args.zenoh_router)
    if args.zenoh_tls:
        read_tls(args.zenoh_tls)
        os.environ[TLS_ENV] = os.path.abspath(args.zenoh_tls)
    if args.credentials:
        path = read_credentials(os.path.abspath(args.credentials)).path
        os.environ[CREDENTIALS_ENV] = path
        return path
    given = credentials_from_env()
    return None if given is None else given.path


def config_from_args(args, supervised: bool) -> RunConfig:
    """The RunConfig of ``v15 run`` / ``v15 process`` arguments; ``--param``
    (``impedance_params``, when the parser has it) gives the law's
    parameters, checked here (a UserError naming a bad one)."""
    # deferred: start-up cost (numpy, msgspec, zenoh: `v15` builds this parser; docs/runtime.md)
    from runtime.run_config import Ports, RunConfig

    credentials = zenoh_access_from_args(args)
    if args.base_port is not None:
        ports = Ports.from_base(args.base_port)
    else:
        ports = Ports.from_base(7447) if not supervised else Ports.free()
    loop = tuple(x.strip() for x in args.loopread.split(",") if x.strip())
    expect = getattr(args, "expect", "cpu0,cpu1,cpu2")
    config = RunConfig(
        ports=ports, mode=args.mode, prefix=args.prefix, robot=args.robot,
        q_start=_floats(args.q_start, 3, "--q-start") if args.q_start else None,
        seed=args.seed, duration_s=args.duration, controller=args.controller,
        controller_params=parse_params(getattr(args, "impedance_params", None) or []),
        controller_period_ms=args.period_ms, homing=args.homing, planner=args.planner,
        planner_params=dict(_param(t) for t in args.params), setpoints=args.setpoints,
        planner_period_ms=args.planner_period_ms, loopread=loop,
        expect=tuple(x for x in expect.split(",") if x), supervised=supervised, nice=args.nice,
        rt_priority=args.rt_priority, external=tuple(getattr(args, "external", None) or ()),
        process_image=args.process_image, credentials=credentials)
    # deferred: start-up cost (the laws import scipy and pinocchio; `v15` builds this parser)
    from controller.law import check_law

    check_law(config)     # the law's name and parameters, before any process starts
    return config


def _process(args) -> int:
    if args.name == "router":
        return _router(args)
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from station.processes import process_main
    from station.run import prepare

    cfg = prepare(config_from_args(args, supervised=False), need_end=args.name == "hardware")
    if cfg.credentials is None:
        raise UserError("v15 process: give the run's --credentials FILE (the same file to "
                        "every process; `v15 credentials FILE` makes one; "
                        "docs/zenoh_layout.md, Trust boundary)")
    log.configure(args.name)      # its records name the process it plays
    return int(process_main(args.name)(cfg) or 0)


def _router(args) -> int:
    """A Zenoh router (the multi-host hub) until Ctrl-C."""

    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    import zenoh

    from hil_interface.zenoh_config import router_config

    listen = args.listen or ["tcp/127.0.0.1:7446"]
    credentials = zenoh_access_from_args(args)
    session = zenoh.open(router_config(listen, allow_remote=args.allow_remote,
                                       credentials=credentials))
    stopped = []      # set by the handler: no lock there
    signal.signal(signal.SIGTERM, lambda *_: stopped.append(True))
    print(f"zenoh router listening on {', '.join(listen)} (Ctrl-C to stop)", flush=True)
    try:
        with contextlib.suppress(KeyboardInterrupt):     # Ctrl-C: the normal way to stop it
            while not stopped:
                time.sleep(0.1)
    finally:
        session.close()
    return 0


def register_process(sub) -> None:
    p = sub.add_parser("process", help="run one process of a run (hardware, cpu0, cpu1, cpu2) "
                                       "or a Zenoh router",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", choices=("hardware", "cpu0", "cpu1", "cpu2", "router"))
    add_run_options(p, process=True)
    add_law_param_option(p)
    p.add_argument("--expect", default="cpu0,cpu1,cpu2",
                   help="hardware: start the run when these processes are ready")
    p.add_argument("--listen", action="append", default=[], metavar="tls/HOST:PORT",
                   help="router: listen endpoint (default tcp/127.0.0.1:7446; off this host "
                        "tls/ only, with --zenoh-tls)")
    p.add_argument("--allow-remote", action="store_true",
                   help="router: allow a non-loopback listen endpoint (several hosts)")
    p.set_defaults(func=_process)
