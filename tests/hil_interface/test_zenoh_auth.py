"""Who may join a session (docs/zenoh_layout.md, Trust boundary): the
credentials file, its mode, and what Zenoh admits - on loopback, and through
a router over TLS (several hosts)."""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from pathlib import Path

import pytest
import zenoh

from hil_interface.zenoh_auth import (CREDENTIALS_ENV, TLS_ENV, create_run_credentials,
                                      read_credentials, remove_run_credentials,
                                      write_credentials, write_tls_keys)
from hil_interface.zenoh_config import (ROUTER_ENV, free_port, loopback_config, loopback_endpoint,
                                        router_config)
from v15base.errors import UserError


@pytest.fixture(autouse=True)
def no_zenoh_environment(monkeypatch):
    for name in (CREDENTIALS_ENV, TLS_ENV, ROUTER_ENV):
        monkeypatch.delenv(name, raising=False)


def plain(listen=(), connect=()):
    """A stranger's session: zenoh-python's own configuration, no credentials."""
    cfg = zenoh.Config()
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


def heard(listener, talker, key: str = "t/auth", wait_s: float = 1.5) -> list[str]:
    """What ``listener`` receives of ``talker``'s puts on ``key`` within ``wait_s``."""
    got, first = [], threading.Event()

    def on_sample(sample):
        got.append(sample.payload.to_string())
        first.set()
    sub = listener.declare_subscriber(key, on_sample)
    deadline = time.monotonic() + wait_s
    while not first.is_set() and time.monotonic() < deadline:
        talker.put(key, "hello")
        first.wait(0.05)
    sub.undeclare()
    return got


def test_a_credentials_file_is_private_and_checked(tmp_path):
    c = write_credentials(tmp_path / "credentials")
    assert (tmp_path / "credentials").stat().st_mode & 0o777 == 0o600
    assert read_credentials(c.path) == c and c.user == "v15" and len(c.password) >= 40
    assert c.password not in repr(c)
    with pytest.raises(UserError, match="exists already"):
        write_credentials(c.path)
    os.chmod(c.path, 0o644)
    with pytest.raises(UserError, match=r"readable by you only \(mode 0644; chmod 600"):
        read_credentials(c.path)
    bad = tmp_path / "bad"
    bad.write_text("v15\n")
    bad.chmod(0o600)
    with pytest.raises(UserError, match="expected one line USER:PASSWORD"):
        read_credentials(bad)
    with pytest.raises(UserError, match="credentials .*missing: No such file"):
        read_credentials(tmp_path / "missing")


def test_a_runs_credentials_live_in_a_private_folder_removed_after_it():
    c = create_run_credentials()
    folder = Path(c.path).parent
    try:
        assert folder.stat().st_mode & 0o777 == 0o700
        assert Path(c.path).stat().st_mode & 0o777 == 0o600
    finally:
        remove_run_credentials(c)
    assert not folder.exists()


def test_only_a_session_with_the_credentials_is_admitted(tmp_path):
    c = write_credentials(tmp_path / "credentials")
    other = write_credentials(tmp_path / "other")            # another run's
    port = free_port()
    ep = loopback_endpoint(port)
    with zenoh.open(loopback_config([ep], credentials=c.path)) as run:
        with zenoh.open(loopback_config([], [ep], credentials=c.path)) as member:
            assert heard(run, member) and heard(member, run)
        for stranger_cfg in (plain(connect=[ep]), loopback_config([], [ep]),
                             loopback_config([], [ep], credentials=other.path)):
            with zenoh.open(stranger_cfg) as stranger:
                assert heard(run, stranger, wait_s=0.6) == []
                assert heard(stranger, run, wait_s=0.2) == []      # it hears nothing either
                assert list(run.info.peers_zid()) == []


def test_a_run_session_does_not_join_a_stranger_that_listens(tmp_path):
    """A stranger listening on a port the run connects to (an --external
    program's, before it came) is not joined."""
    c = write_credentials(tmp_path / "credentials")
    ep = loopback_endpoint(free_port())
    with zenoh.open(plain(listen=[ep])) as stranger, \
            zenoh.open(loopback_config([], [ep], credentials=c.path)) as run:
        assert heard(run, stranger, wait_s=1.0) == []


def test_the_environment_names_the_credentials_of_every_session(tmp_path, monkeypatch):
    c = write_credentials(tmp_path / "credentials")
    monkeypatch.setenv(CREDENTIALS_ENV, c.path)
    cfg = loopback_config([loopback_endpoint(7447)])
    auth = json.loads(cfg.get_json("transport/auth/usrpwd"))
    assert auth == {"user": "v15", "password": c.password, "dictionary_file": c.path}


# ---- several hosts: a router, TLS ----

@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_a_router_on_tls_admits_only_the_runs_hosts(tmp_path, monkeypatch):
    c = write_credentials(tmp_path / "credentials")
    keys = tmp_path / "tls"
    assert write_tls_keys(keys).ca == str(keys / "ca.pem")
    assert sorted(f.name for f in keys.iterdir()) == ["ca.pem", "cert.pem", "key.pem"]
    assert (keys / "key.pem").stat().st_mode & 0o777 == 0o600
    foreign = tmp_path / "foreign"                          # a certificate of another authority
    write_tls_keys(foreign)
    monkeypatch.setenv(TLS_ENV, str(keys))
    router_ep = f"tls/127.0.0.1:{free_port()}"
    with zenoh.open(router_config([router_ep], allow_remote=True, credentials=c.path)):
        monkeypatch.setenv(ROUTER_ENV, router_ep.replace("127.0.0.1", "localhost"))
        with zenoh.open(loopback_config(credentials=c.path)) as a, \
                zenoh.open(loopback_config(credentials=c.path)) as b:
            assert heard(a, b)                              # through the router, over TLS
            monkeypatch.setenv(TLS_ENV, str(foreign))
            with pytest.raises(zenoh.ZError):               # the router refuses its certificate
                zenoh.open(loopback_config(credentials=c.path))
            monkeypatch.setenv(TLS_ENV, str(keys))
            with pytest.raises(zenoh.ZError):               # TLS right, credentials wrong
                zenoh.open(loopback_config(credentials=write_credentials(tmp_path / "x").path))
            plain_tcp = plain(connect=[router_ep.replace("tls/", "tcp/")])
            with zenoh.open(plain_tcp) as stranger:          # no TLS at all
                assert heard(a, stranger, wait_s=0.5) == []
