"""Impedance law parameters: NAME=VALUE settings, ranges, clear errors."""

import pytest

from controller.impedance.parameters import PARAMETER_NAMES, ImpedanceParameters, parameters_with
from v15base.errors import UserError

BASE = ImpedanceParameters()


def test_defaults():
    p = BASE.validated()
    assert p.m.tolist() == [20.0] * 3 and p.k.tolist() == [200.0] * 3
    assert p.b.tolist() == [130.0] * 3 and p.adaptation is None
    assert p.pi.period == p.period == 0.010


def test_axis_and_all_axes_settings():
    p = parameters_with(BASE, {"m": 10, "b_z": 20, "k_x": 50})
    assert p.m.tolist() == [10.0] * 3
    assert p.b.tolist() == [130.0, 130.0, 20.0]
    assert p.k.tolist() == [50.0, 200.0, 200.0]


def test_adaptation_settings_switch_it_on():
    p = parameters_with(BASE, {"b_hold": 800})
    assert p.adaptation is not None and p.adaptation.b_hold == 800.0
    assert parameters_with(p, {"adaptation": "false"}).adaptation is None
    w = parameters_with(BASE, {"world_model": True, "surface_height": 0.6})
    assert w.adaptation.surface_height == 0.6


@pytest.mark.parametrize("settings, message", [
    ({"bee": 1}, "unknown impedance parameter 'bee'"),
    ({"m": 0}, "impedance m"), ({"b": -5}, "impedance b"), ({"k": "stiff"}, "k = 'stiff'"),
    ({"b_z": float("inf")}, "finite"), ({"command_velocity": "fast"}, "command_velocity"),
    ({"integrator": "rk4"}, "integrator"), ({"K_P": -1}, "K_P"),
    ({"world_model": True}, "surface_height"), ({"adaptation": "maybe"}, "true or false"),
    ({"adaptation": False, "b_hold": 10}, "adaptation = false"),
])
def test_bad_settings_name_what_is_wrong(settings, message):
    with pytest.raises(UserError, match=message):
        parameters_with(BASE, settings)


def test_every_documented_name_is_accepted():
    from pathlib import Path

    doc = (Path(__file__).parents[2] / "docs" / "impedance.md").read_text()
    for name in PARAMETER_NAMES:
        assert f"`{name}`" in doc, name
