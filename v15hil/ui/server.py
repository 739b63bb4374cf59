"""The page server: HTTP for the page, its files and the operator's
commands, a WebSocket for the live data (docs/ui.md is the protocol).

Access rules:

- it binds to 127.0.0.1 unless told otherwise; another address needs both
  ``allow_remote`` and an access token;
- with a token, every request carries it (``?token=`` once: a cookie is set;
  or the ``X-V15-Token`` header);
- the ``Host`` header must name the address served (a page of another site
  cannot reach the server by a DNS name that resolves to 127.0.0.1), and a
  command or WebSocket with an ``Origin`` must come from the page itself;
- every response forbids loading anything from elsewhere
  (``Content-Security-Policy: default-src 'self'``): the page is offline by
  construction.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import json
import logging
import secrets
from dataclasses import asdict
from pathlib import Path

from aiohttp import WSMsgType, web

from controller.fault_codes import Fault
from controller.impedance.adaptation import AdaptationParameters
from controller.law import law_names
from controller.pi_law import PiGains
from experiments.fault_scenarios.scenario import find_scenarios
from hil_interface.binary_io import INPUT_BITS, OUTPUT_BITS
from robot_model.parameters import load_robot
from v15base.errors import UserError
from v15base.json_text import plain

__all__ = ["STATIC", "UiServer", "check_bind", "make_app", "make_info", "new_token"]

STATIC = Path(__file__).with_name("static")
log = logging.getLogger("v15.ui")  # v15base.log names the loggers
PUSH_S = 0.1
TOKEN_HEADER = "X-V15-Token"
TOKEN_COOKIE = "v15_token"
MAX_COMMAND_BYTES = 64 * 1024
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; media-src 'self'; object-src 'none'; base-uri 'none'; "
       "frame-ancestors 'none'; form-action 'self'")


def check_bind(host: str, allow_remote: bool, token: str | None) -> str:
    """The address to bind, checked: loopback, or another address only with
    ``allow_remote`` and a token."""
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise UserError(f"--host {host!r}: expected an IP address (e.g. 127.0.0.1)") from None
    if addr.is_loopback:
        return host
    if not allow_remote:
        raise UserError(f"--host {host}: not a loopback address; serving the operator interface "
                        "beyond this machine needs --allow-remote and an access token")
    if not token:
        raise UserError(f"--host {host}: a remote bind needs an access token (--token, or "
                        "--token auto to make one)")
    if len(token) < 16:
        raise UserError("--token: at least 16 characters")
    return host


def make_info(bridge, operator) -> dict:
    """What the page needs to build its panels (GET /api/info)."""


    lim = bridge.limits
    kin = load_robot(bridge.robot).kinematics
    scenarios = []
    for sc in find_scenarios([]):
        live = all(i.action != "delay" for i in sc.injections) and (
            bridge.run is not None or all(i.action not in ("kill", "stop") for i in sc.injections))
        scenarios.append({"name": sc.name, "description": sc.description, "expected": sc.expected,
                          "actions": sorted({i.action for i in sc.injections}), "live": live})
    return plain({
        "robot": bridge.robot, "prefix": bridge.layout.prefix, "mode": bridge.mode,
        "own": bridge.own, "controller": bridge.controller_name,
        "joint_min": lim.joint_min, "joint_max": lim.joint_max,
        "arm": {"joint_xyz": kin.joint_xyz, "joint_rpy": kin.joint_rpy,
                "tool_xyz": kin.tool_xyz},
        "speed_limit": lim.speed, "pi": {
            "K_P_range": PiGains.K_P_RANGE, "K_I_range": PiGains.K_I_RANGE,
            "limit_range": PiGains.LIMIT_RANGE, "period_ms": bridge.controller_period_ms},
        "laws": list(law_names()),
        "impedance": {"adaptation_defaults": asdict(AdaptationParameters())},
        "planner_period_range": [1, 1000], "inputs": list(INPUT_BITS),
        "outputs": list(OUTPUT_BITS), "fault_bits": {f.label: int(f) for f in Fault},
        "setpoint_files": operator.setpoint_files(),
        "scenarios": scenarios, "actions": list(operator.ACTIONS)})


class UiServer:
    """The aiohttp application around a bridge and its operator."""

    def __init__(self, bridge, operator, host: str, port: int, token: str | None = None) -> None:
        self.bridge = bridge
        self.operator = operator
        self.host = host
        self.port = int(port)
        self.token = token
        self.clients: set[web.WebSocketResponse] = set()
        self.runner: web.AppRunner | None = None

    # ---- access ----

    def _allowed_hosts(self) -> set[str]:
        names = {self.host, f"[{self.host}]"}
        if ipaddress.ip_address(self.host).is_loopback:
            names |= {"localhost", "127.0.0.1", "[::1]"}
        return {f"{n}:{self.port}" for n in names}

    def _given_token(self, req: web.Request) -> str | None:
        return (req.headers.get(TOKEN_HEADER) or req.cookies.get(TOKEN_COOKIE)
                or req.query.get("token"))

    @web.middleware
    async def _guard(self, req: web.Request, handler):
        if req.headers.get("Host", "") not in self._allowed_hosts():
            return web.Response(status=421, text="this server answers only to "
                                + ", ".join(sorted(self._allowed_hosts())) + "\n")
        if self.token is not None:
            given = self._given_token(req) or ""
            if not hmac.compare_digest(given.encode(), self.token.encode()):
                return web.Response(status=401, text="access token missing or wrong: open the "
                                                     "address printed by `v15 ui`\n")
        origin = req.headers.get("Origin")
        if origin is not None and (req.method != "GET" or req.path == "/ws"):
            if origin not in {f"http://{h}" for h in self._allowed_hosts()}:
                return web.Response(status=403, text=f"origin {origin} not allowed\n")
        try:
            resp = await handler(req)
        except (ValueError, RecursionError, UnicodeError, OverflowError) as exc:
            # bad input reaching a handler (a NUL in a path, a number out of range):
            # the request is refused, never a server error
            log.info("refused %s %r: %s", req.method, req.path, exc)
            resp = web.Response(status=400, text=f"bad request: {type(exc).__name__}\n")
        resp.headers["Content-Security-Policy"] = CSP
        resp.headers["X-Content-Type-Options"] = "nosniff"
        resp.headers["Cache-Control"] = "no-store"
        if self.token is not None and req.query.get("token"):
            resp.set_cookie(TOKEN_COOKIE, self.token, httponly=True, samesite="Strict")
        return resp

    # ---- routes ----

    async def index(self, req: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    async def static(self, req: web.Request) -> web.StreamResponse:
        name = _file_name(req.match_info["name"])
        path = (STATIC / name).resolve()
        if path.parent != STATIC.resolve() or not path.is_file():
            raise web.HTTPNotFound(text=f"no file {name!r}\n")
        return web.FileResponse(path)

    async def info(self, req: web.Request) -> web.Response:
        info = await asyncio.to_thread(make_info, self.bridge, self.operator)
        return web.json_response(info)

    async def snapshot(self, req: web.Request) -> web.Response:
        try:
            cursor = int(req.query.get("cursor", "0"))
        except ValueError:
            return web.json_response({"ok": False, "error": "cursor: expected an integer"},
                                     status=400)
        text, _ = self._snapshot(cursor)
        return web.Response(text=text, content_type="application/json")

    def _snapshot(self, cursor: int) -> tuple[str, int]:
        """The telemetry message after ``cursor`` as JSON, and the next cursor."""
        snap = self.bridge.snapshot(cursor)
        snap["ui"] = {"sent": dict(self.operator.sent), "refused": self.operator.refused}
        return json.dumps(plain(snap), separators=(",", ":")), snap["cursor"]

    async def command(self, req: web.Request) -> web.Response:
        if req.content_length is not None and req.content_length > MAX_COMMAND_BYTES:
            return web.json_response({"ok": False, "error": "command too large"}, status=413)
        try:
            msg = await req.json()
        except (ValueError, UnicodeDecodeError):
            return web.json_response({"ok": False, "error": "the body is not JSON"}, status=400)
        except RecursionError:
            return web.json_response({"ok": False, "error": "the body is nested too deeply"},
                                     status=400)
        reply = await asyncio.to_thread(self.operator.handle, msg)
        if not reply.get("ok"):
            self.bridge.note("ui", "refused", str(reply.get("error")))
        return web.json_response(plain(reply))

    async def data(self, req: web.Request) -> web.StreamResponse:
        name = _file_name(req.match_info["name"])
        d = self.operator.data_dir.resolve()
        path = (d / name).resolve()
        if path.parent != d or not path.is_file():
            raise web.HTTPNotFound(text=f"no data file {name!r}\n")
        return web.FileResponse(path, headers={"Content-Disposition": f'attachment; filename="{name}"'})

    async def websocket(self, req: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(req)
        self.clients.add(ws)
        sender = asyncio.create_task(self._push(ws))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.ERROR:
                    break
                # the page sends nothing on this socket (commands are POSTs)
        finally:
            sender.cancel()
            self.clients.discard(ws)
        return ws

    async def _push(self, ws: web.WebSocketResponse) -> None:
        cursor = 0
        # the page went away (closed, reloaded) or the server is stopping
        with contextlib.suppress(ConnectionResetError, asyncio.CancelledError):
            while not ws.closed:
                text, cursor = self._snapshot(cursor)
                await ws.send_str(text)
                await asyncio.sleep(PUSH_S)

    def app(self) -> web.Application:
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_COMMAND_BYTES)
        app.router.add_get("/", self.index)
        app.router.add_get("/static/{name}", self.static)
        app.router.add_get("/api/info", self.info)
        app.router.add_get("/api/snapshot", self.snapshot)
        app.router.add_post("/api/command", self.command)
        app.router.add_get("/api/data/{name}", self.data)
        app.router.add_get("/ws", self.websocket)
        return app

    async def start(self) -> None:
        self.runner = web.AppRunner(self.app(), access_log=None)
        await self.runner.setup()
        site = web.TCPSite(self.runner, self.host, self.port)
        await site.start()

    async def stop(self) -> None:
        for ws in list(self.clients):
            await ws.close()
        if self.runner is not None:
            await self.runner.cleanup()

    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")


def _file_name(name: str) -> str:
    """A file name of a request path, or 400: no NUL or control character,
    at most 255 characters."""
    if not name or len(name) > 255 or not name.isprintable():
        raise web.HTTPBadRequest(text="bad file name\n")
    return name


def make_app(bridge, operator, host="127.0.0.1", port=0, token=None) -> web.Application:
    """The application alone (for tests with aiohttp's test client)."""
    return UiServer(bridge, operator, host, port, token).app()


def new_token() -> str:
    return secrets.token_urlsafe(24)
