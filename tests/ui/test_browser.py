"""The operator interface in a real browser (headless Chromium): the page
loads clean and offline, its values are live, a sinewave amplitude moved on
the page moves the arm (seen in the run's recording), an invalid gain is
refused and never reaches CPU_2, the controller switches to the impedance law
(a parameter edited on the page: a bad value refused, a good one applied) and
back, and the emergency stop cuts servo power.

The tests share one server and one page and run in file order (the last
stops the server and reads its recording)."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import (AMPLITUDE_START, CHROMIUM, FREQUENCY, alive, children, shot, wait_for)

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(),
                                reason="Debian's chromium is not installed (/usr/bin/chromium); "
                                       "apt-get install -y chromium")

PERIOD_MS = 1000.0 / FREQUENCY
changed = {}        # what the amplitude test did, for the recording test


def ptp_joint1(rows, t0: float, t1: float) -> float:
    """Peak-to-peak of joint 1 (plant truth rows [t, q1, ...]) in [t0, t1)."""
    q = [r[1] for r in rows if t0 <= r[0] < t1]
    assert len(q) >= 50, f"only {len(q)} plant samples in {t0}-{t1} ms"
    return float(np.ptp(q))


def test_page_loads_with_no_console_errors_and_nothing_external(browser_page, ui_server):
    page = browser_page
    page.wait_for_selector("body[data-ready='1']")
    wait_for(lambda: "running" in page.inner_text("#system-status"), 60, "the page to show running")
    for panel in ("Dialogue", "Home", "Status", "F/T Sensor", "Graphics", "PI Position",
                  "Sinewave", "File planner", "Fault injection", "Hand controller"):
        assert page.locator("h2", has_text=panel).count() == 1, panel
    # the scenario chooser holds the catalogue, the file chooser the served folder
    assert page.locator("#scenario-select option").count() >= 10
    assert page.locator("#file-select option").all_inner_texts() == ["corrupt.sp"]
    page.wait_for_timeout(1500)
    shot(page, "01-loaded")
    assert page.errors == []
    external = [u for u in page.requests if not u.startswith(ui_server.url.rstrip("/"))
                and not u.startswith("data:")]
    assert external == []
    html = page.content()
    assert "http://" not in html.replace(ui_server.url, "") and "https://" not in html


def test_live_values_update(browser_page):
    page = browser_page
    t0 = int(page.inner_text("#t-ms"))
    n0 = int(page.inner_text("#plot-points"))
    wait_for(lambda: int(page.inner_text("#t-ms")) >= t0 + 1000, 60, "the time stamp to advance 1 s")
    wait_for(lambda: int(page.inner_text("#plot-points")) >= n0 + 100, 60, "100 new samples")
    assert page.inner_text("#servo-power") == "on"
    assert page.inner_text("#planner-name") == "sinewave"
    assert page.inner_text("#home-1") == "homed"
    q1 = page.inner_text("#home-q-1")
    wait_for(lambda: page.inner_text("#home-q-1") != q1, 60, "joint 1's angle to change")
    shot(page, "02-live")


def test_moving_a_sinewave_amplitude_changes_the_motion(browser_page, ui_server):
    page = browser_page
    before = ui_server.snapshot(0)
    t_before = before["t_ms"]
    # two whole periods of the starting wave
    wait_for(lambda: ui_server.snapshot()["t_ms"] >= t_before + 2 * PERIOD_MS, 120, "two periods")
    rows = ui_server.snapshot(0)["samples"]["plant"]
    small = ptp_joint1(rows, t_before, t_before + 2 * PERIOD_MS)
    assert small == pytest.approx(2 * AMPLITUDE_START, rel=0.25)

    # the number box of joint 1's amplitude (the slider's twin): Enter sends it
    changed["t_sent_ms"] = ui_server.snapshot()["t_ms"]
    box = page.locator("#sw-amplitude-1-num")
    box.fill("0.055")
    box.press("Enter")
    wait_for(lambda: "sinewave: accepted" in page.inner_text("#sw-message"), 60, "the change accepted")
    st = wait_for(lambda: (lambda s: s if s["cpu1"]["params"]["amplitude"][0] == 0.055 else None)(
        ui_server.snapshot()), 30, "CPU_1 to run the new amplitude")
    t_change = st["t_ms"]
    changed["t_ms"] = t_change
    wait_for(lambda: ui_server.snapshot()["t_ms"] >= t_change + 500 + 2 * PERIOD_MS, 120,
             "two periods of the new wave")
    rows = ui_server.snapshot(0)["samples"]["plant"]
    large = ptp_joint1(rows, t_change + 500, t_change + 500 + 2 * PERIOD_MS)
    assert large == pytest.approx(2 * 0.055, rel=0.2)
    assert large > 2 * small
    shot(page, "03-sinewave-amplitude")


def test_an_invalid_gain_is_refused_and_never_sent(browser_page, ui_server):
    page = browser_page
    sent = ui_server.snapshot()["ui"]["sent"]["cpu2"]
    page.fill("#kp-1", "60000")
    page.click("#pi-apply")
    wait_for(lambda: "outside" in page.inner_text("#pi-message"), 30, "the refusal")
    assert "K_P = [60000.0, 5000.0, 5000.0] is outside [0.0, 50000.0]" in page.inner_text("#pi-message")
    assert "error" in page.get_attribute("#message", "class")
    shot(page, "04-invalid-gain")
    snap = ui_server.snapshot()
    assert snap["ui"]["sent"]["cpu2"] == sent                 # nothing went to CPU_2
    assert snap["gains"]["K_P"][0] == 5000.0
    # a valid one goes through and CPU_2 runs it
    page.fill("#kp-1", "4000")
    page.click("#pi-apply")
    wait_for(lambda: "gains: accepted" in page.inner_text("#pi-message"), 30, "the acceptance")
    wait_for(lambda: ui_server.snapshot()["gains"]["K_P"][0] == 4000.0, 30,
             "CPU_2 to report K_P = 4000 on joint 1")
    assert ui_server.snapshot()["ui"]["sent"]["cpu2"] == sent + 1


def test_switch_to_impedance_edit_a_parameter_and_back(browser_page, ui_server):
    page = browser_page
    sent = ui_server.snapshot()["ui"]["sent"]["cpu2"]
    assert page.inner_text("#law-name") == "pi"
    assert page.input_value("#law-select") == "impedance"
    page.click("#law-switch")
    wait_for(lambda: "controller: accepted" in page.inner_text("#law-message"), 30, "the switch")
    wait_for(lambda: page.inner_text("#law-name") == "impedance", 60, "CPU_2 to run impedance")
    page.wait_for_selector("#p-impedance", state="visible")
    wait_for(lambda: page.input_value("#imp-b-z") == "130", 30, "the reported b_z")
    # a bad value: refused by the server with its reason, nothing sent
    page.fill("#imp-b-z", "-5")
    page.click("#imp-apply")
    wait_for(lambda: "outside" in page.inner_text("#imp-message"), 30, "the refusal")
    assert "impedance b = [130.0, 130.0, -5.0] is outside [0, 100000]" in \
        page.inner_text("#imp-message")
    assert ui_server.snapshot()["ui"]["sent"]["cpu2"] == sent + 1
    wait_for(lambda: page.input_value("#imp-b-z") == "130", 30, "the reported value back")
    # a good one reaches CPU_2's law
    page.fill("#imp-b-z", "500")
    page.click("#imp-apply")
    wait_for(lambda: "impedance: accepted" in page.inner_text("#imp-message"), 30, "acceptance")
    wait_for(lambda: (ui_server.snapshot()["impedance"] or {}).get("b") == [130.0, 130.0, 500.0],
             30, "CPU_2 to report b_z = 500")
    shot(page, "05-impedance")
    # and back to PI
    assert page.input_value("#law-select") == "pi"
    page.click("#law-switch")
    wait_for(lambda: page.inner_text("#law-name") == "pi", 60, "CPU_2 to run PI again")
    page.wait_for_selector("#p-impedance", state="hidden")
    snap = ui_server.snapshot()
    assert snap["ui"]["sent"]["cpu2"] == sent + 3 and snap["impedance"] is None
    assert snap["plant"]["servo_powered"] and not snap["cpu2"]["faults"]
    assert page.errors == []


def test_the_emergency_stop_cuts_servo_power(browser_page, ui_server):
    page = browser_page
    assert ui_server.snapshot()["plant"]["servo_powered"] is True
    page.click("#estop")
    wait_for(lambda: page.inner_text("#servo-power") == "off", 60, "the page to show servo off")
    snap = wait_for(lambda: (lambda s: s if not s["plant"]["servo_powered"] else None)(
        ui_server.snapshot()), 30, "plant truth: no servo power")
    assert snap["plant"]["brake_engaged"] is True
    wait_for(lambda: "emergency stop" in page.inner_text("#status-bits"), 30, "the status bit")
    shot(page, "06-emergency-stop")
    # acknowledging while the stop is pressed is refused, with the reason
    page.click("#ack")
    wait_for(lambda: "release the emergency stop first" in page.inner_text("#message"), 30,
             "the refused acknowledge")
    # released and acknowledged: power comes back
    page.click("#estop-release")
    page.wait_for_timeout(300)
    assert page.inner_text("#servo-power") == "off"          # latched until acknowledged
    page.click("#ack")
    wait_for(lambda: ui_server.snapshot()["plant"]["servo_powered"], 60, "servo power back")
    wait_for(lambda: page.inner_text("#servo-power") == "on", 30, "the page to show servo on")


def test_the_recording_holds_the_change_and_nothing_is_left_running(ui_server):
    from controller.recording.mcap_reader import read_recording

    assert "t_ms" in changed, "the amplitude test did not run"
    kids = children(ui_server.proc.pid)
    assert len(kids) >= 4                      # hardware, cpu0, cpu1, cpu2
    assert ui_server.stop() == 0
    wait_for(lambda: not any(alive(p) for p in kids), 20, "the system's processes to end")
    rec = read_recording(ui_server.recording)
    rows = [[m["t_ms"]] + list(m["q"]) for m in rec.of("hardware/plant")]
    t_sent, t = changed["t_sent_ms"], changed["t_ms"]
    before = ptp_joint1(rows, t_sent - 2 * PERIOD_MS, t_sent)
    after = ptp_joint1(rows, t + 500, t + 500 + 2 * PERIOD_MS)
    assert before == pytest.approx(2 * AMPLITUDE_START, rel=0.25)
    assert after == pytest.approx(2 * 0.055, rel=0.2)
