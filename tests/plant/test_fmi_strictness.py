"""FMI 2.0 strictness of the FMU, as a strict importer sees it: the GUID is
checked at instantiation, a discrete input changes only in event mode,
``documentation/index.html`` is the documentation entry point, every
variable with a physical meaning has a unit, and fmpy's validator finds
nothing to complain about."""

from __future__ import annotations

import zipfile

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from tests.plant.conftest import RawFmu


def test_a_wrong_guid_is_refused_at_instantiation(fmu_file, tmp_path):
    raw = RawFmu(fmu_file, "CoSimulation", tmp_path=tmp_path / "ok")   # the right one works
    raw.close()
    bad = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=raw.unzipdir,
                    modelIdentifier=raw.md.coSimulation.modelIdentifier, instanceName="bad")
    messages = []
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    keep = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(msg))
    with pytest.raises(Exception, match="instantiate"):
        bad.instantiate(callbacks=_callbacks(keep))
    assert any(b"is not this FMU's" in m for m in messages)


def _callbacks(logger):
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions)

    cb = fmi2CallbackFunctions()
    cb.logger = logger
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb._keep = (logger,)
    return cb


def test_servo_enable_changes_only_in_event_mode(raw_fmu):
    raw = raw_fmu("ModelExchange")
    f, vr = raw.fmu, raw.vr["servo_enable"]
    raw.init(servo_enable=False)
    while f.newDiscreteStates()[0]:
        pass
    f.enterContinuousTimeMode()
    f.setBoolean([vr], [False])                      # the same value: no change, allowed
    with pytest.raises(FMICallException):
        f.setBoolean([vr], [True])                   # a change in continuous-time mode
    assert "discrete input" in raw.last_error() and "event mode" in raw.last_error()
    assert f.getBoolean([vr]) == [False]             # refused: nothing changed
    f.enterEventMode()
    f.setBoolean([vr], [True])                       # where FMI 2.0 allows it
    assert f.getBoolean([vr]) == [True]


def test_co_simulation_takes_servo_enable_between_steps(raw_fmu):
    raw = raw_fmu("CoSimulation")
    raw.init(servo_enable=False)
    raw.fmu.doStep(0.0, 0.01)
    raw.fmu.setBoolean([raw.vr["servo_enable"]], [True])
    assert raw.fmu.getBoolean([raw.vr["servo_enable"]]) == [True]


def test_documentation_entry_point_and_units(fmu_file):
    with zipfile.ZipFile(fmu_file) as z:
        page = z.read("documentation/index.html").decode()
        assert "documentation/index.md" in z.namelist()
    assert page.startswith("<!DOCTYPE html>") and "<h2>Variables</h2>" in page
    assert "<td><code>servo_enable</code></td>" in page and "<table>" in page
    md = read_model_description(str(fmu_file))
    unitless = [v.name for v in md.modelVariables if v.type == "Real" and not v.unit]
    assert unitless == []
    units = {u.name: u for u in md.unitDefinitions}
    assert {"V/V", "rad/rad"} <= set(units)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["amp_K_P"].unit == "V/V" and by_name["motor_to_joint[3,2]"].unit == "rad/rad"


def test_fmpy_validate_finds_no_problem(fmu_file):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_file)) == []
