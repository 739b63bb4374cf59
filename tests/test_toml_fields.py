"""v15base/toml_fields.py, the one validator of TOML fields, and its users'
messages: one line naming the file (or robots.toml's dotted table) and the
field."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import io_emulator.io_parameters as io_parameters
from robot_model.parameters import ParameterError, RobotFields, derived_robot, robot_section
from v15base.toml_fields import Fields, is_number, is_whole


class Bad(ValueError):
    pass


def _error(fn) -> str:
    with pytest.raises(Bad) as info:
        fn()
    return str(info.value)


def test_values_are_checked_for_type_and_range():
    f = Fields("a.toml", {"n": 3, "b": True, "x": 2.5, "v": [1, 2], "c": [0, 31], "flags": [True]},
               "[t]", Bad)
    assert (f.integer("n", minimum=1), f.boolean("b"), f.number("x")) == (3, True, 2.5)
    assert f.numbers("v", 2) == [1.0, 2.0] and f.integers("c", 2, minimum=0, maximum=31) == [0, 31]
    assert f.booleans("flags", 1) == [True]
    assert f.integers("absent", default=None) is None
    f.done()
    t = {"n": True, "x": float("inf"), "c": [0, 32], "d": [1, 2, 3], "s": "loud", "k": 4.0}
    g = lambda: Fields("a.toml", t, "[t]", Bad)  # noqa: E731
    assert _error(lambda: g().integer("n")) == "a.toml: [t]: n: expected a whole number, got True"
    assert _error(lambda: g().integer("k")) == "a.toml: [t]: k: expected a whole number, got 4.0"
    assert _error(lambda: g().number("x")) == "a.toml: [t]: x: expected a finite number, got inf"
    assert _error(lambda: g().integers("c", minimum=0, maximum=31)) == (
        "a.toml: [t]: c: expected a list of whole numbers in 0..31, got [0, 32]")
    assert _error(lambda: g().numbers("d", 2)) == "a.toml: [t]: d: expected 2 numbers, got 3"
    assert _error(lambda: g().string("s", choices=("soft", "hard"))) == (
        "a.toml: [t]: s: 'loud' is not one of 'soft', 'hard'")
    assert _error(lambda: g().integer("missing")) == "a.toml: [t]: missing: missing"
    assert _error(lambda: g().done()).startswith("a.toml: [t]: c: unknown field (also: d, ")


def test_arrays_and_tables():
    f = Fields("p.toml", {"q": [[1, 2], [3, 4]], "sub": {"k": 1}, "s": 3}, "[top]", Bad)
    a = f.array("q", (None, 2))
    assert a.shape == (2, 2) and a.dtype == float
    assert _error(lambda: f.array("q", (3,))) == "p.toml: [top]: q: expected shape [3], got [2, 2]"
    sub = f.table("sub")
    assert sub.integer("k") == 1 and sub.name("k") == "[top]: sub: k"
    assert f.table("none").t == {}
    assert _error(lambda: f.table("s")) == "p.toml: [top]: s: expected a table, got 3"
    assert _error(lambda: f.table("gone", required=True)) == "p.toml: [top]: gone: missing"


def test_one_value_checks():
    assert [is_whole(v) for v in (3, True, 3.0, "3")] == [True, False, False, False]
    assert is_whole(31, 0, 31) and not is_whole(32, 0, 31) and not is_whole(-1, 0)
    assert [is_number(v) for v in (1, 1.5, True, float("nan"), 10**400)] == [
        True, True, False, False, False]


def test_robots_toml_names_its_fields_dotted_and_shapes_as_numpy_does():
    f = RobotFields({"m": [1, 2], "k": -1}, "robots.x.links")
    with pytest.raises(ParameterError, match=r"^robots.x.links.m: expected shape \(3,\), "
                                             r"got \(2,\)$"):
        f.array("m", (3,))
    with pytest.raises(ParameterError, match=r"^robots.x.links.k: must be at least 0, got -1$"):
        f.number("k", minimum=0)
    assert not RobotFields({"m": [1, 2, 3]}, "w").array("m", (3,)).flags.writeable
    with pytest.raises(ParameterError, match=r"^robots.bad.drives.braked_joints: expected 3 "
                                             r"booleans, got \[1, 0, 0\]$"):
        derived_robot("bad", "v15", {"drives": {"braked_joints": [1, 0, 0]}})


@pytest.mark.parametrize("key, value, message", [
    ("dac_bits", 40, "robots.v15.io.dac_bits: must be at most 16, got 40"),
    ("K_DAC", "x", "robots.v15.io.K_DAC: expected a finite number, got 'x'"),
    ("home_edge_offset_rev", [0.5, "x", 0.5],
     "robots.v15.io.home_edge_offset_rev: expected a list of finite numbers, got [0.5, 'x', 0.5]"),
    ("home_q", [0.0, 0.0], "robots.v15.io.home_q: expected 3 numbers, got 2"),
    ("force_sensor_frame", "wrist",
     "robots.v15.io.force_sensor_frame: 'wrist' is not one of 'tool', 'base'"),
    ("force_calibration", [[1.0] * 8] * 5,
     r"robots.v15.io.force_calibration: expected shape (6, 8), got (5, 8)"),
])
def test_the_io_table_is_read_through_the_same_validator(monkeypatch, key, value, message):
    table = robot_section("v15", "io")

    def section(robot, name):
        t = copy.deepcopy(table)
        t[key] = value
        return t

    monkeypatch.setattr(io_parameters, "robot_section", section)
    with pytest.raises(ParameterError) as info:
        io_parameters.load_io.__wrapped__("v15")
    assert str(info.value) == message
    monkeypatch.undo()
    assert np.array_equal(io_parameters.load_io("v15").force_calibration, table["force_calibration"])
