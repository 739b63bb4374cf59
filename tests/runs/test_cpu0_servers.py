"""Every CPU_0 request, the invalid one included, and the data dump, against
a real-time run: the values read through the device servers are checked
against what the hardware was told (hand controller voltages, a tool force
through the sensor's calibration and the arm's rotation computed by pinocchio)
and against the plant's own currents."""

from __future__ import annotations

import time

import numpy as np
import pytest

from runtime.zenoh_layout import DEVICES, request_all
from robot_model.pinocchio_model import PinocchioArm

from .conftest import overloaded, wait_until

LSB = 20.0 / 4096          # RTI-600 volts per code
NOISE_N = 1.5              # 6 sigma of the emulated force noise (0.25 N)


@pytest.fixture(scope="module")
def arm():
    return PinocchioArm("v15")


def test_cpu0_requests_and_data_dump(config, start_run, arm):
    run = start_run(config(mode="realtime", loopread=()))
    lay = run.layout
    wait_until(lambda: run.plant_last is not None and run.t_ms > 200, 30, "the plant")
    # the controller enabled and holding (a loaded machine is slower to get there)
    wait_until(lambda: run.plant_last["servo_powered"] or run.state is not None
               and run.state.get("faults"), 30, "servo power on")
    if not run.plant_last["servo_powered"]:
        why = overloaded(run.stop())
        if why is not None:
            pytest.skip(f"{why}: the controller faulted before the requests")

    def ask(dev, msg):
        return run.ask(lay.device(dev), msg)

    # anything not in a device's list is answered with the invalid request flag
    for dev in DEVICES:
        r = ask(dev, {"request": "JUMP"})
        assert (r["ok"], r["error"], r["request"]) == (False, "invalid request", "JUMP")
        assert ask(dev, {})["error"] == "invalid request"
    assert ask("motor", {"request": "BIAS"})["error"] == "invalid request"
    assert "not open" in ask("force", {"request": "FTSREAD"})["error"]

    # RTI-600 and hand controller: the voltages the world applies
    volts = [1.0, -2.0, 3.0, -4.0, 5.0, -6.0]
    assert run.ask(lay.world, {"command": "hand_controller", "volts": volts})["ok"]
    assert ask("rti600", {"request": "OPEN"})["ok"]
    r = ask("rti600", {"request": "READ", "channels": [8, 9, 10, 11, 12, 13]})
    np.testing.assert_allclose(r["volts"], volts, atol=LSB)
    assert not ask("rti600", {"request": "READ", "channels": [40]})["ok"]
    assert ask("hand", {"request": "OPEN"})["ok"]
    r = ask("hand", {"request": "READ"})
    np.testing.assert_allclose(r["axes"], np.array(volts) / 10.0, atol=LSB / 10)
    assert ask("hand", {"request": "CLOSE"})["ok"]
    assert "not open" in ask("hand", {"request": "READ"})["error"]

    # motor state: the amplifiers' currents as the plant has them
    assert ask("motor", {"request": "OPEN"})["ok"]
    # the plant's samples around the read: within a period the current moves by the
    # velocity servo's response to each D/A write (docs/validation.md, "One measurement"),
    # so the read lies within what the plant showed about it, not at one sample
    seen = []

    def watch(s: float) -> None:
        end = time.monotonic() + s
        while time.monotonic() < end:
            seen.append(np.asarray(run.plant_last["current"], float))
            time.sleep(0.002)

    watch(0.05)
    r = ask("motor", {"request": "READ"})
    watch(0.05)
    plant = run.plant_last
    lo, hi = np.min(seen, axis=0), np.max(seen, axis=0)
    assert np.all((lo - 0.1 <= r["current_A"]) & (r["current_A"] <= hi + 0.1)), (r, lo, hi)
    assert abs(plant["current"][1]) > 0.5          # joint 2 holds the arm against gravity
    np.testing.assert_allclose(r["joint_velocity_rad_s"], plant["qd"], atol=0.02)
    r = ask("motor", {"request": "LOOPREAD", "enable": True, "period_ms": 5})
    assert r["ok"] and r["looping"] and r["period_ms"] == 5
    assert not ask("motor", {"request": "LOOPREAD", "period_ms": 0})["ok"]

    # data dump: N samples collected on board, then record by record
    dump = request_all(run.session, lay.dump, {"device": "motor", "n": 20}, timeout_s=10)
    assert [d["index"] for d in dump] == list(range(1, 21))
    t = np.array([d["record"]["t_ms"] for d in dump])
    # stamped with the hardware's 1 ms counter as received (real time: a late
    # counter message can give two samples the same stamp, never a smaller one)
    assert np.all(np.diff(t) >= 0) and np.median(np.diff(t)) == pytest.approx(5, abs=1)
    assert ask("motor", {"request": "LOOPREAD", "enable": False})["looping"] is False
    bad = request_all(run.session, lay.dump, {"device": "camera", "n": 3}, timeout_s=5)
    assert len(bad) == 1 and not bad[0]["ok"]

    # force sensor: a tool force through the calibration, bias and tool transform
    assert run.ask(lay.world, {"command": "tool_force", "force": [0.0, 0.0, -20.0]})["ok"]
    wait_until(lambda: run.t_ms > plant["t_ms"] + 300, 30, "the arm to settle")
    assert ask("force", {"request": "OPEN"})["ok"]
    r = ask("force", {"request": "FTSREAD"})
    assert r["ok"], r
    assert r["tool"] == 0 and len(r["raw"]) == 8
    arm.tip_position(run.plant_last["q"])
    R = arm.data.oMf[arm.tool].rotation            # sensor (tool) axes in the base frame
    expected = R.T @ np.array([0.0, 0.0, -20.0])
    np.testing.assert_allclose(r["wrench"][:3], expected, atol=NOISE_N)
    np.testing.assert_allclose(r["wrench"][3:], 0.0, atol=0.2)
    b = ask("force", {"request": "BIAS"})
    assert b["samples"] == 50
    np.testing.assert_allclose(b["bias"][:3], expected, atol=NOISE_N)
    r = ask("force", {"request": "FTSREAD"})
    np.testing.assert_allclose(r["wrench"][:3], 0.0, atol=NOISE_N)
    assert ask("force", {"request": "BIAS", "zero": True})["bias"] == [0.0] * 6
    # tool 1: turned 90 degrees about z: f_tool = (f_y, -f_x, f_z)
    T = [[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    assert ask("force", {"request": "TOOL", "tool": 1, "matrix": T})["ok"]
    assert ask("force", {"request": "SELECT", "tool": 1}) == {"ok": True, "request": "SELECT",
                                                              "tool": 1}
    r = ask("force", {"request": "FTSREAD"})
    assert r["tool"] == 1
    np.testing.assert_allclose(r["wrench"][:3], [expected[1], -expected[0], expected[2]],
                               atol=NOISE_N)
    assert not ask("force", {"request": "TOOL", "tool": 1, "matrix": [[2, 0], [0, 1]]})["ok"]
    assert not ask("force", {"request": "SELECT", "tool": 7})["ok"]
    r = ask("force", {"request": "LOOPREAD", "enable": True, "period_ms": 2})
    assert r["looping"]
    assert ask("force", {"request": "CLOSE"})["ok"]
    assert "not open" in ask("force", {"request": "FTSREAD"})["error"]
    # a dump of a closed device opens it for the dump (OPEN: tool 0, no bias)
    dump = request_all(run.session, lay.dump, {"device": "force", "n": 5, "period_ms": 2},
                       timeout_s=10)
    assert len(dump) == 5 and all(d["record"]["tool"] == 0 for d in dump)
    np.testing.assert_allclose(dump[-1]["record"]["wrench"][:3], expected, atol=NOISE_N)
    summary = run.stop()
    assert summary["faults"] == [] or overloaded(summary), summary["faults"]
