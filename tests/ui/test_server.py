"""The page server without a browser or a run: who may bind where, the
access rules on every request, and operator commands refused before any
request leaves (a stand-in bridge records what would have been sent)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from aiohttp.test_utils import TestClient, TestServer

from runtime.zenoh_layout import Layout
from v15base.errors import UserError
from v15hil.ui.bridge import Bridge
from v15hil.ui.operator import Operator
from v15hil.ui.server import UiServer, check_bind


class StandInBridge(Bridge):
    """A bridge whose requests are answered here: CPU_1 runs a sinewave."""

    def __init__(self) -> None:
        super().__init__(Layout("v15"), "v15", mode="lockstep")
        self.session = object()
        self.system, self.system_text = "running", "test"
        self.state = {"t_ms": 1000, "q": [0.7853, -0.7853, -0.524]}
        self.t_ms = 1000
        self.cpu1 = {"ok": True, "planner": "sinewave", "period_ms": 10, "switching": False,
                     "params": {"centre": [0.7853, -0.7853, -0.524], "amplitude": [0.1, 0, 0],
                                "frequency": [0.5, 0.5, 0.5], "phase": [0, 0, 0]}}
        self.sent: list[tuple[str, dict]] = []

    def request(self, key, message, timeout_s=5.0):
        if key == self.layout.user and message == {"command": "status"}:
            return self.cpu1
        self.sent.append((key, message))
        return {"ok": True}


class StandInImpedanceBridge(StandInBridge):
    """As StandInBridge, with CPU_2 running the impedance law: its
    parameters as CPU_2's status reports them (here: the euler integrator)."""

    def __init__(self) -> None:
        from controller.impedance.parameters import ImpedanceParameters

        super().__init__()
        self.controller_name = "impedance"
        p = ImpedanceParameters(integrator="euler").validated()
        self.cpu2 = {"ok": True, "law": "impedance", "law_parameters": p.as_dict(),
                     "switching": None}


@pytest.fixture
def operator(tmp_path):
    return Operator(StandInBridge(), tmp_path, tmp_path / "data")


@pytest.fixture
def impedance_operator(tmp_path):
    return Operator(StandInImpedanceBridge(), tmp_path, tmp_path / "data")


def test_bind_loopback_only_unless_remote_is_allowed_with_a_token():
    assert check_bind("127.0.0.1", False, None) == "127.0.0.1"
    with pytest.raises(UserError, match="needs --allow-remote"):
        check_bind("0.0.0.0", False, "x" * 20)
    with pytest.raises(UserError, match="needs an access token"):
        check_bind("0.0.0.0", True, None)
    with pytest.raises(UserError, match="at least 16"):
        check_bind("0.0.0.0", True, "short")
    with pytest.raises(UserError, match="expected an IP address"):
        check_bind("example.org", True, "x" * 20)
    assert check_bind("0.0.0.0", True, "x" * 20) == "0.0.0.0"


@pytest.mark.parametrize("msg, error", [
    ({"action": "gains", "K_P": [60000, 5000, 5000]}, "K_P = [60000.0, 5000.0, 5000.0] is outside"),
    ({"action": "gains", "K_I": [1, 2]}, "K_I: expected 3 values"),
    ({"action": "gains", "limit": 5000}, "limit = 5000 is not an integer in [0, 2047]"),
    ({"action": "gains", "period_ms": 20}, "fixed at 10 ms"),
    ({"action": "sinewave", "params": {"amplitude": [3, 0, 0]}},
     "above its limit 2.87617 rad (the range less the loop's margin)"),
    ({"action": "sinewave", "params": {"frequency": [10, 0.5, 0.5]}}, "more than the joint can follow"),
    ({"action": "sinewave", "params": {"speed": 1}}, "unknown parameter(s) speed"),
    ({"action": "planner_period", "period_ms": 0}, "whole milliseconds in 1..1000"),
    ({"action": "planner", "name": "file", "setpoints": "/etc/passwd"}, "choose one of the files"),
    ({"action": "planner", "name": "warp"}, "unknown planner 'warp'"),
    ({"action": "hand", "axes": [0, 0, 1.5, 0, 0, 0]}, "axis 3 = 1.5 is outside -1..1"),
    ({"action": "input", "name": "big_red_button", "level": True}, "unknown binary input"),
    ({"action": "force", "request": "SELECT", "tool": 9}, "a tool number 0-4"),
    ({"action": "collect", "n": 0}, "a number of samples"),
    ({"action": "scenario", "name": "zenoh-setpoint-delay"}, "configured when a run starts"),
    ({"action": "scenario", "name": "cpu2-killed"}, "only the supervisor"),
    ({"action": "launch"}, "unknown action 'launch'"),
])
def test_invalid_commands_are_refused_before_anything_is_sent(operator, msg, error):
    reply = operator.handle(msg)
    assert reply["ok"] is False and error in reply["error"], reply
    assert operator.bridge.sent == []


def test_valid_commands_are_sent_as_the_processes_expect(operator):
    b = operator.bridge
    assert operator.handle({"action": "gains", "K_P": [4000, 5000, 5000]})["ok"]
    assert b.sent[-1] == (b.layout.control("cpu2"), {"command": "parameters",
                                                      "K_P": [4000.0, 5000.0, 5000.0],
                                                      "K_I": [100.0, 100.0, 100.0], "limit": 1000})
    assert operator.handle({"action": "sinewave", "params": {"amplitude": [0.12, 0, 0]}})["ok"]
    assert b.sent[-1] == (b.layout.user, {"command": "set", "params": {"amplitude": [0.12, 0, 0]}})
    assert operator.handle({"action": "hand", "axes": [0.5, 0, 0, 0, 0, -1]})["ok"]
    assert b.sent[-1][1] == {"command": "hand_controller", "volts": [5.0, 0, 0, 0, 0, -10.0]}
    assert operator.handle({"action": "scenario", "name": "emergency-stop"})["ok"]
    faults = b.sent[-1][1]["faults"]
    assert [f["start_ms"] for f in faults] == [1100, 1897]      # onset 100 ms from now, offsets kept
    assert operator.sent["cpu2"] == 1 and operator.sent["cpu1"] == 1


@pytest.mark.parametrize("msg, error", [
    ({"action": "controller", "name": "fuzzy"}, "name = 'fuzzy': expected a controller law"),
    ({"action": "controller", "name": "pi"}, "the pi law is running already"),
    ({"action": "controller", "name": "impedance", "params": {"b": -1}},
     "impedance b = [-1.0, -1.0, -1.0] is outside [0, 100000]"),
    ({"action": "controller", "name": "impedance", "params": {"stiffness": 1}},
     "unknown impedance parameter 'stiffness'"),
    ({"action": "controller", "name": "impedance", "params": [1]}, "params = [1]: expected"),
    ({"action": "impedance", "params": {"b_z": 500}}, "switch to the impedance law first"),
])
def test_invalid_controller_switches_are_refused_before_anything_is_sent(operator, msg, error):
    reply = operator.handle(msg)
    assert reply["ok"] is False and error in reply["error"], reply
    assert operator.bridge.sent == [] and operator.sent["cpu2"] == 0


@pytest.mark.parametrize("params, error", [
    ({"b_z": -5}, "impedance: impedance b = [130.0, 130.0, -5.0] is outside [0, 100000]"),
    ({"k": 2e6}, "impedance k = [2000000.0, 2000000.0, 2000000.0] is outside [0, 1e+06]"),
    ({"m_x": 0}, "impedance m = [0.0, 20.0, 20.0] is outside [0.1, 10000]"),
    ({"b_z": "soft"}, "b_z = 'soft': expected a number"),
    ({"b_z": None}, "b_z = None: expected a number"),
    ({"stiffness": 1}, "unknown impedance parameter 'stiffness'"),
    ({"threshold_N": 0}, "adaptation threshold_N = 0.0: must be a number in [0.1, 1000]"),
    ({"adaptation": False, "b_raise": 1}, "adaptation settings given with adaptation = false"),
    ({"adaptation": "maybe"}, "adaptation = 'maybe': expected true or false"),
    # the adaptation's b_raise of 3000 kg/s: b dt / m = 1.5 under the running euler integrator
    ({"adaptation": True}, "integrator 'euler': axis x with m = 20, b = 3000"),
    # checked on the running parameters: their euler integrator rings with m = 1 kg
    ({"m_z": 1}, "integrator 'euler': axis z with m = 1, b = 130, k = 200"),
    ({}, "params: expected an object of impedance parameters"),
])
def test_an_invalid_impedance_value_is_refused_and_nothing_sent(impedance_operator, params, error):
    op = impedance_operator
    reply = op.handle({"action": "impedance", "params": params})
    assert reply["ok"] is False and error in reply["error"], reply
    assert op.bridge.sent == [] and op.sent["cpu2"] == 0 and op.refused == 1


def test_valid_impedance_changes_send_the_exact_requests(operator, impedance_operator):
    op = impedance_operator
    b = op.bridge
    assert op.handle({"action": "impedance", "params": {"b_z": 500}})["ok"]
    assert b.sent[-1] == (b.layout.control("cpu2"),
                          {"command": "parameters", "law": "impedance", "b_z": 500})
    assert op.handle({"action": "impedance", "params": {"b": 1000, "k_z": 300}})["ok"]
    assert b.sent[-1][1] == {"command": "parameters", "law": "impedance", "b": 1000, "k_z": 300}
    assert op.handle({"action": "controller", "name": "pi"})["ok"]
    assert b.sent[-1] == (b.layout.control("cpu2"),
                          {"command": "controller", "name": "pi", "params": {}})
    assert op.sent["cpu2"] == 3 and op.refused == 0
    # from PI to impedance, with a parameter of the new law
    assert operator.handle({"action": "controller", "name": "impedance",
                            "params": {"b": 1000}})["ok"]
    pb = operator.bridge
    assert pb.sent == [(pb.layout.control("cpu2"),
                        {"command": "controller", "name": "impedance", "params": {"b": 1000}})]


def test_ui_starts_its_own_system_with_the_law_parameters_of_v15_run():
    from station.process_cli import config_from_args
    from v15hil.cli import build_parser

    argv = ["--controller", "impedance", "--param", "b=1000", "--param", "adaptation=true"]
    ui = config_from_args(build_parser().parse_args(["ui", *argv]), supervised=True)
    assert ui.controller == "impedance"
    assert ui.controller_params == {"b": 1000, "adaptation": True}
    with pytest.raises(UserError, match=r"impedance b = \[-1.0, -1.0, -1.0\] is outside"):
        config_from_args(build_parser().parse_args(["ui", "--controller", "impedance",
                                                    "--param", "b=-1"]), supervised=True)


def _client(server: UiServer):
    return TestClient(TestServer(server.app(), host="127.0.0.1", port=server.port))


def test_host_origin_and_token_rules(tmp_path):
    from hil_interface.zenoh_config import free_port

    async def main():
        port = free_port()
        bridge = StandInBridge()
        op = Operator(bridge, tmp_path, tmp_path)
        async with _client(UiServer(bridge, op, "127.0.0.1", port)) as c:
            host = {"Host": f"127.0.0.1:{port}"}
            r = await c.get("/", headers=host)
            assert r.status == 200 and "default-src 'self'" in r.headers["Content-Security-Policy"]
            assert (await c.get("/", headers={"Host": f"attacker.example:{port}"})).status == 421
            r = await c.post("/api/command", json={"action": "hold"},
                             headers=dict(host, Origin="http://attacker.example"))
            assert r.status == 403
            r = await c.post("/api/command", data=b"not json", headers=host)
            assert r.status == 400 and "not JSON" in (await r.json())["error"]
            assert (await c.get("/static/../server.py", headers=host)).status == 404
        token = "t" * 24
        async with _client(UiServer(bridge, op, "127.0.0.1", port, token)) as c:
            host = {"Host": f"127.0.0.1:{port}"}
            assert (await c.get("/api/info", headers=host)).status == 401
            r = await c.get(f"/?token={token}", headers=host)
            assert r.status == 200 and "v15_token" in r.cookies
            assert (await c.get("/api/snapshot", headers=dict(host, **{"X-V15-Token": token}))).status == 200

    asyncio.run(main())


def test_every_served_file_is_local():
    static = Path(__file__).resolve().parents[2] / "v15hil" / "ui" / "static"
    names = sorted(p.name for p in static.iterdir())
    assert names == ["app.js", "index.html", "plots.js", "style.css"]
    for p in static.iterdir():
        text = p.read_text()
        assert "http://" not in text and "https://" not in text, p.name


def test_the_file_planner_takes_exactly_the_offered_setpoint_files(operator, tmp_path):
    (tmp_path / "moves").mkdir()
    for name in ("a.sp", "moves/b.csv", "notes.md"):
        (tmp_path / name).write_text("x\n")
    offered = operator.setpoint_files()
    assert offered == ["a.sp", "moves/b.csv"]
    for choice in offered:
        assert operator.offers(choice)
    for choice in ("notes.md", "missing.sp", "./a.sp", "moves/../a.sp", str(tmp_path / "a.sp"),
                   "moves", "", None, 3):
        assert not operator.offers(choice), choice
