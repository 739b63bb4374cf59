"""`v15 control run`, the controller on the emulated hardware from the command line."""

import json

import numpy as np
import pytest

from v15hil.cli import main


def test_cli_hold_json(capsys):
    assert main(["control", "run", "--hold", "--duration", "0.5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == 50 and out["faults"] == [] and out["stale_cycles"] == 0


def test_cli_setpoint_file_and_recording(tmp_path, capsys):
    path = tmp_path / "sp.txt"
    rows = [f"{0.01 * k:.2f} {0.7853 + 0.001 * k} -0.7853 -0.524" for k in range(30)]
    path.write_text("# t q1 q2 q3\n" + "\n".join(rows) + "\n")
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
    (["--setpoints", "/nonexistent/sp.txt"], "cannot read"),
])
def test_cli_bad_input_is_one_line_exit_2(capsys, args, word):
    assert main(["control", "run", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("v15: error:") and word in err and "\n" not in err
