"""Every catalogue scenario on the four real processes in lockstep: it
passes its own criteria, and its measures agree with what the hardware and
the controller are known to do (robots.toml's watchdog time, the controller
period, the channel map) - expectations written here, not read from the
scenario files. Every recording is kept and readable."""

from __future__ import annotations

import sys

import pytest

from experiments.fault_scenarios.scenario import catalogue_names
from hil_interface.addresses import CURRENT_MONITOR
from station.recording.mcap_reader import read_recording
from runtime.run_config import RunConfig
from io_emulator.io_parameters import load_io

IO = load_io("v15")
WATCHDOG_MS = IO.watchdog_full_scale_ms                       # 0xff: 20 ms
PERIOD_MS = RunConfig.__dataclass_fields__["controller_period_ms"].default   # 10 ms
MRAD = 1e-3


@pytest.mark.parametrize("name", catalogue_names())
def test_scenario_passes_and_its_recording_is_kept(catalogue_results, name):
    result, d = catalogue_results[name]
    failed = [c for c in d["checks"] if not c["passed"]]
    assert d["passed"], failed or d["error"]
    assert set(d) >= {"name", "passed", "detected", "detection_ms", "safe_state_ms",
                      "motion_after_rad", "records_lost"}
    assert d["detected"] and d["records_lost"] == 0
    rec = read_recording(d["recording"])
    assert rec.complete
    injections = [m for m in rec.of("scenario/events") if m["kind"] == "inject"]
    assert len(injections) == len(result.scenario.injections)


@pytest.mark.parametrize("name", ["cpu2-killed", "cpu2-stalled"])
def test_without_cpu2_the_watchdog_trips_and_the_brakes_hold(catalogue_results, name):
    _, d = catalogue_results[name]
    # from CPU_2's last recorded cycle: the reload it made then (or in the
    # cycle it did not get to publish) allows 20 ms
    assert WATCHDOG_MS <= d["detection_ms"] <= WATCHDOG_MS + PERIOD_MS
    assert d["safe_state_ms"] == d["detection_ms"]          # the card cuts power on expiry
    assert d["motion_after_rad"] < MRAD                     # joints 2 and 3


@pytest.mark.parametrize("name, fault", [
    ("emergency-stop", "emergency stop"), ("power-fail", "power fail"),
    ("interface-failure", "interface failure"), ("encoder-glitch", "encoder jump"),
])
def test_fatal_errors_are_seen_and_acted_on_within_one_cycle(catalogue_results, name, fault):
    _, d = catalogue_results[name]
    assert d["details"]["fault"] == fault
    assert 0 <= d["detection_ms"] <= PERIOD_MS
    assert d["safe_state_ms"] <= PERIOD_MS
    assert d["motion_after_rad"] < MRAD


def test_encoder_glitch_is_beyond_what_the_motor_can_turn(catalogue_results):
    _, d = catalogue_results["encoder-glitch"]
    assert "limit 4281" in d["details"]["fault_text"]      # 1.5 x 448 rad/s x 10 ms x 4000/2pi


def test_cpu1_killed_counts_every_later_cycle_stale_and_holds(catalogue_results):
    _, d = catalogue_results["cpu1-killed"]
    det = d["details"]
    assert det["stale_after_onset"] >= det["cycles_after_onset"] - 2
    assert det["servo_on_at_end"] and det["faults_after_onset"] == 0
    assert d["motion_after_rad"] < MRAD


@pytest.mark.parametrize("name", ["adc-current-stuck", "adc-current-offset"])
def test_the_measurement_flags_joint_2s_current_monitor(catalogue_results, name):
    _, d = catalogue_results[name]
    assert d["details"]["flagged_channels"] == [CURRENT_MONITOR[1]]
    assert d["details"]["faults_after_onset"] == 0          # the controller does not use it


def test_can_losses_are_counted_and_control_continues(catalogue_results):
    low = catalogue_results["can-loss-1pct"][1]["details"]
    high = catalogue_results["can-loss-10pct"][1]["details"]
    for det in (low, high):
        # every frame the hardware's CAN server dropped, CPU_2 counted lost (a
        # response later than the wall-clock CAN timeout, on a loaded machine,
        # counts as lost too and is sent again)
        dropped, lost = det["dropped_requests_cpu2"], det["lost_transactions"]
        assert 0 < dropped <= lost <= 1.2 * dropped + 5
        assert det["faults_after_onset"] == 0 and det["servo_on_at_end"]
    assert 4 < high["dropped_requests_cpu2"] / low["dropped_requests_cpu2"] < 25
    # a retried access lands in the same cycle: the move is followed exactly as without loss
    assert high["tracking_max_rad"] == low["tracking_max_rad"]


def test_setpoint_delay_makes_stale_cycles_without_a_fault(catalogue_results):
    _, d = catalogue_results["zenoh-setpoint-delay"]
    det = d["details"]
    assert det["stale_after_onset"] >= 5 and det["faults_after_onset"] == 0
    assert d["detection_ms"] <= PERIOD_MS                   # the first cycle the delay reaches


def test_corrupt_file_is_refused_before_motion(catalogue_results):
    _, d = catalogue_results["corrupt-setpoint-file"]
    assert "line 16" in d["details"]["refusal"] and "missing column" in d["details"]["refusal"]
    assert d["detection_ms"] == 0


def emergency_stop_file(folder, name: str, at_ms: int, duration_s: float):
    """A user's own scenario file: the emergency stop pressed while holding."""
    f = folder / f"{name}.toml"
    f.write_text(f"""
[scenario]
name = "{name}"
description = "emergency stop while holding"
[run]
duration_s = {duration_s}
planner = "hold"
[[inject]]
at_ms = {at_ms}
action = "input"
name = "emergency_stop"
[expect]
detected_by = "controller"
fault = "emergency stop"
detection_ms = [0, 10]
safe_state = "servo_off"
""")
    return f


def test_faults_command_json(catalogue_results, tmp_path, capsys):
    """A user's own scenario file through the command line."""
    import json

    from v15hil.cli import main as v15

    f = emergency_stop_file(tmp_path, "mine", at_ms=302, duration_s=0.6)
    out = tmp_path / "out"
    assert v15(["faults", str(f), "--json", "--out", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    (s,) = d["scenarios"]
    assert s["name"] == "mine" and s["passed"] and s["detection_ms"] == 3.0
    assert read_recording(out / "mine.mcap").complete
    assert json.loads((out / "faults.json").read_text())["scenarios"][0]["name"] == "mine"
    # the same again into the same folder: refused, the recording kept as it was
    before = (out / "mine.mcap").read_bytes()
    assert v15(["faults", str(f), "--out", str(out)]) == 2
    assert "already holds the recordings of mine" in capsys.readouterr().err
    assert (out / "mine.mcap").read_bytes() == before


def test_faults_jobs_run_scenarios_side_by_side_with_the_same_measures(tmp_path, capsys):
    """--jobs 2: two scenarios at a time, each a run of its own; the table keeps
    their order and their measures are those of one at a time (lockstep)."""
    import json

    from v15hil.cli import main as v15

    files = [str(emergency_stop_file(tmp_path, name, at_ms=at, duration_s=0.5))
             for name, at in (("stop-a", 302), ("stop-b", 205))]
    got = {}
    for jobs in (2, 1):
        assert v15(["faults", *files, "--json", "--jobs", str(jobs),
                    "--out", str(tmp_path / f"out{jobs}")]) == 0
        got[jobs] = [(s["name"], s["passed"], s["detection_ms"], s["safe_state_ms"])
                     for s in json.loads(capsys.readouterr().out)["scenarios"]]
    assert [g[0] for g in got[2]] == ["stop-a", "stop-b"]
    assert got[2] == got[1] and all(g[1] for g in got[2])
    assert v15(["faults", files[0], "--jobs", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "--jobs 0" in capsys.readouterr().err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_no_process_outlives_a_killed_v15_faults(tmp_path):
    from tests.runs.conftest import killed_leaves_nothing

    # the two workers and each one's run (a supervisor and its processes)
    killed_leaves_nothing([sys.executable, "-m", "v15hil.cli", "faults", "--jobs", "2",
                           "--quiet", "--out", str(tmp_path / "out"), "emergency-stop",
                           "power-fail"], children=6, what="the scenario runs", up_s=60.0,
                          gone_s=15.0)
