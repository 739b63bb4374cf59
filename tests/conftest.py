"""Shared fixtures: the built FMU (built once per session)."""

import pytest


@pytest.fixture(scope="session")
def fmu_file():
    from plant_fmu.build import fmu_path

    return fmu_path()
