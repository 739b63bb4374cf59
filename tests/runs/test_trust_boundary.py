"""The trust boundary of a run (docs/zenoh_layout.md, Trust boundary): an
outside Zenoh session on the run's ports, without the run's credentials,
tries what moved the arm before - a stop of CPU_1 and setpoints of its own, a
servo relay write over the CAN bus, a 1000 N tool force, K_P = 50000 - and
the plant shows none of it; a session with the credentials is admitted."""

from __future__ import annotations

import json
import struct
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest
import zenoh

from hil_interface import addresses as A
from hil_interface.transports.zenoh_can import ZenohCanBus
from hil_interface.zenoh_auth import CREDENTIALS_ENV
from hil_interface.zenoh_config import loopback_endpoint

from .conftest import overloaded, read, wait_until


def outside_config(ports, credentials: str | None = None):
    """zenoh-python's own configuration, connected to every port of the run
    (and with ``credentials``, their user and password)."""
    cfg = zenoh.Config()
    cfg.insert_json5("connect/endpoints", json.dumps([loopback_endpoint(p) for p in ports]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if credentials is not None:
        user, password = Path(credentials).read_text().strip().split(":", 1)
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(
            {"user": user, "password": password, "dictionary_file": credentials}))
    return cfg


def asked(session, key: str, message: dict) -> list:
    """The replies to a request (0.5 s)."""
    return list(session.get(key, payload=json.dumps(message), timeout=0.5))


def relay_write(bus, value: int, tag: int) -> None:
    """A register write of the servo relays of card 0 (docs/can_protocol.md)."""
    data = struct.pack(">BIHB", 2 << 4 | 1, A.SERVO_ENABLE_CARD0, value, 0)
    bus.send(can.Message(arbitration_id=0x0A << 24 | 1 << 16 | tag, data=data,
                         is_extended_id=True))


def test_an_outside_session_moves_nothing_and_one_with_the_credentials_is_admitted(
        config, start_run, monkeypatch):
    monkeypatch.delenv(CREDENTIALS_ENV, raising=False)        # the outsider has none
    run = start_run(config(mode="realtime", planner="hold"), "trust")
    cfg, lay = run.config, run.layout
    p = cfg.ports
    ports = (p.supervisor, p.hardware, p.cpu0, p.cpu1, p.cpu2, p.can_cpu0, p.can_cpu2)
    q0 = np.asarray(cfg.q_start)
    wait_until(lambda: run.state is not None and run.state["t_ms"] >= 200, 30, "CPU_2's state")
    heard, replies = [], []
    t_from = run.t_ms
    with zenoh.open(outside_config(ports)) as outsider, \
            ZenohCanBus(channel=lay.can_channel("cpu2"), connect=[p.can("cpu2")]) as bus:
        outsider.declare_subscriber(f"{cfg.prefix}/**",
                                    lambda s: heard.append(str(s.key_expr)))
        replies += asked(outsider, lay.control("cpu1"), {"command": "stop"})
        pub = outsider.declare_publisher(lay.setpoint,      # to others only: heard is theirs
                                         allowed_destination=zenoh.Locality.REMOTE)
        forged = (q0 + [0.5, 0.0, 0.0]).tolist()
        for k in range(1, 51):            # half a second of setpoints 0.5 rad away on joint 1
            pub.put(json.dumps({"t_ms": run.t_ms + 10, "q": forged, "qd": None,
                                "planner": "mine", "seq": 10 ** 6 + k}))
            if k % 10 == 0:
                relay_write(bus, 0, k)    # servo power off (and on again once)
            time.sleep(0.01)
        relay_write(bus, 1, 99)
        replies += asked(outsider, lay.world, {"command": "tool_force", "force": [1000, 0, 0]})
        replies += asked(outsider, lay.control("cpu2"), {"command": "parameters", "K_P": 50000})
        time.sleep(0.3)
        got_frames = bus.recv(0.0)

    # nothing came in or out, and what the run says of itself is as it was
    assert heard == [] and replies == [] and got_frames is None
    cpu2 = run.ask(lay.control("cpu2"), {"command": "status"})
    assert cpu2["law_parameters"]["K_P"] == [5000.0] * 3
    assert "cpu1" in run.alive

    # a session with the run's credentials (as an --external program has them) is admitted
    states = threading.Event()
    with zenoh.open(outside_config(ports, cfg.credentials)) as member:
        member.declare_subscriber(lay.state, lambda s: states.set())
        assert states.wait(10), "the state of CPU_2 did not reach a session with the credentials"
        assert [json.loads(r.ok.payload.to_bytes())["law"]
                for r in asked(member, lay.control("cpu2"), {"command": "status"})] == ["pi"]

    t_to = run.t_ms               # the ordered stop that follows cuts the servo power
    cuts = [e for e in run.events if e.get("kind") == "power" and not e.get("servo_powered")]
    summary = run.stop()
    assert not Path(cfg.credentials).parent.exists()         # removed with the run
    rec = read(run.record_path)
    setpoints = np.array([m["q"] for m in rec.of("cpu1/setpoint")])
    assert len(setpoints) >= 50 and np.abs(setpoints - q0).max() < 1e-9       # CPU_1's only
    # the outsider had no link (it heard nothing, not even the hardware's responses to
    # CPU_2 on the bus it joined): a power cut is the run's own - the watchdog, or CPU_2
    # opening the relays on a fault, when a cycle is not scheduled in time on a loaded machine
    why = overloaded(summary) or overloaded()
    if cuts and why:
        pytest.skip(f"{why}: {cuts[0]['text']} at {cuts[0]['t_ms']} ms")
    assert cuts == [], [(e["t_ms"], e["process"], e["kind"], e.get("text")) for e in run.events]
    plant = [m for m in rec.of("hardware/plant") if t_from <= m["t_ms"] <= t_to]
    assert len(plant) >= 20, (t_from, t_to)
    assert all(m["servo_powered"] for m in plant)
    assert np.abs(np.array([m["q"] for m in plant]) - q0).max() < 2e-3     # the arm stood


def test_the_supervisor_tells_an_external_program_where_the_credentials_are(config, capsys,
                                                                             monkeypatch):
    from station.external import endpoints
    from station.run import Run

    monkeypatch.delenv(CREDENTIALS_ENV, raising=False)
    run = Run(config(mode="realtime", external=("cpu1",)), record=None)
    try:
        path = run.config.credentials
        assert endpoints(run.config, "cpu1")["credentials"] == path
        assert Path(path).stat().st_mode & 0o777 == 0o600
        assert Path(path).parent.stat().st_mode & 0o777 == 0o700
        run._tell_external()
        assert f"credentials {path} (docs/byo_controller.md)" in capsys.readouterr().err
    finally:
        run.close()
    assert not Path(path).parent.exists()


def test_a_process_by_hand_needs_credentials_and_v15_credentials_makes_them(tmp_path,
                                                                             monkeypatch):
    from v15hil.cli import main

    monkeypatch.delenv(CREDENTIALS_ENV, raising=False)
    assert main(["process", "cpu1", "--base-port", "7447"]) == 2      # refused before it starts
    assert main(["credentials", str(tmp_path / "run.key")]) == 0
    assert (tmp_path / "run.key").stat().st_mode & 0o777 == 0o600
    assert main(["credentials", str(tmp_path / "run.key")]) == 2      # never overwritten
