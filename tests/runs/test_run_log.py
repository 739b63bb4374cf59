"""A run's log: ``v15 run`` writes every process's records to
``<recording>.log`` beside the recording and ``--log-level`` reaches its
children (what stderr shows at each level: tests/test_logging.py)."""

from __future__ import annotations

import re
import subprocess
import sys

V15 = [sys.executable, "-m", "v15hil.cli"]
LINE = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3} (\S+)\[(\d+)\] (v15\S*) "
                  r"(DEBUG|INFO|WARNING|ERROR|CRITICAL): ")


def _run(tmp_path, *options):
    out = tmp_path / "run.mcap"
    p = subprocess.run(V15 + [*options, "run", "--lockstep", "--duration", "0.5", "--planner",
                              "hold", "--record", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    return out, p.stderr


def test_a_run_logs_every_process_beside_its_recording(tmp_path):
    out, err = _run(tmp_path, "--log-level", "info")
    log = out.with_suffix(".log").read_text()
    lines = log.splitlines()
    assert lines and all(LINE.match(x) for x in lines), log[:2000]
    procs = {LINE.match(x).group(1) for x in lines}
    pids = {LINE.match(x).group(2) for x in lines}
    assert procs == {"v15", "hardware", "cpu0", "cpu1", "cpu2"}, procs
    assert len(pids) == 5               # five processes appended to the one file
    for name in ("hardware", "cpu0", "cpu1", "cpu2"):
        assert any(f" v15.station INFO: {name} started (pid " in x for x in lines)
        assert any(f"{name}[" in x and f" v15.{name} INFO: t = 0 ms: started: " in x
                   for x in lines), name
    final = [x for x in lines if "final state at t = " in x]
    assert len(final) == 1 and final[0].startswith(final[0][:23] + " hardware[")
    # stderr at INFO: the same records, as the processes' lines
    assert "v15 cpu2: t = 0 ms: started: cpu2 running (lockstep)" in err
    assert re.search(r"^v15 hardware: final state at t = \d+ ms: servo power off, brakes on$",
                     err, re.M), err


def test_an_unknown_log_level_is_refused():
    p = subprocess.run(V15 + ["--log-level", "loud", "run"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and "--log-level" in p.stderr and "invalid choice" in p.stderr
