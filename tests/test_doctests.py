"""The ``>>>`` examples of every module of the project run and hold (one
runner for all packages: a module with examples is found, never listed)."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil
import tomllib
from pathlib import Path

import pytest

# every top-level package of the tree: the layers of pyproject.toml's import contracts
PACKAGES = tuple(tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
                 ["tool"]["importlinter"]["root_packages"])


def _modules() -> list[str]:
    out = []
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        for m in pkgutil.walk_packages(pkg.__path__, name + "."):
            source = importlib.util.find_spec(m.name).loader.get_source(m.name) or ""
            if ">>>" in source:
                out.append(m.name)
    return sorted(out)


MODULES = _modules()


def test_every_package_has_examples():
    assert {m.split(".")[0] for m in MODULES} >= {"controller", "io_emulator", "planner",
                                                  "v15hil"}


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    # an example that does not run must say so (``# doctest: +SKIP``)
    tests = doctest.DocTestFinder().find(module)
    skipped = sum(1 for t in tests for e in t.examples if e.options.get(doctest.SKIP))
    assert result.attempted + skipped > 0, f"{name}: its '>>>' lines are not examples"
