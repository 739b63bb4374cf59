"""``v15 run --controller impedance --scenario NAME``, bad input, and the >>>
examples of the impedance modules."""

import doctest
import importlib
import json
from pathlib import Path

import pytest

import controller.impedance
from experiments.impedance.cli import SCENARIO_HELP
from experiments.impedance.scenarios import SCENARIOS, run_scenario
from v15hil.cli import main
from v15base.errors import UserError

PACKAGE = Path(controller.impedance.__file__).parent
MODULES = sorted(f"controller.impedance.{p.stem}" for p in PACKAGE.glob("*.py")
                 if ">>>" in p.read_text())


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_help_names_every_scenario():
    assert SCENARIO_HELP.split(", ") == list(SCENARIOS)


def test_run_scenario_json(capsys):
    code = main(["run", "--controller", "impedance", "--scenario", "padded-contact",
                 "--param", "duration_s=5", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"peak_contact_force_N", "bounces", "settling_s"}
    assert out["bounces"] == 0 and out["peak_contact_force_N"] > 10.0


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "step-force"], "needs --controller impedance"),
    (["--controller", "impedance", "--scenario", "bounce"], "unknown scenario 'bounce'"),
    (["--controller", "impedance", "--scenario", "step-force", "--param", "b"], "NAME=VALUE"),
    (["--controller", "impedance", "--scenario", "step-force", "--param", "kk=3"],
     "unknown parameter 'kk'"),
    (["--controller", "impedance", "--scenario", "step-force", "--param", "gap_m=0.1"],
     "does not apply"),
    (["--controller", "impedance", "--scenario", "step-force", "--param", "duration_s=1e9"],
     "duration_s"),
    # without --scenario: the four processes, checked before anything starts
    (["--controller", "impedance", "--param", "b=-3", "--lockstep", "--duration", "1"],
     "impedance b"),
    (["--controller", "pi", "--param", "b=3", "--lockstep", "--duration", "1"],
     "unknown PI parameter 'b'"),
    (["--controller", "fuzzy", "--lockstep", "--duration", "1"], "unknown controller 'fuzzy'"),
])
def test_bad_input_is_one_clear_line(argv, message, capsys):
    assert main(["run"] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_only_lockstep():
    with pytest.raises(UserError, match="lockstep"):
        run_scenario("step-force", {}, lockstep=False)
