"""Every bad input of the reliability report, each a test: one line naming
the file and the field, exit status 2, nothing moved. The files are kept in
tests/files/bad/ (the corpus benchmarks/fuzz.py starts from)."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from v15hil.cli import main

BAD = Path(__file__).resolve().parents[1] / "files" / "bad"
GOOD_SCRIPT = BAD.parent / "io_scripts" / "power_up.txt"
V15 = [sys.executable, "-m", "v15hil.cli"]


def v15(capsys, *args) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line_error(err: str, *words) -> None:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("v15: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


# ---- files that are not what they claim ----

@pytest.mark.parametrize("args, words", [
    (["plan", BAD / "binary-problem.toml", "--method", "powell"], ["binary-problem.toml", "not a text file"]),
    (["io", "run", BAD / "binary-script.txt"], ["binary-script.txt", "not a text file"]),
    (["io", "run", BAD / "set-force-1e308.txt"], ["set-force-1e308.txt:1", "1000 N"]),
    (["io", "run", BAD / "set-force-1e6.txt"], ["set-force-1e6.txt:1", "1000 N"]),
    (["io", "run", BAD / "advance-huge.txt"], ["advance-huge.txt:1", "more than 600000 ms"]),
    (["io", "run", BAD / "sigma-1e308.txt"], ["sigma-1e308.txt:1", "sigma_V"]),
    (["io", "run", GOOD_SCRIPT, "--faults", BAD / "binary-faults.toml"],
     ["binary-faults.toml", "not a text file"]),
    (["io", "run", GOOD_SCRIPT, "--faults", BAD / "deep.json"], ["deep.json", "deep"]),
    (["io", "run", GOOD_SCRIPT, "--faults", BAD / "empty.json"], ["empty.json", "empty"]),
    (["plan", BAD / "samples-huge.toml", "--method", "powell"], ["[energy].samples", "at most"]),
    (["plan", BAD / "initial-1e308.toml", "--method", "powell"], ["[time].initial"]),
    (["plan", BAD / "initial-1e-300.toml", "--method", "powell"], ["[time].initial"]),
    (["plan", BAD / "end-80rad.toml", "--method", "powell"], ["[end].q", "joint 2 = 80 rad"]),
])
def test_bad_files_are_one_line_errors(capsys, args, words):
    rc, out, err = v15(capsys, *args)
    assert rc == 2
    one_line_error(err, *words)


def test_setpoint_files(capsys, tmp_path):
    from controller.processes.cpu1.file_planner import load_setpoint_file
    from controller.setpoint_file import SetpointFileError, read_setpoints

    with pytest.raises(SetpointFileError, match=r"joints-float.sp: header: joints = 3.0 is not a whole"):
        read_setpoints(BAD / "joints-float.sp")
    with pytest.raises(SetpointFileError, match=r"jump-long-period.sp: line 12: joint 1 steps 2.9"):
        load_setpoint_file(BAD / "jump-long-period.sp")
    # the run refuses it before anything starts, and validate says the same
    rc, _, err = v15(capsys, "run", "--lockstep", "--planner", "file", "--setpoints",
                     BAD / "jump-long-period.sp", "--record", tmp_path / "never.mcap")
    assert rc == 2 and not (tmp_path / "never.mcap").exists()
    one_line_error(err, "jump-long-period.sp: line 12", "can follow")
    rc, _, err = v15(capsys, "validate", BAD / "jump-long-period.sp", "--quiet",
                     "--record", tmp_path / "never2.mcap")
    assert rc == 2
    one_line_error(err, "jump-long-period.sp: line 12", "can follow")
    # a file beyond the size bound is refused at once, unread
    big = tmp_path / "big.sp"
    with open(big, "wb") as fh:
        fh.truncate(65 * 1024 * 1024)
    with pytest.raises(SetpointFileError, match="more than a setpoint file may hold"):
        read_setpoints(big)


def test_validate_names_the_file_of_a_period_the_controller_cannot_run(capsys, tmp_path):
    from controller.setpoint_file import write_setpoints

    path = tmp_path / "slow.sp"
    q = np.tile([0.7853, -0.7853, -0.524], (3, 1))
    write_setpoints(path, np.arange(3) * 0.05, q, header={"robot": "v15", "period_s": 0.05})
    rc, _, err = v15(capsys, "validate", path, "--quiet", "--record", tmp_path / "n.mcap")
    assert rc == 2
    one_line_error(err, "slow.sp: header: period_s = 0.05 s")


# ---- the planner's output ----

def test_json_output_holds_no_nan_or_infinity():
    from v15base.json_text import json_text

    out = json_text({"energy_J": math.inf, "cost": math.nan, "q": np.array([1.0, np.inf])})
    assert out == '{"energy_J": null, "cost": null, "q": [1.0, null]}'


def test_an_overflowing_evaluation_is_inadmissible():
    from planner.problem import load_problem

    problem = load_problem("three-link")
    traj = problem.initial_time_domain()

    class Overflow:
        def evaluate(self, trajectory):
            from planner.energy import EnergyResult

            return EnergyResult(math.inf, True, 1.0, "torque", math.nan, 5.0, {}, None)

    object.__setattr__(problem, "energy_model", lambda: Overflow())
    ev = problem.evaluate(traj)
    assert not ev.admissible and "overflowed" in ev.reason
    assert math.isfinite(ev.cost)
    # what `v15 evaluate --json` prints of it is strict JSON
    from v15base.json_text import json_text

    text = json_text(ev.summary())
    json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in {text}"))


def test_the_planner_writes_no_file_the_rule_refuses(capsys, tmp_path):
    """A move too fast for the drives: planned, refused at the writer, no file."""
    src = (Path(__file__).resolve().parents[2] / "planner" / "problems" / "three-link.toml").read_text()
    fast = src.replace('mode = "free"', 'mode = "fixed"').replace("initial = 10.0", "initial = 0.05")
    path = tmp_path / "fast.toml"
    path.write_text(fast)
    out = tmp_path / "fast.sp"
    rc, stdout, err = v15(capsys, "plan", path, "--method", "powell", "--max-evaluations", "3",
                          "--quiet", "--out", out)
    assert rc == 2 and not out.exists()
    one_line_error(err, "fast.sp: not written", "can follow")


# ---- the command line's options ----

def test_io_serve_options(capsys):
    rc, _, err = v15(capsys, "io", "serve", "--listen", "tcp/127.0.0.1:7", "--node", "500")
    assert rc == 2
    one_line_error(err, "--node 500", "0..127")
    rc, _, err = v15(capsys, "io", "serve", "--listen", "tcp/127.0.0.1:7", "--channel", "v15/*")
    assert rc == 2
    one_line_error(err, "channel 'v15/*'", "wildcards")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc, _, err = v15(capsys, "io", "serve", "--listen", f"tcp/127.0.0.1:{port}")
        assert rc == 2
        one_line_error(err, f"port {port}", "not free")


def test_v15_run_with_a_port_in_use_is_one_line(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = subprocess.run(V15 + ["run", "--base-port", str(port), "--duration", "1",
                                  "--record", str(tmp_path / "n.mcap")],
                           capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    one_line_error(p.stderr, f"port {port}", "not free")
    assert not (tmp_path / "n.mcap").exists()


# ---- the emulator's inputs ----

def test_tool_force_is_bounded_before_the_fmu():
    from io_emulator.hardware import HardwareEmulator
    from plant_fmu.plant import PlantError
    from v15base.errors import UserError

    with HardwareEmulator("v15") as hw:
        for f in ([1e308, 0, 0], [1e6, 0, 0], [0, 0, float("inf")]):
            with pytest.raises(UserError, match="tool force"):
                hw.set_tool_force(f)
        with pytest.raises(PlantError, match="force_ext"):
            hw.plant.set_inputs(force_ext=[1e308, 0.0, 0.0])
        hw.advance(10)                     # the FMU instance is alive and well
        assert all(math.isfinite(x) for x in hw.plant.outputs().q)
        hw.set_tool_force([500.0, 0.0, 0.0])


def test_world_requests_with_bad_values_are_refused():
    from io_emulator.fault_injection import parse_faults
    from v15base.errors import UserError

    for bad in ('[{"kind": "force_noise", "sigma_N": 1e308}]',
                '[{"kind": "adc_offset", "channel": 3, "offset_V": 1e6}]',
                '[{"kind": "can_delay", "delay_ms": 100000000000}]',
                '[{"kind": ["x"]}]', '[{"kind": "binary_input", "name": []}]', ""):
        with pytest.raises(UserError):
            parse_faults(bad)


# ---- the operator page ----

def test_ui_paths_with_nul_are_400(ui_client):
    for path in ("/static/%00", "/data/%00.csv", "/static/a%00b.js", "/data/" + "x" * 300):
        status = ui_client(path)
        assert status in (400, 404), (path, status)


@pytest.fixture
def ui_client():
    """GET through the page server's real app (aiohttp), without a system."""
    import asyncio

    from aiohttp.test_utils import TestClient, TestServer

    from tests.reliability.targets import TMP, _bridge
    from v15hil.ui.operator import Operator
    from v15hil.ui.server import make_app

    from hil_interface.zenoh_config import free_port

    bridge = _bridge()
    (TMP / "setpoints").mkdir(exist_ok=True)
    port = free_port()
    operator = Operator(bridge, TMP / "setpoints", TMP / "data")

    def get(path: str) -> int:
        async def go():
            app = make_app(bridge, operator, port=port)
            async with TestClient(TestServer(app, host="127.0.0.1", port=port)) as client:
                r = await client.get(path, headers={"Host": f"127.0.0.1:{port}"})
                await r.read()
                return r.status

        return asyncio.run(go())

    return get


# ---- scenarios ----

def test_a_scenario_that_cannot_load_is_bad_input(capsys, tmp_path):
    """Its setpoint file is refused when the run is prepared: exit 2 before
    any scenario runs, not a failed scenario (exit 1)."""
    import re

    src = (Path(__file__).resolve().parents[2] / "experiments" / "fault_scenarios" / "catalogue"
           / "zenoh-setpoint-delay.toml").read_text()
    text, n = re.subn(r"^move = .*$", f'setpoints = "{BAD / "jump-long-period.sp"}"', src,
                      flags=re.M)
    assert n == 1
    path = tmp_path / "jumpy.toml"
    path.write_text(text)
    rc, _, err = v15(capsys, "faults", path, "--out", tmp_path / "out", "--quiet")
    assert rc == 2
    one_line_error(err, "scenario zenoh-setpoint-delay", "jump-long-period.sp: line 12")
    assert not list((tmp_path / "out").glob("*.mcap"))


# ---- inputs that are not regular files: refused before they are opened ----

def _good_setpoints(folder: Path) -> Path:
    from controller.setpoint_file import write_setpoints
    from robot_model.parameters import load_robot

    q0 = load_robot("v15").postures["pick_place_start"]
    path = folder / "hold.sp"
    write_setpoints(path, np.arange(11) * 0.01, np.tile(q0, (11, 1)),
                    header={"robot": "v15", "period_s": 0.01})
    return path


@pytest.fixture
def specials(tmp_path):
    """A FIFO without a writer (reading it would block), a character device
    that never ends, a folder."""
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    return {"a FIFO": fifo, "a character device": Path("/dev/zero"), "a folder": tmp_path}


@pytest.mark.parametrize("make_args", [
    lambda f, tmp: ["io", "run", f],
    lambda f, tmp: ["io", "run", GOOD_SCRIPT, "--faults", f],
    lambda f, tmp: ["validate", f, "--engine", "inprocess", "--record", tmp / "v.mcap"],
    lambda f, tmp: ["validate", _good_setpoints(tmp), "--engine", "inprocess", "--truth", f,
                    "--record", tmp / "t.mcap"],
    lambda f, tmp: ["export", f, "--csv"],
    lambda f, tmp: ["plan", f, "--method", "powell"],
    lambda f, tmp: ["faults", f],
    lambda f, tmp: ["run", "--lockstep", "--duration", "0.1", "--planner", "file",
                    "--setpoints", f],
    lambda f, tmp: ["validate", _good_setpoints(tmp), "--engine", "inprocess", "--robot", f,
                    "--record", tmp / "r.mcap"],
    lambda f, tmp: ["identify", "--from", f],
], ids=["io-run", "io-faults", "validate", "truth", "export", "plan", "faults", "run-setpoints",
        "robot-file", "identify-from"])
def test_a_loader_refuses_what_is_not_a_regular_file(capsys, tmp_path, specials, make_args):
    for kind, path in specials.items():
        rc, out, err = v15(capsys, *make_args(path, tmp_path))
        assert rc == 2, (kind, err)
        assert "Traceback" not in err
        lines = [x for x in err.splitlines() if x.strip()]
        assert lines and str(path) in lines[-1] and ("not a regular file" in lines[-1]
                                                     or "is a folder" in lines[-1]), (kind, err)


# ---- inputs that used to end in a traceback ----

def test_a_number_python_will_not_convert_is_one_line(capsys, tmp_path):
    """An integer of more than 4300 digits in any TOML or JSON input."""
    digits = "9" * 5000
    faults = tmp_path / "f.toml"
    faults.write_text(f'[[fault]]\nkind = "adc_noise"\nchannel = {digits}\nsigma_V = 0.01\n')
    rc, _, err = v15(capsys, "io", "run", GOOD_SCRIPT, "--faults", faults)
    assert rc == 2
    one_line_error(err, "f.toml", "more than 4300 digits")
    as_json = tmp_path / "f.json"
    as_json.write_text(f'[{{"kind": "adc_noise", "channel": {digits}}}]')
    rc, _, err = v15(capsys, "io", "run", GOOD_SCRIPT, "--faults", as_json)
    assert rc == 2
    one_line_error(err, "f.json", "more than 4300 digits")
    problem = tmp_path / "p.toml"
    problem.write_text(f"[problem]\nname = {digits}\n")
    rc, _, err = v15(capsys, "plan", problem, "--method", "powell")
    assert rc == 2
    one_line_error(err, "p.toml", "more than 4300 digits")


def test_a_scenario_name_too_long_for_a_file_name(capsys, tmp_path):
    src = Path(__file__).resolve().parents[2] / "experiments" / "fault_scenarios" / "catalogue"
    text = sorted(src.glob("*.toml"))[0].read_text()
    import re

    long = tmp_path / "long.toml"
    long.write_text(re.sub(r'^name = .*$', 'name = "' + "x" * 5000 + '"', text, count=1,
                           flags=re.M))
    rc, _, err = v15(capsys, "faults", long, "--out", tmp_path / "out")
    assert rc == 2
    one_line_error(err, "long.toml", "[scenario]", "name", "more than 100")
    assert not (tmp_path / "out").exists()


def test_plan_out_where_no_file_can_be_written(capsys, tmp_path):
    for out, words in ((tmp_path, ["is a folder"]),
                       ("/proc/no-such-folder/p.sp", ["/proc/no-such-folder/p.sp", "cannot be made"])):
        rc, _, err = v15(capsys, "plan", "three-link", "--method", "powell",
                         "--max-evaluations", "3", "--out", out)
        assert rc == 2
        one_line_error(err, *words)


@pytest.mark.parametrize("value", ["1e308", "inf", "nan", "-1"])
def test_run_duration_out_of_range(capsys, value):
    rc, _, err = v15(capsys, "run", "--lockstep", "--duration", value)
    assert rc == 2
    one_line_error(err, "duration")
