"""``v15 process`` takes the controller law's ``--param NAME=VALUE`` as ``v15
run`` does: the same option read by the same ``config_from_args`` into
``RunConfig.controller_params``, checked before the process starts (a bad
value is refused naming it, exit status 2), and CPU_2 started on its own runs
its law with them."""

from __future__ import annotations

import subprocess

import pytest

from station.process_cli import config_from_args
from v15hil.cli import build_parser
from v15base.errors import UserError

from .test_standalone import V15, free_base, processes_on_their_own


def _config(argv: list[str], supervised: bool):
    return config_from_args(build_parser().parse_args(argv), supervised=supervised)


def test_process_and_run_read_param_alike():
    law = ["--controller", "impedance", "--param", "b=1000", "--param", "k_z=300",
           "--param", "adaptation=true"]
    cpu2 = _config(["process", "cpu2", *law], supervised=False)
    run = _config(["run", *law], supervised=True)
    assert cpu2.controller == "impedance"
    assert cpu2.controller_params == {"b": 1000, "k_z": 300, "adaptation": True}
    assert run.controller_params == cpu2.controller_params
    pi = _config(["process", "cpu2", "--param", "K_P=4000"], supervised=False)
    assert pi.controller == "pi" and pi.controller_params == {"K_P": 4000}
    assert _config(["process", "hardware"], supervised=False).controller_params == {}


@pytest.mark.parametrize("params, named", [
    (["b=-1"], "impedance b"),
    (["stiffness=1"], "'stiffness'"),
    (["b"], "--param 'b': expected NAME=VALUE"),
    (["adaptation=maybe"], "adaptation"),
])
def test_process_refuses_a_bad_param_naming_it(params, named):
    argv = ["process", "cpu2", "--controller", "impedance"]
    for p in params:
        argv += ["--param", p]
    with pytest.raises(UserError, match=named.replace("(", r"\(")):
        _config(argv, supervised=False)


def test_process_with_a_bad_param_exits_2_before_starting():
    r = subprocess.run(V15 + ["process", "cpu2", "--controller", "pi", "--param", "K_P=-5",
                              "--base-port", str(free_base())],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("v15: error: K_P = [-5.0, -5.0, -5.0] is outside"), r.stderr


def test_cpu2_on_its_own_runs_its_law_with_the_params():
    from runtime.zenoh_layout import request

    common = ["--lockstep", "--base-port", str(free_base()), "--duration", "0.5"]
    argv = {"hardware": ["--expect", "cpu0,cpu2"], "cpu0": [],
            "cpu2": ["--controller", "impedance", "--param", "b=1000", "--param", "k_z=300"]}
    with processes_on_their_own(argv, common) as (session, lay, _status):
        cpu2 = request(session, lay.control("cpu2"), {"command": "status"})
        assert cpu2["law"] == "impedance" and cpu2["faults"] == []
        assert cpu2["law_parameters"]["b"] == [1000.0] * 3
        assert cpu2["law_parameters"]["k"] == [200.0, 200.0, 300.0]
        assert cpu2["devices_opened"] == ["force"]
