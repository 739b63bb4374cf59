"""The one helper that builds a Zenoh session configuration for this project:
peer mode, explicit loopback TCP listen / connect endpoints, multicast and
gossip scouting off - a session never talks to anything but 127.0.0.1.

Several hosts (explicit opt-in, docs/runtime.md): set the environment variable
``V15_ZENOH_ROUTER=tcp/HOST:PORT`` in a process, and every session that
process opens through :func:`loopback_config` (the CAN buses included) becomes
a *client* of that Zenoh router instead - the listen and connect endpoints it
was given are then not used, and scouting stays off. :func:`router_config`
builds the router's own configuration; it listens on loopback unless
``allow_remote`` is given.

Who may join (docs/zenoh_layout.md, Trust boundary): a session given
credentials (a file, :mod:`hil_interface.zenoh_auth`; by default the one that
``V15_ZENOH_CREDENTIALS`` names) authenticates itself with them and admits
only peers that give the same. A router's sessions need credentials, and a
router off this host needs TLS as well (``tls/HOST:PORT``, the keys of
``V15_ZENOH_TLS``): several hosts are authenticated and encrypted.

>>> cfg = loopback_config(listen=["tcp/127.0.0.1:7447"])      # doctest: +SKIP
>>> check_endpoint("tcp/10.0.0.1:7447")
Traceback (most recent call last):
...
v15base.errors.UserError: zenoh endpoint 'tcp/10.0.0.1:7447': only tcp/127.0.0.1:PORT (or tcp/localhost:PORT) is allowed (loopback)
>>> check_router_endpoint("tls/controller-host:7447")
'tls/controller-host:7447'
"""

from __future__ import annotations

import json
import os
import re
import socket
from typing import Iterable

import zenoh

from hil_interface.zenoh_auth import (Credentials, credentials_from_env, read_credentials,
                                      tls_from_env)
from v15base.errors import UserError

__all__ = ["MESH_RETRY_MAX_MS", "ROUTER_ENV", "check_endpoint", "check_router_endpoint",
           "client_config", "free_port", "loopback_config", "loopback_endpoint", "router_config",
           "router_from_env"]

_ENDPOINT = re.compile(r"^tcp/(?:127\.0\.0\.1|localhost):(\d{1,5})$")
_ANY_ENDPOINT = re.compile(r"^(tcp|tls)/([A-Za-z0-9.\-]+|\[[0-9A-Fa-f:]+\]):(\d{1,5})$")
_LOOPBACK_HOST = re.compile(r"^(?:127(?:\.\d{1,3}){3}|localhost|\[::1\])$")

# a session retries its connect endpoints that are not up yet every 25 ms at first, then
# at most 100 ms apart: the processes of a run start in parallel and connect to those that
# listen, and the retry's lag after a listener comes up is on the start-up's path (a failed
# connect on loopback costs microseconds; docs/runtime.md, Start-up)
_RETRY = {"period_init_ms": 25, "period_max_ms": 100, "period_increase_factor": 1.5}
# the sessions of a run connect to one another both ways (runtime.run_config.Ports.session),
# and a pair keeps one link: once the later one has connected, the earlier one's connector
# goes on trying - a TCP connection and a handshake each time, refused as a second link.
# At most once a second, not ten times: at 100 ms a run's ten such connectors took about
# a sixth of its CPU (docs/runtime.md, Speed)
MESH_RETRY_MAX_MS = 1000

# the opt-in for several hosts: the router every session of this process uses
ROUTER_ENV = "V15_ZENOH_ROUTER"


def check_endpoint(endpoint: str) -> str:
    """The endpoint if it is tcp/127.0.0.1:PORT (``tcp/localhost:PORT`` is
    taken as that), else a UserError naming it.

    >>> check_endpoint("tcp/localhost:7447")
    'tcp/127.0.0.1:7447'
    """
    m = _ENDPOINT.match(str(endpoint).strip())
    if not m or not 0 < int(m.group(1)) < 65536:
        raise UserError(f"zenoh endpoint {endpoint!r}: only tcp/127.0.0.1:PORT (or "
                        "tcp/localhost:PORT) is allowed (loopback)")
    return f"tcp/127.0.0.1:{int(m.group(1))}"


def check_router_endpoint(endpoint: str) -> str:
    """A router endpoint tls/HOST:PORT or tcp/HOST:PORT (any host: the
    multi-host opt-in; :func:`client_config` refuses tcp off this host)."""
    m = _ANY_ENDPOINT.match(str(endpoint))
    if not m or not 0 < int(m.group(3)) < 65536:
        raise UserError(f"zenoh router endpoint {endpoint!r}: expected tls/HOST:PORT (or "
                        "tcp/127.0.0.1:PORT on this host)")
    return str(endpoint)


def _check_encrypted(endpoint: str) -> str:
    """The router endpoint if its traffic is encrypted or stays on this host:
    plain tcp to another host is refused (docs/zenoh_layout.md, Trust boundary)."""
    m = _ANY_ENDPOINT.match(check_router_endpoint(endpoint))
    if m.group(1) == "tcp" and not _LOOPBACK_HOST.match(m.group(2)):
        raise UserError(f"zenoh router endpoint {endpoint!r}: another host is reached over "
                        f"TLS only: tls/{m.group(2)}:{m.group(3)} (with the keys of "
                        "V15_ZENOH_TLS; docs/zenoh_layout.md, Trust boundary)")
    return endpoint


def loopback_endpoint(port: int) -> str:
    return check_endpoint(f"tcp/127.0.0.1:{int(port)}")


def free_port() -> int:
    """A TCP port on 127.0.0.1 free right now (for tests and benchmarks)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def check_listen_free(endpoint: str, what: str = "") -> str:
    """The endpoint if its loopback port can be listened on now, else a
    UserError naming the port (a Zenoh session would fail with a traceback)."""
    m = _ENDPOINT.match(check_endpoint(endpoint))
    port = int(m.group(1))
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise UserError(f"{what + ': ' if what else ''}port {port} on 127.0.0.1 is not free "
                            f"({exc.strerror}); choose another") from None
    return endpoint


def check_channel(channel: str) -> str:
    """A Zenoh key prefix of a CAN bus: words separated by '/', no wildcard
    or special character (``*``, ``$``, ``?``, ``#``), else a UserError."""
    c = str(channel)
    words = c.split("/")
    if (not c or len(c) > 200 or any(not w for w in words)
            or any(ch in c for ch in "*$?#") or not c.isprintable() or " " in c):
        raise UserError(f"channel {channel!r}: expected words separated by '/' (like v15/can0), "
                        "without wildcards (* $ ? #), spaces or empty parts")
    return c


def router_from_env() -> str | None:
    """The router endpoint of ``V15_ZENOH_ROUTER`` (checked), or None."""
    value = os.environ.get(ROUTER_ENV, "").strip()
    return check_router_endpoint(value) if value else None


def _base(mode: str, credentials: str | Credentials | None, retry_max_ms: int | None = None):
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    # a peer started before the one it connects to retries soon (Zenoh's
    # default back-off starts at 1 s and doubles: a slow start of a run)
    retry = _RETRY if retry_max_ms is None else dict(_RETRY, period_max_ms=int(retry_max_ms))
    cfg.insert_json5("connect/retry", json.dumps(retry))
    creds = _credentials(credentials)
    if creds is not None:
        # it gives the user and password, and admits only a peer that gives
        # a pair of the file (the same: one line)
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(
            {"user": creds.user, "password": creds.password, "dictionary_file": creds.path}))
    return cfg, creds


def _credentials(credentials: str | Credentials | None) -> Credentials | None:
    if isinstance(credentials, Credentials):
        return credentials
    return read_credentials(credentials) if credentials else credentials_from_env()


def _tls(cfg, endpoints: Iterable[str], what: str) -> None:
    """The TLS keys of ``V15_ZENOH_TLS`` on ``cfg`` when an endpoint is tls/
    (both sides show a certificate of the run's authority: mutual TLS)."""
    if not any(str(e).startswith("tls/") for e in endpoints):
        return
    keys = tls_from_env()
    if keys is None:
        raise UserError(f"{what}: a tls/ endpoint needs the TLS keys: set V15_ZENOH_TLS "
                        "(or --zenoh-tls) to a folder of ca.pem, cert.pem, key.pem "
                        "(docs/zenoh_layout.md, Trust boundary)")
    cfg.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate": keys.ca, "enable_mtls": True,
        "listen_certificate": keys.cert, "listen_private_key": keys.key,
        "connect_certificate": keys.cert, "connect_private_key": keys.key}))


def _need_credentials(creds: Credentials | None, what: str) -> None:
    if creds is None:
        raise UserError(f"{what}: a Zenoh router admits only sessions with credentials: give "
                        "--credentials FILE (or V15_ZENOH_CREDENTIALS; `v15 credentials FILE` "
                        "makes one; docs/zenoh_layout.md, Trust boundary)")


def loopback_config(listen: Iterable[str] = (), connect: Iterable[str] = (),
                    connect_wait_ms: int | None = None,
                    credentials: str | Credentials | None = None,
                    retry_max_ms: int | None = None):
    """A zenoh.Config: peer, the given loopback endpoints, no scouting (or, with
    ``V15_ZENOH_ROUTER`` set, a client of that router: see the module text).
    ``connect_wait_ms``: how long opening the session waits for the peers of
    ``connect`` that are not up yet (Zenoh's ``scouting/delay``, 500 ms by
    default); a process of a run that finds its peers by their liveliness
    tokens does not need to wait (0: docs/runtime.md, Start-up).
    ``credentials``: the file of the run's credentials (default: the one
    ``V15_ZENOH_CREDENTIALS`` names; none: the session admits anyone).
    ``retry_max_ms``: the longest pause between two attempts to connect to
    a peer (default 100 ms; a run's own sessions: MESH_RETRY_MAX_MS)."""
    listen = [check_endpoint(e) for e in listen]
    connect = [check_endpoint(e) for e in connect]
    router = router_from_env()
    if router is not None:
        return client_config(router, credentials)
    cfg, _ = _base("peer", credentials, retry_max_ms)
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    if connect_wait_ms is not None:
        cfg.insert_json5("scouting/delay", json.dumps(int(connect_wait_ms)))
    return cfg


def client_config(router: str, credentials: str | Credentials | None = None):
    """A zenoh.Config: client of the router at ``router``, no scouting, with
    credentials (refused without: see the module text) and, for tls/, the
    TLS keys."""
    router = _check_encrypted(router)
    cfg, creds = _base("client", credentials)
    _need_credentials(creds, f"zenoh router {router}")
    _tls(cfg, [router], f"zenoh router {router}")
    cfg.insert_json5("connect/endpoints", json.dumps([router]))
    return cfg


def router_config(listen: Iterable[str], allow_remote: bool = False,
                  credentials: str | Credentials | None = None):
    """A zenoh.Config for a router listening on ``listen`` (loopback endpoints
    unless ``allow_remote``; off this host tls/ only), no scouting, admitting
    only the sessions of ``credentials`` (required)."""
    check = _check_encrypted if allow_remote else check_endpoint
    listen = [check(e) for e in listen]
    if not listen:
        raise UserError("a zenoh router needs at least one listen endpoint")
    cfg, creds = _base("router", credentials)
    _need_credentials(creds, "zenoh router")
    _tls(cfg, listen, "zenoh router")
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    return cfg
