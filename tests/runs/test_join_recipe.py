"""The recipe of docs/zenoh_layout.md (examples/join_run.py, quoted in the
doc) joins a running system from another program: it receives CPU_2's state,
marked application/json, and the hardware answers its request."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECIPE = ROOT / "examples" / "join_run.py"


def test_the_doc_quotes_the_recipe_and_it_is_about_20_lines():
    doc = (ROOT / "docs" / "zenoh_layout.md").read_text()
    assert RECIPE.read_text().strip() in doc
    assert len(RECIPE.read_text().splitlines()) <= 26      # with the run's credentials


def test_the_recipe_joins_a_running_system(config, start_run):
    import time

    cfg = config(mode="realtime", planner="hold")
    run = start_run(cfg, "join")
    encodings = set()
    sub = run.session.declare_subscriber(run.layout.all_stats,
                                         lambda sample: encodings.add(str(sample.encoding)))
    p = cfg.ports
    out = subprocess.run([sys.executable, str(RECIPE), run.config.credentials] + [str(x) for x in (
        p.supervisor, p.hardware, p.cpu0, p.cpu1, p.cpu2)], capture_output=True, text=True,
        timeout=120)
    deadline = time.monotonic() + 10
    while not encodings and time.monotonic() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    run.stop()
    assert encodings == {"application/json"}          # the stats, once a second
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    states = [ln for ln in lines if ln.startswith("t = ")]
    assert len(states) == 5 and all(ln.endswith("(application/json)") for ln in states)
    assert any(ln.startswith("hardware: {") and "'servo_powered'" in ln for ln in lines)
