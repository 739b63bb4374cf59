"""The ``>>>`` examples in the io_emulator modules run and hold."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil

import pytest

import io_emulator

MODULES = sorted(
    m.name for m in pkgutil.walk_packages(io_emulator.__path__, "io_emulator.")
    if ">>>" in (importlib.util.find_spec(m.name).loader.get_source(m.name) or ""))


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
