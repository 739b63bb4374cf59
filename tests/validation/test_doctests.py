"""The >>> examples of the validation and fault scenario modules."""

import doctest
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MODULES = sorted(
    ".".join(p.relative_to(ROOT).with_suffix("").parts)
    for folder in ("planner/validation", "controller/fault_scenarios")
    for p in (ROOT / folder).glob("*.py") if ">>>" in p.read_text())


def test_there_are_examples():
    assert {"planner.validation.measurement", "planner.validation.truth",
            "controller.fault_scenarios.scenario"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0
