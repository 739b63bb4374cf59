"""Scenario files: the catalogue loads, and a malformed file is refused
naming the file, the table and the field, before anything runs."""

from __future__ import annotations

import pytest

from experiments.fault_scenarios.scenario import (CATALOGUE, ScenarioError, catalogue_names,
                                                 find_scenarios, load_scenario)
from v15hil.cli import main as v15

REQUIRED = {"cpu2-stalled", "cpu2-killed", "cpu1-killed", "emergency-stop", "power-fail",
            "interface-failure", "encoder-glitch", "adc-current-stuck", "adc-current-offset",
            "can-loss-1pct", "can-loss-10pct", "zenoh-setpoint-delay", "corrupt-setpoint-file"}

GOOD = """
[scenario]
name = "mine"
description = "a user's own scenario"

[run]
duration_s = 1.0
planner = "hold"

[[inject]]
at_ms = 400
action = "input"
name = "emergency_stop"

[expect]
detected_by = "controller"
fault = "emergency stop"
"""


def test_the_catalogue_has_the_issues_scenarios_and_all_load():
    assert REQUIRED <= set(catalogue_names())
    for name in catalogue_names():
        s = load_scenario(CATALOGUE / f"{name}.toml")
        assert s.name == name                     # the file name is the scenario's name
        assert s.expected and s.description
        assert s.expect, name


def test_a_users_file_loads(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(GOOD)
    (s,) = find_scenarios([str(f)])
    assert s.name == "mine" and s.onset.fault["name"] == "emergency_stop"
    assert s.onset.fault["start_ms"] == 400


@pytest.mark.parametrize("change, message", [
    (('duration_s = 1.0', 'duration_s = 1.0\nspeed = 2'), "[run]: speed: unknown field"),
    (('action = "input"', 'action = "explode"'), "action: 'explode' is not one of"),
    (('at_ms = 400', 'at_ms = 4000'), "at_ms = 4000: after the run's end"),
    (('at_ms = 400', 'at_ms = -4'), "at_ms: must be at least 0"),
    (('name = "emergency_stop"', 'name = "panic"'), "name: fault binary_input: name = 'panic' is not one of"),
    (('detected_by = "controller"', 'detected_by = "intuition"'),
     "detected_by: 'intuition' is not one of"),
    (('fault = "emergency stop"', 'fault = "emergency stop"\nwithin_ms = 3'),
     "[expect]: within_ms: unknown criterion"),
    (('planner = "hold"', 'planner = "file"'), "the file planner needs"),
    (('name = "mine"', 'name = "my scenario"'), "name: 'my scenario'"),
    (('[[inject]]', '[[injection]]'), "inject: missing"),
])
def test_malformed_scenarios_are_refused_naming_the_field(tmp_path, change, message):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace(*change))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert str(exc.value).startswith("bad.toml: ")
    assert message in str(exc.value)


def test_a_bad_fault_snippet_names_its_parameter(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace('action = "input"\nname = "emergency_stop"',
                              'action = "fault"\nfault = { kind = "adc_offset", channel = 1 }'))
    with pytest.raises(ScenarioError, match=r"\[\[inject\]\] #1: fault: .*missing parameter "
                                            r"'offset_V'"):
        load_scenario(f)


def test_unknown_names_and_unreadable_files(tmp_path, capsys):
    with pytest.raises(ScenarioError, match="unknown fault scenario 'cpu3-killed'.*cpu2-killed"):
        find_scenarios(["cpu3-killed"])
    (tmp_path / "x.toml").write_text("[scenario\n")
    with pytest.raises(ScenarioError, match="x.toml: not valid TOML"):
        load_scenario(tmp_path / "x.toml")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "none.toml")
    # the command line: exit 2, one line, nothing recorded
    out = tmp_path / "rec"
    assert v15(["faults", "cpu3-killed", "--out", str(out)]) == 2
    assert "unknown fault scenario" in capsys.readouterr().err
    assert not out.exists()


def test_list(capsys):
    assert v15(["faults", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in REQUIRED)
