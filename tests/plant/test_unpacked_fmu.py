"""The FMU is unpacked once per build and reused: runs leave no new
v15-fmu-* folder in the temporary directory (docs/plant_fmu.md)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

from plant_fmu.build import fmu_path
from plant_fmu.plant import Plant, unpacked_copy

RUN = ("from plant_fmu.plant import Plant\n"
       "for _ in range(2):\n"
       "    with Plant() as p:\n"
       "        p.set_inputs(servo_voltage=(0, 0, 0), servo_enable=True)\n"
       "        p.step(0.01)\n")


def _folders(tmp):
    return sorted(p.name for p in tmp.iterdir() if p.name.startswith("v15-fmu-"))


def _run_child(tmp) -> None:
    env = dict(os.environ, TMPDIR=str(tmp))
    subprocess.run([sys.executable, "-c", RUN], env=env, check=True, timeout=120)


def test_runs_leave_no_new_unpacked_fmu(tmp_path):
    digest = hashlib.sha256(fmu_path().read_bytes()).hexdigest()[:16]
    _run_child(tmp_path)
    assert _folders(tmp_path) == [f"v15-fmu-{digest}"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".v15-fmu-")]
    _run_child(tmp_path)
    _run_child(tmp_path)
    assert _folders(tmp_path) == [f"v15-fmu-{digest}"]


def test_the_copy_is_keyed_by_the_fmu_bytes(tmp_path):
    one = tmp_path / "a" / "ReisV15.fmu"
    two = tmp_path / "b" / "ReisV15.fmu"
    for p in (one, two):
        p.parent.mkdir()
        p.write_bytes(fmu_path().read_bytes())
    assert unpacked_copy(one) == unpacked_copy(two)          # same build, one copy
    assert (unpacked_copy(one) / "modelDescription.xml").is_file()
    with Plant(fmu=two) as plant:
        plant.step(0.01)
        assert plant.time > 0
