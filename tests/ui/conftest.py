"""Fixtures of the operator interface tests: one ``v15 ui`` server with a
lockstep system of its own (deterministic: a loaded machine slows it but
cannot trip the watchdog), and one headless Chromium (Debian's, driven by
playwright) on it. Screenshots go to build/test-artifacts/ui/."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

from tests.runs.conftest import alive, descendants  # noqa: F401 - for the tests

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = Path(__file__).resolve().parents[2] / "build" / "test-artifacts" / "ui"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
AMPLITUDE_START = 0.02      # rad, joint 1: the run's sinewave
FREQUENCY = 0.5             # Hz


def wait_for(predicate, timeout_s: float, what: str, interval_s: float = 0.1):
    """The first truthy value of predicate(), or AssertionError naming what."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(interval_s)


class UiProcess:
    """``v15 ui`` in a child process, stopped by its pid."""

    def __init__(self, tmp: Path, setpoints_dir: Path) -> None:
        from hil_interface.zenoh_config import free_port

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        self.recording = tmp / "ui-run.mcap"
        self.data_dir = tmp / "data"
        self.log = (tmp / "ui.log").open("w")
        cmd = [sys.executable, "-m", "v15hil.cli", "ui", "--new", "--port", str(self.port),
               "--lockstep", "--duration", "600", "--planner", "sinewave",
               "--set", f"amplitude=[{AMPLITUDE_START},0,0]", "--set", f"frequency={FREQUENCY}",
               "--record", str(self.recording), "--data-dir", str(self.data_dir),
               "--setpoints-dir", str(setpoints_dir)]
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)

    def get(self, path: str) -> dict:
        with urllib.request.urlopen(self.url.rstrip("/") + path, timeout=10) as r:
            return json.loads(r.read())

    def snapshot(self, cursor: int = 2**62) -> dict:
        return self.get(f"/api/snapshot?cursor={cursor}")

    def command(self, msg: dict) -> dict:
        req = urllib.request.Request(self.url + "api/command", data=json.dumps(msg).encode(),
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.loads(r.read())

    def running(self) -> bool:
        try:
            return self.snapshot()["system"]["status"] == "running"
        except OSError:
            assert self.proc.poll() is None, f"v15 ui exited with {self.proc.returncode}"
            return False

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


@pytest.fixture(scope="module")
def ui_server(tmp_path_factory):
    from experiments.fault_scenarios.scenario import CATALOGUE

    tmp = tmp_path_factory.mktemp("ui")
    setpoints = tmp / "setpoints"
    setpoints.mkdir()
    shutil.copy(CATALOGUE / "files" / "corrupt-setpoints.sp", setpoints / "corrupt.sp")
    server = UiProcess(tmp, setpoints)
    try:
        wait_for(server.running, 180, "the system started by v15 ui", 0.25)
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def browser_page(ui_server):
    """A fresh Chromium profile and one page on the server; ``page.errors``
    collects console errors and page errors, ``page.requests`` every URL."""
    if not CHROMIUM.exists():
        pytest.skip("Debian's chromium is not installed (/usr/bin/chromium): "
                    "apt-get install -y chromium")
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    profile = tempfile.mkdtemp(prefix="v15-ui-chromium-")
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 1800})
        try:
            page = ctx.new_page()
            page.errors = []
            page.requests = []
            page.on("console", lambda m: page.errors.append(f"console {m.type}: {m.text}")
                    if m.type == "error" else None)
            page.on("pageerror", lambda e: page.errors.append(f"page error: {e}"))
            page.on("request", lambda r: page.requests.append(r.url))
            page.set_default_timeout(60_000)
            page.goto(ui_server.url)
            yield page
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)


def shot(page, name: str) -> None:
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True)

