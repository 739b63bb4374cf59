"""Benchmark: the four processes of ``v15 run``.

1. Real time: a run of ``--realtime-s`` seconds (default 60) with the
   sinewave planner; per periodic task the jitter p50 / p99 / max (lateness
   of the task starts against their absolute deadlines) and the missed
   cycles. Target: p99 <= 1 ms and no missed cycles on an idle machine.
   Baseline, run alongside: a bare 1 kHz task in a process of its own (the
   same scheduler and priority as the hardware clock, no Zenoh, no work),
   whose misses are the machine's own.
2. Lockstep: ``--lockstep-s`` seconds (default 20) of sinewave motion, as
   fast as the processes go: the speed (virtual over wall time of the run
   only: from the start message to the last tick's recording, timed here),
   the start-up (spawning the four processes until the start, FMU load and
   Zenoh sessions included) and the clock master's own time from its first
   tick to its last, each the median over ``--runs`` runs, and as the
   baseline measured in the same run the in-process runner of
   station/in_process.py on the same setpoints (in-process transport and
   python-can's virtual bus). Target: >= 10x real time. Where the wall time
   of a lockstep tick goes (the clock master waiting for the tasks,
   advancing the plant, publishing) is reported too, and the CPU time each
   process spends per 10 ms period of the run (hardware, cpu0, cpu1, cpu2
   and the recorder, which runs in the supervisor: this benchmark's own
   process), from /proc over the run (start message to the end), divided
   by the periods. Ten times real time on 2 cores needs their sum under 2 ms.

3. Start-up: ``Run.start()`` of a lockstep run (spawn of the four
   processes until all four liveliness tokens and the start are seen), per
   process the seconds from the spawn to its token, its phases
   (interpreter, imports, session, plant or emulator answering, ready: the
   processes' own marks, runtime/startup.py) and the CPU time it used until
   then (/proc; the supervisor's own too: two cores share it all), the stop
   (``Run.stop()``: servo off, statistics, the processes stopped, the
   recording closed), and ``v15 run --lockstep --duration 10`` whole, as a
   user runs it (wall seconds, start-up and stop included, and what of it
   is not the run itself: the summary's ``wall_s``); medians over
   ``--runs``. Baselines in the same run: the spawn of an idle child
   (multiprocessing "spawn", until it has exited) and a bare ``python -c
   "import zenoh"``. Targets: the four ready in <= 1 s, the 10 s run in
   <= 2.5 s.

    .venv/bin/python benchmarks/bench_runtime.py [--realtime-s 60] [--lockstep-s 20] [--runs 3] [--json]
    .venv/bin/python benchmarks/bench_runtime.py --skip-realtime --skip-lockstep --startup
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import report  # noqa: E402

TARGET_P99_MS = 1.0
TARGET_SPEED = 10.0
TARGET_READY_S = 1.0
TARGET_RUN10_S = 2.5
SINE = {"amplitude": [0.2, 0.1, 0.1], "frequency": [0.25, 0.25, 0.25]}


def probe(seconds: float, nice: int, rt_priority: int, out) -> None:
    """The baseline of the real-time figures: a bare 1 kHz task (no Zenoh, no
    work) paced by the same scheduler at the same priority as the hardware
    clock, in a process of its own; what it misses, the machine missed."""
    import threading

    from runtime.pacing import RealtimeScheduler, Task, set_priority
    from v15base.child_process import die_with_parent

    die_with_parent()
    set_priority(nice, rt_priority)
    sched = RealtimeScheduler(time.monotonic())
    task = Task("probe.1kHz", 1, lambda t_ms: None)
    sched.add(task)
    timer = threading.Timer(seconds, sched.stop)
    timer.start()
    sched.run()
    out.put(task.stats())


PROCESSES = ("hardware", "cpu0", "cpu1", "cpu2")
_CLK_TCK = None


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of process ``pid`` so far (/proc/PID/stat)."""
    import os

    global _CLK_TCK
    if _CLK_TCK is None:
        _CLK_TCK = os.sysconf("SC_CLK_TCK")
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK     # utime, stime


def cpu_times(run) -> dict:
    """{process: CPU seconds so far} of the run's four processes and of this
    one (the supervisor, where the recorder runs)."""
    import resource

    out = {}
    for name in PROCESSES:
        pid = run.supervisor.pid(name)
        try:
            out[name] = cpu_seconds(pid) if pid is not None else None
        except FileNotFoundError:       # the process is gone: no figure for it
            out[name] = None
    ru = resource.getrusage(resource.RUSAGE_SELF)
    out["recorder"] = ru.ru_utime + ru.ru_stime
    return out


def _run(mode: str, seconds: float, folder: Path, name: str, nice: int = 0,
         rt_priority: int = 0, with_probe: bool = False,
         process_image: bool = True) -> tuple[dict, dict]:
    """(summary, hardware stats) of one run; the hardware stats get
    ``startup_s`` and ``run_s`` (wall seconds) of this run, ``cpu_s`` (CPU
    seconds of each process over the run, start-up excluded), and with
    ``with_probe`` the bare 1 kHz probe's stats (``probe``), run alongside."""
    import multiprocessing

    from station.run import Run
    from runtime.run_config import Ports, RunConfig
    from runtime.zenoh_layout import request

    cfg = RunConfig(ports=Ports.free(), mode=mode, duration_s=seconds, planner="sinewave",
                    planner_params=SINE, nice=nice, rt_priority=rt_priority,
                    process_image=process_image)
    run = Run(cfg, record=folder / f"{name}.mcap")
    prober = out = None
    try:
        t0 = time.perf_counter()
        run.start()
        t1 = time.perf_counter()
        cpu0 = cpu_times(run)
        if with_probe:
            ctx = multiprocessing.get_context("spawn")
            out = ctx.Queue()
            prober = ctx.Process(target=probe, args=(seconds, nice, rt_priority, out), daemon=True)
            prober.start()
        run.wait()
        t2 = time.perf_counter()
        cpu1 = cpu_times(run)
        hw = request(run.session, run.layout.control("hardware"), {"command": "stats"})
        hw["cpu2_stats"] = request(run.session, run.layout.control("cpu2"), {"command": "stats"})
        summary = run.stop()
        if prober is not None:
            hw["probe"] = out.get(timeout=seconds + 30)
    finally:
        if prober is not None:
            prober.join(timeout=5)
            if prober.is_alive():
                prober.kill()
        run.close()
    hw = dict(hw, startup_s=t1 - t0, run_s=t2 - t1,
              cpu_s={k: None if cpu0[k] is None or cpu1[k] is None else cpu1[k] - cpu0[k]
                     for k in cpu0})
    return summary, hw


def realtime(seconds: float, folder: Path, nice: int = 0, rt_priority: int = 0) -> dict:
    s, hw = _run("realtime", seconds, folder, "realtime", nice, rt_priority, with_probe=True)
    tasks = {f"{p}/{n}": {k: t[k] for k in ("period_ms", "cycles", "missed", "p50_ms", "p99_ms",
                                            "max_ms")}
             for p, ts in s["tasks"].items() for n, t in ts.items()}
    worst_p99 = max(t["p99_ms"] for t in tasks.values())
    ex = hw["cpu2_stats"].get("register_exchanges") or {}
    n = ex.get("exchanges") or 0
    return {"cpu2_register_exchanges": n, "cpu2_exchanges_per_cycle": round(n / max(s["cycles"], 1), 2),
            "cpu2_round_trip_ms_mean": round(ex["exchange_s"] / n * 1e3, 3) if n else None,"duration_s": s["duration_s"], "controller_cycles": s["cycles"],
            "missed_cycles": s["missed_cycles"], "stale_setpoints": s["stale_setpoints"],
            "jitter_ms": s["jitter_ms"], "tasks": tasks, "faults": s["faults"],
            "probe": {k: hw["probe"][k] for k in ("period_ms", "cycles", "missed", "p50_ms",
                                                  "p99_ms", "max_ms")},
            "target_p99_met": worst_p99 <= TARGET_P99_MS and s["missed_cycles"] == 0}


def baseline(seconds: float, transport: str) -> float:
    """Speed of the in-process runner on the same motion."""
    import numpy as np

    from controller import signals as S
    from station.in_process import InProcessRunner

    n = int(round(seconds * 100))
    with InProcessRunner(transport=transport) as r:
        sp = S.sinewave(r.q_start, SINE["amplitude"], SINE["frequency"], np.zeros(3), n)
        t0 = time.perf_counter()
        r.run(sp)
        return seconds / (time.perf_counter() - t0)


def lockstep(seconds: float, runs: int, folder: Path) -> dict:
    speeds, run_s, startup_s, master_s, base_in, base_can, walls = [], [], [], [], [], [], []
    faults, cpu, rt_speeds, rt_cpu = [], [], [], []
    for k in range(runs):
        # the baseline of the process image, same round: every access a round trip
        _, hw_rt = _run("lockstep", seconds, folder, f"lockstep-rt{k}", process_image=False)
        rt_speeds.append(round(seconds / hw_rt["run_s"], 3))
        rt_cpu.append(hw_rt["cpu_s"])
        s, hw = _run("lockstep", seconds, folder, f"lockstep{k}")
        run_s.append(hw["run_s"])
        startup_s.append(hw["startup_s"])
        speeds.append(round(seconds / hw["run_s"], 3))
        if hw.get("lockstep_wall_s"):
            master_s.append(hw["lockstep_wall_s"])
        walls.append(hw.get("lockstep_wall", {}))
        cpu.append(hw["cpu_s"])
        faults += s["faults"]
        base_in.append(baseline(seconds, "inprocess"))
        base_can.append(baseline(seconds, "virtual-can"))
    med = statistics.median(speeds)
    per_period = {k: round(statistics.median(w[k] for w in walls) / (seconds * 100) * 1e3, 3)
                  for k in walls[0]} if walls and walls[0] else {}
    periods = seconds * 100

    def per_period_ms(cpus):
        ms = {}
        for k in cpus[0]:
            got = [c[k] for c in cpus if c[k] is not None]
            ms[k] = round(statistics.median(got) / periods * 1e3, 3) if got else None
        ms["sum"] = round(sum(v for v in ms.values() if v is not None), 3)
        return ms

    cpu_ms = per_period_ms(cpu)
    rt_med = statistics.median(rt_speeds)
    return {"runs": runs, "virtual_s": seconds, "speed_median": med, "speeds": speeds,
            "run_s_median": round(statistics.median(run_s), 3),
            "startup_s_median": round(statistics.median(startup_s), 3),
            "master_s_median": round(statistics.median(master_s), 3) if master_s else None,
            "speed_master_median": round(seconds / statistics.median(master_s), 3) if master_s else None,
            "baseline_single_process_inprocess": statistics.median(base_in),
            "baseline_single_process_virtual_can": statistics.median(base_can),
            "ratio_to_inprocess": round(med / statistics.median(base_in), 3),
            "ratio_to_virtual_can": round(med / statistics.median(base_can), 3),
            "master_ms_per_10ms": per_period, "cpu_ms_per_10ms": cpu_ms, "faults": faults,
            "round_trips_speed_median": rt_med, "round_trips_speeds": rt_speeds,
            "round_trips_cpu_ms_per_10ms": per_period_ms(rt_cpu),
            "ratio_to_round_trips": round(med / rt_med, 3),
            "target_met": med >= TARGET_SPEED}


def _idle() -> None:
    """The baseline child: nothing but the spawn itself."""


def idle_spawn_s() -> float:
    """Seconds to spawn a child that does nothing, until it has exited."""
    import multiprocessing

    t0 = time.perf_counter()
    p = multiprocessing.get_context("spawn").Process(target=_idle)
    p.start()
    p.join()
    return time.perf_counter() - t0


def bare_zenoh_s() -> float:
    """Seconds of a bare ``python -c "import zenoh"``."""
    import subprocess

    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import zenoh"], check=True)
    return time.perf_counter() - t0


def run10_s(folder: Path) -> tuple[float, float]:
    """Wall seconds of ``v15 run --lockstep --duration 10`` (the CLI, whole)
    and of the run itself in it (the summary's ``wall_s``: start to end)."""
    import json
    import subprocess

    from runtime.run_config import Ports

    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "v15hil.cli", "run", "--lockstep", "--duration", "10",
                          "--record", str(folder / "run10.mcap"), "--overwrite", "--quiet",
                          "--json", "--details", "--base-port", str(Ports.free().hardware)],
                         check=True, stdout=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    return wall, float(json.loads(out.stdout)["wall_s"])


def startup(runs: int, folder: Path) -> dict:
    import resource

    from station.run import Run
    from runtime.run_config import Ports, RunConfig

    def own_cpu() -> float:
        ru = resource.getrusage(resource.RUSAGE_SELF)
        return ru.ru_utime + ru.ru_stime

    ready, idle, zen, run10, run10_run, stop = [], [], [], [], [], []
    per_proc, phases, cpu = {}, {}, {}
    for k in range(runs):
        idle.append(idle_spawn_s())
        zen.append(bare_zenoh_s())
        cfg = RunConfig(ports=Ports.free(), mode="lockstep", duration_s=0.2, planner="sinewave",
                        planner_params=SINE)
        run = Run(cfg, record=folder / f"startup{k}.mcap")
        try:
            t0, c0 = time.perf_counter(), own_cpu()
            run.start()
            ready.append(time.perf_counter() - t0)
            at_ready = dict(cpu_times(run), supervisor=own_cpu() - c0)
            at_ready.pop("recorder")
            run.wait()
            t1 = time.perf_counter()
            run.stop()
            stop.append(time.perf_counter() - t1)
        finally:
            run.close()
        for proc, t in run.ready_s.items():
            per_proc.setdefault(proc, []).append(t)
        for proc, st in run.final_stats.items():
            for phase, t in (st.get("startup_s") or {}).items():
                phases.setdefault(proc, {}).setdefault(phase, []).append(t)
        for proc, c in at_ready.items():
            if c is not None:
                cpu.setdefault(proc, []).append(c)
        whole, itself = run10_s(folder)
        run10.append(whole)
        run10_run.append(itself)
    med = statistics.median
    ready_m, idle_m = med(ready), med(idle)
    return {"runs": runs, "ready_s_median": round(ready_m, 3), "ready_s": [round(x, 3) for x in ready],
            "process_ready_s_median": {p: round(med(v), 3) for p, v in sorted(per_proc.items())},
            "phases_s_median": {p: {ph: round(med(v), 3) for ph, v in d.items()}
                                for p, d in sorted(phases.items())},
            "cpu_s_at_ready_median": {p: round(med(v), 3) for p, v in sorted(cpu.items())},
            "cpu_s_at_ready_sum": round(sum(med(v) for v in cpu.values()), 3),
            "stop_s_median": round(med(stop), 3), "stop_s": [round(x, 3) for x in stop],
            "baseline_idle_spawn_s": round(idle_m, 3), "baseline_import_zenoh_s": round(med(zen), 3),
            "ratio_ready_to_idle_spawn": round(ready_m / idle_m, 2),
            "run10_s_median": round(med(run10), 3), "run10_s": [round(x, 3) for x in run10],
            "run10_run_itself_s_median": round(med(run10_run), 3),
            "run10_outside_run_s_median": round(med(a - b for a, b in zip(run10, run10_run)), 3),
            "ratio_run10_to_idle_spawn": round(med(run10) / idle_m, 2),
            "target_ready_met": ready_m <= TARGET_READY_S,
            "target_run10_met": med(run10) <= TARGET_RUN10_S}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--realtime-s", type=float, default=60.0)
    ap.add_argument("--lockstep-s", type=float, default=20.0)
    ap.add_argument("--runs", type=int, default=3, help="lockstep runs (median)")
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--skip-lockstep", action="store_true")
    ap.add_argument("--startup", action="store_true",
                    help="also measure the start-up (--runs times) and a whole 10 s lockstep run")
    ap.add_argument("--nice", type=int, default=0,
                    help="real time: change the processes' niceness (e.g. -10; needs the privilege)")
    ap.add_argument("--rt-priority", type=int, default=0,
                    help="real time: SCHED_FIFO priority of the processes (1..99; needs the privilege)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import os

    with tempfile.TemporaryDirectory(prefix="v15-bench-runtime-") as tmp:
        folder = Path(tmp)
        # the machine's load says how far the real-time figures can be trusted
        results = {"load_average_start": round(os.getloadavg()[0], 2), "cores": os.cpu_count()}
        if not args.skip_realtime:
            results["realtime"] = realtime(args.realtime_s, folder, args.nice, args.rt_priority)
        if not args.skip_lockstep:
            results["lockstep"] = lockstep(args.lockstep_s, args.runs, folder)
        if args.startup:
            results["startup"] = startup(args.runs, folder)
        results["load_average_end"] = round(os.getloadavg()[0], 2)
    if args.json:
        report("runtime", results, True)
        return 0
    print(f"machine: {results['cores']} cores, load average {results['load_average_start']} at "
          f"the start, {results['load_average_end']} at the end")
    if "realtime" in results:
        r = results["realtime"]
        print(f"== real time (niceness {args.nice:+d}, SCHED_FIFO {args.rt_priority or 'off'}): {r['duration_s']:g} s, {r['controller_cycles']} controller cycles, "
              f"{r['missed_cycles']} missed, {r['stale_setpoints']} stale setpoints, "
              f"faults {r['faults'] or 'none'}")
        for name, t in r["tasks"].items():
            print(f"  {name:<24} {t['period_ms']:>3} ms  cycles {t['cycles']:>6}  missed "
                  f"{t['missed']:>4}  jitter p50 {t['p50_ms']:.3f}  p99 {t['p99_ms']:.3f}  "
                  f"max {t['max_ms']:.3f} ms")
        t = r["probe"]
        print(f"  {'baseline: bare 1 kHz probe':<24} {t['period_ms']:>3} ms  cycles {t['cycles']:>6}  "
              f"missed {t['missed']:>4}  jitter p50 {t['p50_ms']:.3f}  p99 {t['p99_ms']:.3f}  "
              f"max {t['max_ms']:.3f} ms (no Zenoh, no work: what it misses, the machine missed)")
        print(f"  cpu2's register round trips (real time keeps them): "
              f"{r['cpu2_exchanges_per_cycle']} per cycle, {r['cpu2_round_trip_ms_mean']} ms "
              f"each (mean)")
        print(f"  target p99 <= {TARGET_P99_MS} ms and no missed cycle: "
              f"{'met' if r['target_p99_met'] else 'not met'}")
    st = results.get("startup")
    if st is not None:
        print(f"== start-up, {st['runs']} runs: the four processes ready in {st['ready_s_median']:.3f} s "
              f"(median; runs {st['ready_s']}), target <= {TARGET_READY_S:g} s: "
              f"{'met' if st['target_ready_met'] else 'not met'}")
        print(f"  baseline, same run: idle child spawned and exited {st['baseline_idle_spawn_s']:.3f} s, "
              f"python -c 'import zenoh' {st['baseline_import_zenoh_s']:.3f} s; ratio "
              f"{st['ratio_ready_to_idle_spawn']}")
        cpu = st["cpu_s_at_ready_median"]
        for proc, ready_s in st["process_ready_s_median"].items():
            phases = st["phases_s_median"].get(proc, {})
            print(f"  {proc:<10} ready {ready_s:.3f} s: "
                  + ", ".join(f"{ph} {t:.3f}" for ph, t in phases.items())
                  + f" (s since the spawn); CPU {cpu.get(proc, float('nan')):.3f} s until ready")
        print(f"  {'supervisor':<10} CPU {cpu.get('supervisor', float('nan')):.3f} s during the "
              f"start; CPU of all five until ready {st['cpu_s_at_ready_sum']:.3f} s (2 cores)")
        print(f"  stop (Run.stop: servo off, statistics, the processes stopped, the recording "
              f"closed): {st['stop_s_median']:.3f} s (median; runs {st['stop_s']})")
        print(f"  v15 run --lockstep --duration 10: {st['run10_s_median']:.3f} s wall (median; runs "
              f"{st['run10_s']}; ratio to the idle spawn {st['ratio_run10_to_idle_spawn']}), target <= "
              f"{TARGET_RUN10_S:g} s: {'met' if st['target_run10_met'] else 'not met'}; the run "
              f"itself {st['run10_run_itself_s_median']:.3f} s, the rest (start-up, stop, the "
              f"command's own start and exit) {st['run10_outside_run_s_median']:.3f} s")
    lk = results.get("lockstep")
    if lk is None:
        return 0
    print(f"== lockstep: {lk['virtual_s']:g} s of motion, {lk['runs']} runs: speed median "
          f"{lk['speed_median']:.2f}x real time (runs {lk['speeds']})")
    print(f"  run {lk['run_s_median']:.3f} s wall (median; start-up excluded), start-up "
          f"{lk['startup_s_median']:.3f} s; the clock master alone {lk['master_s_median']} s "
          f"({lk['speed_master_median']}x); faults {lk['faults'] or 'none'}")
    print(f"  baseline, same run: single-process runner {lk['baseline_single_process_inprocess']:.1f}x "
          f"(in-process), {lk['baseline_single_process_virtual_can']:.1f}x (virtual CAN); "
          f"ratios {lk['ratio_to_inprocess']} and {lk['ratio_to_virtual_can']}")
    print(f"  clock master per 10 ms of virtual time (ms): {lk['master_ms_per_10ms']}")
    print(f"  CPU time per 10 ms period (ms, median of runs; recorder = the supervisor): "
          f"{lk['cpu_ms_per_10ms']}")
    print(f"  baseline, same rounds: every access a round trip (--no-process-image) "
          f"{lk['round_trips_speed_median']:.2f}x (runs {lk['round_trips_speeds']}), CPU per "
          f"period {lk['round_trips_cpu_ms_per_10ms']}; ratio {lk['ratio_to_round_trips']}")
    print(f"  target >= {TARGET_SPEED:g}x: {'met' if lk['target_met'] else 'not met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
