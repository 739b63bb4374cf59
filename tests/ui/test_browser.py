"""The operator interface in a real browser (headless Chromium): the page
loads clean and offline, its values are live, a sinewave amplitude moved on
the page moves the arm (seen in the run's recording), an invalid gain is
refused and never reaches CPU_2, the controller switches to the impedance law
(a parameter edited on the page: a bad value refused, a good one applied) and
back, the emergency stop cuts servo power, the F/T sensor panel opens, reads,
biases, selects a tool and collects a data file, the hand controller's
joystick moves the tool point and centring it stops it, the live arm view
draws the arm where pinocchio puts it, and a fault scenario
injected from the page is detected and acknowledged (servo power back).

The tests share one server and one page and run in file order (the last
stops the server and reads its recording)."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import AMPLITUDE_START, CHROMIUM, FREQUENCY, alive, descendants, shot, wait_for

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


def test_the_arm_view_shows_the_arm_where_pinocchio_puts_it(browser_page):
    """The live side and top views: the tool point drawn for the plant's joint
    angles is pinocchio's tool position of those angles, and it moves."""
    import json

    from robot_model.pinocchio_model import PinocchioArm

    page = browser_page
    arm = PinocchioArm("v15")
    side = page.locator("#arm-side")
    wait_for(lambda: side.get_attribute("data-tool"), 60, "the arm view to be drawn")
    seen = set()
    read_view = """() => { const s = document.getElementById("arm-side");
        return [s.dataset.q, s.dataset.tool, s.querySelector(".links").getAttribute("points"),
                document.querySelector("#arm-top .links").getAttribute("points")]; }"""
    for _ in range(2):
        q, tool, side_pts, top_pts = page.evaluate(read_view)       # one frame of the page
        q, tool = json.loads(q), json.loads(tool)
        assert np.allclose(tool, arm.tip_position(q), atol=1e-9)
        seen.add(round(q[0], 5))
        pts = side_pts.split()
        assert len(pts) == 5                  # base, joints 1-3 (joint 2 at joint 1), tool
        x, z = (float(v) for v in pts[-1].split(","))
        assert abs(x - tool[0]) < 1e-4 and abs(z - tool[2]) < 1e-4
        x_top, y_top = (float(v) for v in top_pts.split()[-1].split(","))
        assert abs(x_top - tool[0]) < 1e-4 and abs(y_top - tool[1]) < 1e-4
        page.wait_for_timeout(700)
    wait_for(lambda: round(json.loads(side.get_attribute("data-q"))[0], 5) not in seen, 60,
             "the arm view to move")
    shot(page, "02b-arm-view")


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


FT_COLUMNS = ["t_ms", "fx_N", "fy_N", "fz_N", "tx_Nm", "ty_Nm", "tz_Nm", "tool"]


def command_reply(page, **match):
    """Wait for the page's next command whose JSON has the fields ``match``:
    ``with command_reply(page, request="BIAS") as r: ...; r.value.json()``."""
    def wanted(resp):
        if not resp.url.endswith("/api/command"):
            return False
        try:
            body = resp.request.post_data_json or {}
        except ValueError:
            return False
        return all(body.get(k) == v for k, v in match.items())
    return page.expect_response(wanted, timeout=60_000)


def shown_wrench(page) -> list[float]:
    return [float(c) for c in page.locator("#ft-wrench td").all_inner_texts()]


def sample_time(page) -> int | None:
    t = page.inner_text("#ft-t")
    return int(t) if t.lstrip("-").isdigit() else None


def test_ft_sensor_open_read_bias_tool_and_data_collection(browser_page, ui_server):
    from io_emulator.io_parameters import load_io

    io = load_io("v15")
    # no contact anywhere: the sensor reads its noise (docs/io_registers.md:
    # Gaussian, std force_noise_N, force_noise_Nm), 5 sigma and one count
    f_max, t_max = 5 * io.force_noise_N + 0.2, 5 * io.force_noise_Nm + 0.02
    page = browser_page
    msg = lambda: page.inner_text("#ft-message")          # noqa: E731
    # closed: a single reading is refused by CPU_0 with its reason
    page.click("#ft-close")
    wait_for(lambda: "force: accepted" in msg(), 30, "the sensor closed")
    page.click("#ft-read")
    wait_for(lambda: "not open" in msg(), 30, "the refused reading")
    # live: OPEN (the sensor was closed) and LOOPREAD; CPU_0's samples arrive
    sent = ui_server.snapshot()["ui"]["sent"]["cpu0"]
    page.check("#ft-live")
    wait_for(lambda: (ui_server.snapshot()["force"] or {}).get("seq") is not None
             and ui_server.snapshot()["ui"]["sent"]["cpu0"] >= sent + 3, 30, "OPEN and LOOPREAD")
    t_open = ui_server.snapshot()["t_ms"]
    t1 = wait_for(lambda: (sample_time(page) or 0) > t_open and sample_time(page), 60,
                  "a live sample on the page")
    wait_for(lambda: (sample_time(page) or 0) > t1, 60, "the next live sample")
    live = shown_wrench(page)
    assert len(live) == 6 and all(np.isfinite(live))
    assert max(map(abs, live[:3])) < f_max and max(map(abs, live[3:])) < t_max, live
    page.uncheck("#ft-live")
    wait_for(lambda: "force: accepted" in msg() and not page.is_checked("#ft-live"), 30,
             "the loop stopped")
    # bias: 50 readings averaged by CPU_0; then a single reading near zero
    with command_reply(page, request="BIAS") as r:
        page.click("#ft-bias")
    bias = r.value.json()
    assert bias["ok"] and bias["samples"] == 50, bias
    assert np.all(np.isfinite(bias["bias"])) and max(map(abs, bias["bias"][:3])) < f_max
    t_bias = ui_server.snapshot()["t_ms"]
    with command_reply(page, request="FTSREAD") as r:
        page.click("#ft-read")
    reading = r.value.json()
    assert reading["ok"] and reading["t_ms"] >= t_bias - 100
    wait_for(lambda: sample_time(page) == reading["t_ms"], 30, "the reading shown")
    # the page shows CPU_0's reading, not the stale last live sample
    page.wait_for_timeout(400)
    assert sample_time(page) == reading["t_ms"]
    w = shown_wrench(page)
    assert w == pytest.approx(reading["wrench"], abs=6e-4)
    assert max(map(abs, w[:3])) < f_max and max(map(abs, w[3:])) < t_max, w
    # a tool: CPU_0 applies it to later readings
    page.select_option("#ft-tool", "3")
    with command_reply(page, request="SELECT") as r:
        page.click("#ft-select")
    assert r.value.json()["tool"] == 3
    with command_reply(page, request="FTSREAD") as r:
        page.click("#ft-read")
    assert r.value.json()["tool"] == 3
    wait_for(lambda: page.inner_text("#ft-tool-now") == "3", 30, "tool 3 on the page")
    # data collection: N samples every P ms into a CSV file, downloaded
    n, period = 30, 20
    page.fill("#ft-collect-n", str(n))
    page.fill("#ft-collect-period", str(period))
    page.click("#ft-collect")
    link = page.locator("#ft-files a").first
    link.wait_for(timeout=90_000)
    assert f"({n} samples)" in page.inner_text("#ft-files li")
    with page.expect_download(timeout=60_000) as dl:
        link.click()
    text = open(dl.value.path(), encoding="utf-8").read()
    assert (ui_server.data_dir / link.inner_text()).read_text(encoding="utf-8") == text
    rows = [line.split(",") for line in text.strip().splitlines()]
    assert rows[0] == FT_COLUMNS
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    assert data.shape == (n, len(FT_COLUMNS)) and np.all(np.isfinite(data))
    assert np.all(np.diff(data[:, 0]) == period)            # CPU_0's time stamps
    assert np.all(data[:, 7] == 3)                          # the tool selected
    assert np.abs(data[:, 1:4]).max() < f_max and np.abs(data[:, 4:7]).max() < t_max
    assert np.ptp(data[:, 1:4], axis=0).min() > 0           # live noise, not one frame
    shot(page, "07-ft-sensor")
    assert page.errors == []


def tip_at(arm, snap):
    """(t_ms, tool point of CPU_2's joint setpoint) of a snapshot's state."""
    st = snap["state"]
    return st["t_ms"], arm.tip_position(st["setpoint"]), list(st["setpoint"])


def hand_velocity(ui_server, arm, span_ms: float = 800):
    """The tool point's mean velocity (m/s) of CPU_2's setpoints over span_ms."""
    t0, x0, _ = tip_at(arm, ui_server.snapshot())
    snap = wait_for(lambda: (lambda s: s if s["state"]["t_ms"] >= t0 + span_ms else None)(
        ui_server.snapshot()), 60, f"{span_ms:g} ms of motion")
    t1, x1, _ = tip_at(arm, snap)
    return (x1 - x0) / ((t1 - t0) / 1000.0)


def hand_read(ui_server, ok, what: str) -> dict:
    """The first snapshot 50 ms (CPU_1 has taken it) after CPU_0 read hand
    controller axes with ``ok(axes)``."""
    snap = wait_for(lambda: (lambda s: s if s["hand"] and ok(s["hand"]["axes"]) else None)(
        ui_server.snapshot()), 60, what)
    t = snap["hand"]["t_ms"]
    return wait_for(lambda: (lambda s: s if s["state"]["t_ms"] >= t + 50 else None)(
        ui_server.snapshot()), 60, what + " (+50 ms)")


def assert_stopped(ui_server, arm, hold_ms: float = 500):
    """The hand controller centred (read back by CPU_0): setpoints stand still."""
    snap = hand_read(ui_server, lambda a: max(map(abs, a)) < 0.01,
                     "the centred hand controller read back")
    t0, _, sp0 = tip_at(arm, snap)
    snap = wait_for(lambda: (lambda s: s if s["state"]["t_ms"] >= t0 + hold_ms else None)(
        ui_server.snapshot()), 60, f"{hold_ms:g} ms centred")
    _, _, sp1 = tip_at(arm, snap)
    assert np.max(np.abs(np.subtract(sp1, sp0))) < 1e-9, (sp0, sp1)


def test_hand_controller_joystick_moves_the_tool_and_centre_stops_it(browser_page, ui_server):
    from robot_model.pinocchio_model import PinocchioArm

    arm = PinocchioArm("v15")
    page = browser_page
    page.click("#hand-switch")
    st = wait_for(lambda: (lambda c: c if c.get("planner") == "hand" and not c.get("switching")
                           else None)(ui_server.snapshot()["cpu1"] or {}), 60, "CPU_1's hand planner")
    gain = st["params"]["gain_m_s"]
    wait_for(lambda: page.inner_text("#planner-name") == "hand", 30, "the page to show it")
    assert_stopped(ui_server, arm, 300)                     # nothing moves it yet
    # drag the stick to the left (x = -0.6) and hold it there
    stick = page.locator("#joystick")
    stick.scroll_into_view_if_needed()
    box = stick.bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx - 0.6 * box["width"] / 2, cy, steps=6)
    snap = hand_read(ui_server, lambda a: abs(a[0] + 0.6) < 0.02, "CPU_0 to read x = -0.6")
    u = snap["hand"]["axes"][0]
    assert max(map(abs, snap["hand"]["axes"][1:])) < 0.01
    wait_for(lambda: abs(float(page.inner_text("#hand-read").split(",")[0]) - u) < 0.01, 30,
             "the read back on the page")
    v = hand_velocity(ui_server, arm)
    assert v == pytest.approx([gain * u, 0, 0], abs=0.25 * gain * abs(u)), v   # -x, 0.1 m/s x u
    shot(page, "08-hand-controller")
    # let go: the stick springs back to the centre and the motion stops
    page.mouse.up()
    assert_stopped(ui_server, arm)
    # z from its slider (it stays where it is put): the tool goes down ...
    page.fill("#hand-z", "-0.4")
    snap = hand_read(ui_server, lambda a: abs(a[2] + 0.4) < 0.02, "CPU_0 to read z = -0.4")
    uz = snap["hand"]["axes"][2]
    v = hand_velocity(ui_server, arm)
    assert v == pytest.approx([0, 0, gain * uz], abs=0.25 * gain * abs(uz)), v
    # ... until centred
    page.click("#hand-centre")
    assert_stopped(ui_server, arm)
    assert page.input_value("#hand-z") == "0"
    page.click("#hold")
    wait_for(lambda: (ui_server.snapshot()["cpu1"] or {}).get("planner") == "hold", 60,
             "CPU_1 back to the hold planner")
    assert page.errors == []


def test_fault_injection_interface_failure_is_detected_and_acknowledged(browser_page, ui_server):
    import re

    page = browser_page
    options = dict(zip(page.locator("#scenario-select option").evaluate_all(
        "os => os.map(o => o.value)"), page.locator("#scenario-select option").all_inner_texts()))
    # the UI started the system: signals are offered, a setpoint-path delay is not
    assert options["cpu2-killed"] == "cpu2-killed"
    assert options["zenoh-setpoint-delay"].endswith("(needs its own run)")
    sent = ui_server.snapshot()["ui"]["sent"]["hardware"]
    page.select_option("#scenario-select", "zenoh-setpoint-delay")
    page.click("#scenario-run")
    wait_for(lambda: "configured when a run starts" in page.inner_text("#scenario-info"), 30,
             "the refused scenario")
    assert ui_server.snapshot()["ui"]["sent"]["hardware"] == sent
    # card 0's interface fails for 50 ms; the scenario acknowledges 599 ms after its onset
    page.select_option("#scenario-select", "interface-failure")
    assert "status bit 0" in page.inner_text("#scenario-info")
    snap = ui_server.snapshot()
    assert snap["plant"]["servo_powered"] and snap["state"]["mode"] == "running"
    cursor = snap["cursor"]
    with command_reply(page, action="scenario", name="interface-failure") as r:
        page.click("#scenario-run")
    reply = r.value.json()
    assert reply["ok"], reply
    onset = reply["onset_ms"]
    ack = next(f["start_ms"] for f in reply["faults"] if f.get("name") == "error_acknowledge")
    assert ack - onset == 599
    wait_for(lambda: "scenario: accepted" in page.inner_text("#scenario-info"), 30, "acceptance")

    # what the processes reported: servo power cut at once, back only after the acknowledge
    def power_events():
        evs = ui_server.snapshot(cursor)["events"]
        return [e for e in evs if e["process"] == "hardware" and e["kind"] == "power"]
    evs = wait_for(lambda: (lambda p: p if len(p) >= 2 else None)(power_events()), 90,
                   "servo power off and on again")
    off, on = evs[0], evs[1]
    assert off["servo_powered"] is False and onset <= off["t_ms"] <= onset + 10
    assert on["servo_powered"] is True and ack <= on["t_ms"] <= ack + 30     # latched until then
    faults = [e for e in ui_server.snapshot(cursor)["events"] if e["kind"] == "fault"]
    assert [e["fault"] for e in faults] == ["interface failure"]
    t_fault = faults[0]["fault_t_ms"]
    assert onset <= t_fault <= onset + 10
    # the page: the Dialogue and the Status panel's fault list
    wait_for(lambda: re.search(rf"^{t_fault} ms cpu2: fatal error: interface failure",
                               page.inner_text("#dialogue"), re.M), 30, "the Dialogue message")
    wait_for(lambda: "error acknowledged; switching servo power on" in page.inner_text("#dialogue"),
             30, "the acknowledge in the Dialogue")
    wait_for(lambda: f"{t_fault} ms: interface failure" in page.inner_text("#faults"), 30,
             "the fault in the Status panel")
    wait_for(lambda: page.inner_text("#servo-power") == "on"
             and page.inner_text("#controller-mode") == "running", 60, "the page: servo on again")
    snap = wait_for(lambda: (lambda s: s if s["plant"]["servo_powered"] and s["state"]["servo_on"]
                             and s["state"]["mode"] == "running" and s["state"]["faults"] == 0
                             else None)(ui_server.snapshot()), 60, "servo power back (plant truth)")
    assert page.inner_text("#status-bits") == "none"
    shot(page, "09-fault-injection")
    assert page.errors == []


def test_the_recording_holds_the_change_and_nothing_is_left_running(ui_server):
    from station.recording.mcap_reader import read_recording

    assert "t_ms" in changed, "the amplitude test did not run"
    kids = descendants(ui_server.proc.pid)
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
