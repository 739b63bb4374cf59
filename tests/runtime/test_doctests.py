"""The ``>>>`` examples in the runtime, process and recording modules run and hold."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil

import pytest

import controller.processes
import controller.recording
import controller.runtime

MODULES = sorted(
    m.name
    for pkg in (controller.runtime, controller.processes, controller.recording)
    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
    if ">>>" in (importlib.util.find_spec(m.name).loader.get_source(m.name) or ""))


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
