"""Benchmark: one controller cycle's I/O over the Zenoh CAN transport between
two processes.

One cycle = read three encoders and the status register, write three servo
drivers and the watchdog reset: eight transactions, pipelined in one
``RegisterClient.transact``. The emulator runs in a spawned server process
(its CanRegisterServer in thread mode behind a ZenohCanBus listening on a free
loopback port); the client process connects to it.

Reported per run and as the median over runs: median and p99 latency of the
cycle, and of a baseline measured in the same run on the same link - a single
transaction (one status read) round trip - with the ratios cycle / baseline.
Target: cycle p99 <= 1 ms.

``--access`` measures what the trust boundary costs (docs/zenoh_layout.md,
Trust boundary) as an A/B of the same cycle, the variants taking turns in
every round: ``open`` (no credentials: the baseline), ``credentials`` (the
run's usrpwd credentials on both sessions: a run on one host), and through a
Zenoh router with credentials, on plain TCP (``router-tcp``) and on mutual TLS
(``router-tls``, the keys made by the ``openssl`` command: several hosts); each
variant's medians over the rounds and its ratio to ``open``.

    .venv/bin/python benchmarks/bench_io_zenoh.py [--cycles 10000] [--runs 3] [--json]
    .venv/bin/python benchmarks/bench_io_zenoh.py --access all [--cycles 3000 --runs 5]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TARGET_P99_MS = 1.0
ACCESS = ("open", "credentials", "router-tcp", "router-tls")


def _server(channel: str, endpoint: str, ready, stop) -> None:
    from io_emulator.server import serve

    serve(channel, listen=[endpoint], stop=stop, ready=ready)


def _percentile(sorted_values: list[float], p: float) -> float:
    k = min(len(sorted_values) - 1, max(0, round(p / 100.0 * (len(sorted_values) - 1))))
    return sorted_values[k]


def _measure(client, ops, n: int) -> dict:
    lat = []
    transact = client.transact
    for _ in range(n):
        t0 = time.perf_counter()
        results = transact(ops)
        lat.append(time.perf_counter() - t0)
        if not all(r.ok for r in results):
            raise RuntimeError(f"a transaction failed: {results}")
    lat.sort()
    return {"median_ms": 1e3 * statistics.median(lat), "p99_ms": 1e3 * _percentile(lat, 99),
            "max_ms": 1e3 * lat[-1]}


def cycle_ops():
    from hil_interface import addresses as A
    from hil_interface.registers import RegisterRead as R, RegisterWrite as W

    return ([R(A.ENCODER[i], 16) for i in range(3)] + [R(A.STATUS_CARD0, 8)]
            + [W(A.SERVO_DRIVER[i], 16, 0) for i in range(3)]
            + [W(A.WATCHDOG_CARD0, 8, 0xFF)])


@contextlib.contextmanager
def access(variant: str, folder: Path):
    """The environment of ``variant`` (see the module text), in this process
    and the server it spawns; a router of it open meanwhile, in this process."""
    import zenoh

    from hil_interface.zenoh_auth import CREDENTIALS_ENV, TLS_ENV
    from hil_interface.zenoh_config import ROUTER_ENV, free_port, router_config

    env = {}
    if variant != "open":
        env[CREDENTIALS_ENV] = str(folder / "credentials")
    if variant == "router-tls":
        env[TLS_ENV] = str(folder / "tls")
    saved = {k: os.environ.get(k) for k in (CREDENTIALS_ENV, TLS_ENV, ROUTER_ENV)}
    os.environ.update(env)
    router = None
    try:
        if variant.startswith("router-"):
            scheme = variant.split("-", 1)[1]
            endpoint = f"{scheme}/127.0.0.1:{free_port()}"
            router = zenoh.open(router_config([endpoint], allow_remote=True))
            os.environ[ROUTER_ENV] = endpoint.replace("127.0.0.1", "localhost")
        yield
    finally:
        if router is not None:
            router.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def one_run(cycles: int, warmup: int) -> dict:
    from hil_interface import addresses as A
    from hil_interface.client import RegisterClient
    from hil_interface.registers import RegisterRead
    from hil_interface.transports.can_bus import CanTransport
    from hil_interface.transports.zenoh_can import ZenohCanBus
    from hil_interface.zenoh_config import ROUTER_ENV, free_port, loopback_endpoint

    ctx = mp.get_context("spawn")
    endpoint = loopback_endpoint(free_port())
    channel = f"bench/can{endpoint.rsplit(':', 1)[1]}"
    routed = bool(os.environ.get(ROUTER_ENV))           # --access router-*: no endpoints
    ready, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_server, args=(channel, endpoint, ready, stop), daemon=True)
    proc.start()
    try:
        if not ready.wait(60):
            raise RuntimeError("server process did not start")
        # (a client of a router has no peers: wait_ready below waits for the server)
        with ZenohCanBus(channel=channel, connect=[] if routed else [endpoint],
                         wait_for_peer_s=0 if routed else 10) as bus:
            client = RegisterClient(CanTransport(bus, timeout_s=0.1))
            client.wait_ready(10)
            ops = cycle_ops()
            _measure(client, ops, warmup)
            cycle = _measure(client, ops, cycles)
            base = _measure(client, [RegisterRead(A.STATUS_CARD0, 8)], cycles)
            stats = client.stats.as_dict()
    finally:
        stop.set()
        proc.join(10)
        if proc.is_alive():
            proc.terminate()
            proc.join(5)
    return {"cycle": cycle, "baseline_single": base,
            "ratio_median": cycle["median_ms"] / base["median_ms"],
            "ratio_p99": cycle["p99_ms"] / base["p99_ms"], "client": stats}


def inprocess_cycle(cycles: int) -> dict:
    from hil_interface.client import RegisterClient
    from io_emulator.hardware import HardwareEmulator
    from hil_interface.transports.inprocess import InProcessTransport

    with HardwareEmulator() as hw:
        return _measure(RegisterClient(InProcessTransport(hw)), cycle_ops(), cycles)


def access_ab(variants: list[str], runs: int, cycles: int, warmup: int) -> dict:
    """Each variant's cycle medians over ``runs`` rounds (the variants take
    turns in a round) and their ratios to the first variant's."""
    from hil_interface.zenoh_auth import write_credentials, write_tls_keys

    per: dict[str, list[dict]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_credentials(folder / "credentials")
        if "router-tls" in variants:
            write_tls_keys(folder / "tls")
        for _ in range(runs):
            for v in variants:
                with access(v, folder):
                    per[v].append(one_run(cycles, warmup)["cycle"])
    med = {v: {k: statistics.median(r[k] for r in rs) for k in ("median_ms", "p99_ms")}
           for v, rs in per.items()}
    base = med[variants[0]]
    out = {v: dict(m, ratio_median=m["median_ms"] / base["median_ms"],
                   ratio_p99=m["p99_ms"] / base["p99_ms"], per_run=per[v])
           for v, m in med.items()}
    if "router-tcp" in med and "router-tls" in med:      # TLS's own share, router for router
        out["router-tls"]["tls_over_tcp_median"] = (med["router-tls"]["median_ms"]
                                                    / med["router-tcp"]["median_ms"])
    return out


def _access_main(args) -> int:
    variants = list(ACCESS) if args.access == "all" else ["open", args.access]
    result = access_ab(variants, args.runs, args.cycles, args.warmup)
    if args.json:
        print(json.dumps({"benchmark": "io_zenoh_access", "cycles_per_run": args.cycles,
                          "runs": args.runs, "variants": result}, indent=2))
        return 0
    print(f"Zenoh CAN cycle by access, {args.cycles} cycles x {args.runs} rounds "
          f"(medians of the rounds; ratio to {variants[0]})")
    for v, r in result.items():
        print(f"  {v:<12} median {r['median_ms']:.3f} ms (x{r['ratio_median']:.3f}), "
              f"p99 {r['p99_ms']:.3f} ms (x{r['ratio_p99']:.3f})"
              + (f"; TLS / tcp router x{r['tls_over_tcp_median']:.3f}"
                 if "tls_over_tcp_median" in r else ""))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--access", choices=ACCESS[1:] + ("all",),
                    help="A/B of the trust boundary's cost against open sessions (see above)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.access:
        return _access_main(args)
    runs = [one_run(args.cycles, args.warmup) for _ in range(args.runs)]
    med = lambda f: statistics.median(f(r) for r in runs)  # noqa: E731
    summary = {
        "benchmark": "io_zenoh_cycle",
        "cycles_per_run": args.cycles,
        "runs": args.runs,
        "cycle_median_ms": med(lambda r: r["cycle"]["median_ms"]),
        "cycle_p99_ms": med(lambda r: r["cycle"]["p99_ms"]),
        "baseline_single_median_ms": med(lambda r: r["baseline_single"]["median_ms"]),
        "baseline_single_p99_ms": med(lambda r: r["baseline_single"]["p99_ms"]),
        "ratio_median": med(lambda r: r["ratio_median"]),
        "ratio_p99": med(lambda r: r["ratio_p99"]),
        "inprocess_cycle_median_ms": inprocess_cycle(args.cycles)["median_ms"],
        "target_p99_ms": TARGET_P99_MS,
        "per_run": runs,
    }
    summary["meets_target"] = summary["cycle_p99_ms"] <= TARGET_P99_MS
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"Zenoh CAN, 8 transactions per cycle, {args.cycles} cycles x {args.runs} runs")
        for i, r in enumerate(runs):
            print(f"  run {i + 1}: cycle median {r['cycle']['median_ms']:.3f} ms, "
                  f"p99 {r['cycle']['p99_ms']:.3f} ms; single transaction median "
                  f"{r['baseline_single']['median_ms']:.3f} ms, p99 "
                  f"{r['baseline_single']['p99_ms']:.3f} ms")
        print(f"  median of runs: cycle median {summary['cycle_median_ms']:.3f} ms, "
              f"p99 {summary['cycle_p99_ms']:.3f} ms (target <= {TARGET_P99_MS} ms: "
              f"{'met' if summary['meets_target'] else 'NOT met'})")
        print(f"  ratio cycle / single transaction: median {summary['ratio_median']:.2f}, "
              f"p99 {summary['ratio_p99']:.2f}")
        print(f"  in-process transport, same cycle: median "
              f"{summary['inprocess_cycle_median_ms'] * 1e3:.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
