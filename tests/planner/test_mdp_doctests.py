"""The ``>>>`` examples of the MDP, baseline and parallel modules run and hold."""

import doctest
import importlib

import pytest

MODULES = ["planner.grid", "planner.mdp", "planner.mdp_time", "planner.mdp_phase",
           "planner.phase_stages", "planner.phase_start", "planner.search_ranges",
           "planner.baselines", "planner.methods", "planner.parallel", "planner.study"]


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
