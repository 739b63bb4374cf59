"""A raw FMI 2.0 instance of the built FMU with a capturing logger, for tests
that exercise the FMI API itself (call sequences, error statuses)."""

from __future__ import annotations

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy import calloc, free


class RawFmu:
    def __init__(self, fmu_file, kind: str = "CoSimulation", tmp_path=None):
        self.unzipdir = extract(str(fmu_file), unzipdir=str(tmp_path) if tmp_path else None)
        self.md = read_model_description(self.unzipdir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def log(env, name, status, category, message):
            self.messages.append((status, message.decode()))

        self._logger = fmi2CallbackLoggerTYPE(log)  # keep a reference
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cls = FMU2Slave if kind == "CoSimulation" else FMU2Model
        ident = (self.md.coSimulation if kind == "CoSimulation" else self.md.modelExchange)
        self.fmu = cls(guid=self.md.guid, unzipDirectory=self.unzipdir,
                       modelIdentifier=ident.modelIdentifier, instanceName="test")
        self.fmu.instantiate(callbacks=self.callbacks)

    def last_error(self) -> str:
        errors = [m for s, m in self.messages if s >= 3]
        return errors[-1] if errors else ""

    def init(self, **start):
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in start.items():
            if isinstance(value, bool):
                self.fmu.setBoolean([self.vr[name]], [value])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def close(self):
        try:
            self.fmu.freeInstance()
        except Exception:
            pass


import pytest


@pytest.fixture
def raw_fmu(fmu_file, tmp_path):
    """Factory: raw_fmu(kind="CoSimulation") -> RawFmu, freed after the test."""
    made = []

    def make(kind="CoSimulation"):
        r = RawFmu(fmu_file, kind, tmp_path=tmp_path / f"fmu{len(made)}")
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()
