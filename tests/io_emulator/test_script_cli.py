"""``v15 io run SCRIPT [--json]``, ``v15 io map``, and the script syntax."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hil_interface.registers import RegisterRead, RegisterWrite
from io_emulator.script import parse_script
from v15hil.cli import main
from v15base.errors import UserError

SCRIPTS = Path(__file__).resolve().parents[1] / "files" / "io_scripts"


def run_cli(args, capsys, stdin=None, monkeypatch=None):
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_output_of_a_script(capsys):
    rc, out, err = run_cli(["io", "run", str(SCRIPTS / "power_up.txt"), "--json"], capsys)
    assert rc == 0, err
    records = [json.loads(line) for line in out.splitlines()]
    reads = [r for r in records if "value" in r]
    assert reads[0] == {"addr": 0x00FC0301, "width": 8, "value": 8, "t_ms": 0}
    assert reads[1] == {"addr": 0x00FC0301, "width": 8, "value": 0, "t_ms": 0}
    assert reads[2] == {"addr": 0x00FC0080, "width": 16, "value": 200, "t_ms": 10}
    assert reads[3]["value"] == 8 and reads[3]["t_ms"] == 40  # watchdog tripped
    assert reads[4]["value"] == 0x8000 and not reads[5]["value"] & 0x8000  # RTI-600 busy, then data
    assert reads[6]["value"] == 1 << 4                        # power fail latched
    assert reads[7]["value"] == 0x09                          # interface failure + watchdog
    errors = [r for r in records if "error" in r]
    assert [e["addr"] for e in errors] == [0x00FC0001, 0x00FC0001]  # a read and a write refused
    assert set(errors[0]) == {"addr", "error"} and "write-only" in errors[0]["error"]
    assert "upper four bits" in errors[1]["error"]
    summary = records[-1]["summary"]
    assert summary["t_ms"] == 40 and summary["reads"] == 9 and summary["read_errors"] == 1
    assert summary["writes"] == 6 and summary["refused_writes"] == 1
    assert summary["servo_powered"] is False and len(summary["q"]) == 3
    assert all(isinstance(r.get("addr", 0), int) for r in records)


def test_text_output_and_stdin(capsys, monkeypatch):
    rc, out, _ = run_cli(["io", "run", "-"], capsys, stdin="read 0x00fc0301 8\nadvance 5\n",
                         monkeypatch=monkeypatch)
    assert rc == 0
    lines = out.splitlines()
    assert lines[0] == "t=0 ms  read 0x00fc0301/8 = 0x08 (8)"
    assert lines[-1].startswith("t=5 ms: 1 reads (0 refused)")


@pytest.mark.parametrize("text,why", [
    ("wrte 0x00fc0301 8 1", ":1: unknown command 'wrte'"),
    ("read 0x00fc0301", ":1: read: expected 2 argument"),
    ("read 0x00fc0301 32", ":1: width 32 is not 8 or 16"),
    ("read zz 8", ":1: address 'zz' is not a number"),
    ("read 0x100000000 8", ":1: address 0x100000000 outside"),
    ("\n# ok\nadvance -3", ":3: advance -3: cannot go back"),
    ("set-input estop 1", ":1: unknown input 'estop'"),
    ("set-input power_fail 2", ":1: set-input level '2'"),
    ("fault adc_offset channel=3", ":1: fault adc_offset: missing parameter 'offset_V'"),
    ("fault adc_offset channel", ":1: fault: 'channel' is not key=value"),
    ("set-force 1 2 x", ":1: set-force"),
])
def test_syntax_errors_name_the_line(text, why):
    with pytest.raises(UserError, match=why):
        parse_script(text, "s.txt")


def test_cli_error_exits_2_and_runs_nothing(capsys, tmp_path):
    script = tmp_path / "bad.txt"
    script.write_text("read 0x00fc0301 8\nbogus\n")
    rc, out, err = run_cli(["io", "run", str(script), "--json"], capsys)
    assert rc == 2 and out == ""
    assert "bad.txt:2: unknown command 'bogus'" in err
    rc, _, err = run_cli(["io", "run", str(tmp_path / "missing.txt")], capsys)
    assert rc == 2 and "missing.txt: cannot read" in err


def test_hex_and_decimal_give_the_same_access():
    a = parse_script("write 0x00FC0080 16 0x10\nread 16515200 16")
    assert a[0].args == (RegisterWrite(0x00FC0080, 16, 16),)
    assert a[1].args == (RegisterRead(0x00FC0080, 16),)


def test_faults_file_option(capsys):
    faults = Path(__file__).resolve().parents[1] / "files" / "faults" / "tach_stuck.toml"
    script = SCRIPTS / "tach_read.txt"
    rc, out, _ = run_cli(["io", "run", str(script), "--json", "--faults", str(faults)], capsys)
    assert rc == 0
    values = [json.loads(line) for line in out.splitlines()][:2]
    assert values[1]["value"] == int((2.5 + 10) / 20 * 4096)


def test_map_lists_every_register(capsys):
    rc, out, _ = run_cli(["io", "map", "--json"], capsys)
    rows = [json.loads(line) for line in out.splitlines()]
    keys = {(r["addr"], r["width"], r["direction"]) for r in rows}
    assert (0x00FC0001, 8, "w") in keys and (0x00FC0000, 16, "r") in keys
    assert (0x00FC0001, 8, "r") not in keys
    assert len(keys) == len(rows)


def test_console_script_runs():
    exe = Path(sys.executable).with_name("v15")
    p = subprocess.run([str(exe), "io", "run", str(SCRIPTS / "power_up.txt"), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout.splitlines()[-1])["summary"]["reads"] == 9
