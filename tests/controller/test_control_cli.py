"""`v15 control run`, the controller on the emulated hardware from the command line."""

import json

import numpy as np
import pytest

from controller.setpoint_file import write_setpoints
from v15hil.cli import main


def test_cli_hold_json(capsys):
    assert main(["control", "run", "--hold", "--duration", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == 50 and out["faults"] == [] and out["stale_cycles"] == 0


def test_cli_setpoint_file_and_recording(tmp_path, capsys):
    path = tmp_path / "sp.txt"
    k = np.arange(30)
    q = np.column_stack([0.7853 + 0.001 * k, np.full(30, -0.7853), np.full(30, -0.524)])
    write_setpoints(path, 0.01 * k, q, header={"robot": "v15", "period_s": 0.01})
    out_file = tmp_path / "rec.npz"
    assert main(["control", "run", "--setpoints", str(path), "--out", str(out_file), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == 30
    rec = np.load(out_file)
    np.testing.assert_allclose(rec["setpoint"][:, 0], 0.7853 + 0.001 * np.arange(30))


@pytest.mark.parametrize("args, word", [
    (["--hold"], "duration"),
    (["--hold", "--sinewave", "--duration", "1"], "exactly one"),
    (["--hold", "--duration", "1", "--kp", "-1"], "K_P"),
    (["--hold", "--duration", "1", "--period-ms", "25"], "watchdog"),
    (["--setpoints", "/nonexistent/sp.txt"], "sp.txt"),
])
def test_cli_bad_input_is_one_line_exit_2(capsys, args, word):
    assert main(["control", "run", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("v15: error:") and word in err and "\n" not in err


def test_cli_setpoints_are_the_one_setpoint_format(tmp_path, capsys):
    """--setpoints reads what `v15 plan --out` writes (docs/setpoint_files.md)
    and nothing else: a bare table of angles is refused naming the file, and
    so is a file whose period is not the controller's (one line per cycle)."""
    bare = tmp_path / "bare.txt"
    bare.write_text("0.7853 -0.7853 -0.524\n0.7853 -0.7853 -0.524\n")
    assert main(["control", "run", "--setpoints", str(bare)]) == 2
    err = capsys.readouterr().err.strip()
    assert "bare.txt" in err and "not a setpoint file" in err and "\n" not in err
    slow = tmp_path / "slow.sp"
    write_setpoints(slow, 0.02 * np.arange(5), np.tile([0.7853, -0.7853, -0.524], (5, 1)),
                    header={"robot": "v15", "period_s": 0.02})
    assert main(["control", "run", "--setpoints", str(slow)]) == 2
    err = capsys.readouterr().err.strip()
    assert "slow.sp" in err and "period_s" in err and "controller period" in err
