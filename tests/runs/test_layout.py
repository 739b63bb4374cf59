"""The Zenoh layout (keys, codecs), the run configuration and the one
configuration helper's multi-host opt-in."""

from __future__ import annotations

import json

import pytest

from runtime.run_config import Ports, RunConfig
from runtime.zenoh_layout import (Layout, as_vector, decode, decode_time, encode,
                                             encode_time, plain)
from hil_interface.zenoh_config import (ROUTER_ENV, check_router_endpoint, loopback_config,
                                      router_config)
from v15base.errors import UserError


def test_keys_and_owners():
    lay = Layout("lab/v15")
    assert lay.setpoint == "lab/v15/cpu1/setpoint" and lay.state == "lab/v15/cpu2/state"
    assert lay.owner(lay.setpoint) == "cpu1" and lay.owner(lay.device_data("hand")) == "cpu0"
    assert lay.owner(lay.events("hardware")) == "hardware"
    for bad in ("", "v15/*", "a b"):
        with pytest.raises(UserError):
            Layout(bad)


def test_codecs():
    import numpy as np

    msg = {"t_ms": 10, "q": np.array([0.1, 0.2, 0.3]), "on": np.bool_(True), "x": float("nan")}
    raw = encode(msg)
    assert raw == b'{"t_ms":10,"q":[0.1,0.2,0.3],"on":true,"x":null}'
    assert decode(raw) == plain(msg)
    assert decode_time(encode_time(2**40 + 3)) == 2**40 + 3
    with pytest.raises(UserError, match="not JSON"):
        decode(b"\xff")
    with pytest.raises(UserError, match="not a JSON object"):
        decode(b"[1]")
    assert as_vector(0.5, 3, "a") == [0.5, 0.5, 0.5]
    with pytest.raises(UserError, match="expected 3 finite"):
        as_vector([1, 2], 3, "a")


def test_ports_and_config():
    p = Ports.from_base(20000)
    listen, connect = p.session("cpu2")
    assert listen == ["tcp/127.0.0.1:20004"] and len(connect) == 4
    assert "tcp/127.0.0.1:20004" not in connect
    assert p.can("cpu0") == "tcp/127.0.0.1:20005"
    assert len(set(Ports.free().__dict__.values())) == 7
    cfg = RunConfig(ports=p)
    assert cfg.q_start == (0.7853, -0.7853, -0.524) and cfg.controller_phase == 5
    assert cfg.replace(mode="lockstep").controller_phase == 0
    assert "ports" not in cfg.describe()
    for bad in ({"mode": "fast"}, {"planner": "spline"}, {"controller_period_ms": 0},
                {"planner": "file"}, {"duration_s": -1.0}, {"q_start": (0.0, 0.0)}):
        with pytest.raises(UserError):
            RunConfig(ports=p, **bad)


def test_router_opt_in(monkeypatch, tmp_path):
    from hil_interface.zenoh_auth import CREDENTIALS_ENV, TLS_ENV, write_credentials

    monkeypatch.delenv(ROUTER_ENV, raising=False)
    monkeypatch.delenv(CREDENTIALS_ENV, raising=False)
    monkeypatch.delenv(TLS_ENV, raising=False)
    cfg = loopback_config(listen=["tcp/127.0.0.1:7447"])
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    monkeypatch.setenv(ROUTER_ENV, "tcp/127.0.0.1:7446")
    with pytest.raises(UserError, match="admits only sessions with credentials"):
        loopback_config(listen=["tcp/127.0.0.1:7447"])
    monkeypatch.setenv(CREDENTIALS_ENV, write_credentials(tmp_path / "credentials").path)
    cfg = loopback_config(listen=["tcp/127.0.0.1:7447"])
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7446"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    monkeypatch.setenv(ROUTER_ENV, "tcp/controller-pc:7446")      # another host: TLS only
    with pytest.raises(UserError, match="TLS only: tls/controller-pc:7446"):
        loopback_config()
    monkeypatch.setenv(ROUTER_ENV, "tls/controller-pc:7446")
    with pytest.raises(UserError, match="needs the TLS keys: set V15_ZENOH_TLS"):
        loopback_config()
    monkeypatch.setenv(ROUTER_ENV, "udp/x")
    with pytest.raises(UserError, match="expected tls/HOST:PORT"):
        loopback_config()
    with pytest.raises(UserError, match="loopback"):
        router_config(["tcp/0.0.0.0:7446"])           # remote listening needs the opt-in
    with pytest.raises(UserError, match="TLS only"):
        router_config(["tcp/0.0.0.0:7446"], allow_remote=True)
    cfg = router_config(["tcp/127.0.0.1:7446"])
    assert json.loads(cfg.get_json("mode")) == "router"
    assert check_router_endpoint("tcp/[::1]:7446") == "tcp/[::1]:7446"
