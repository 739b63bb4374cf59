"""Selecting a law by name with NAME: value parameters (what ``v15 run
--controller NAME --param ...`` and CPU_2's ``controller`` / ``parameters``
requests use), the devices a law reads, the force loop's latency, and what
that latency does to a held contact."""

from __future__ import annotations

import numpy as np
import pytest

from controller.force_sensor import ForceArea
from experiments.impedance.force_loop import ForceLoop
from controller.impedance.parameters import ImpedanceParameters
from controller.law import law_devices, law_parameters, make_law
from controller.pi_law import PiGains
from station.run import prepare
from runtime.run_config import Ports, RunConfig
from hil_interface.client import RegisterClient
from io_emulator.hardware import HardwareEmulator
from hil_interface.transports.inprocess import InProcessTransport
from v15base.errors import UserError


def test_settings_are_applied_on_top_of_the_running_parameters():
    base = law_parameters("impedance", 0.01, {"b": 500, "k_z": 300})
    assert isinstance(base, ImpedanceParameters)
    p = law_parameters("impedance", 0.01, {"m_x": 5}, base=base)
    assert p.m.tolist() == [5.0, 20.0, 20.0]
    assert p.b.tolist() == [500.0] * 3 and p.k.tolist() == [200.0, 200.0, 300.0]
    assert p.pi.period == p.period == 0.01
    g = law_parameters("pi", 0.02, {"K_I": [1, 2, 3]}, base=PiGains(K_P=4000.0))
    assert g.K_I.tolist() == [1.0, 2.0, 3.0] and g.K_P.tolist() == [4000.0] * 3
    assert g.period == 0.02
    # the parameters build the law they are for
    law = make_law("impedance", "v15", p)
    assert law.parameters.m.tolist() == [5.0, 20.0, 20.0]


@pytest.mark.parametrize("name, settings, message", [
    ("impedance", {"b": -1}, "impedance b"),
    ("impedance", {"k_y": "stiff"}, "k_y"),
    ("impedance", {"stiffness": 5}, "unknown impedance parameter 'stiffness'"),
    ("impedance", {"threshold_N": -2}, "threshold_N"),
    ("impedance", {"adaptation": "maybe"}, "adaptation"),
    ("pi", {"K_P": -1}, "K_P"),
    ("pi", {"limit": "a"}, "PI limit"),
    ("pi", {"b": 100}, "unknown PI parameter 'b'"),
    ("fuzzy", {}, "unknown controller 'fuzzy'"),
])
def test_bad_settings_are_refused_naming_them(name, settings, message):
    with pytest.raises(UserError, match=message):
        law_parameters(name, 0.01, settings)


def test_a_run_is_refused_before_it_starts_for_a_bad_law():
    ports = Ports.from_base(20000)
    # the run's configuration is checked and completed by station.run.prepare
    # before any process starts
    with pytest.raises(UserError, match="unknown controller 'fuzzy'"):
        prepare(RunConfig(ports=ports, controller="fuzzy"))
    with pytest.raises(UserError, match="impedance m"):
        prepare(RunConfig(ports=ports, controller="impedance", controller_params={"m": 0}))
    cfg = prepare(RunConfig(ports=ports, controller="impedance", controller_params={"b": 900}))
    assert cfg.describe()["controller_params"] == {"b": 900}


def test_the_impedance_law_reads_the_force_sensor():
    assert law_devices(make_law("impedance")) == ("force",)
    assert law_devices(make_law("pi")) == ()


def test_force_area_clear_forgets_the_sample():
    area = ForceArea()
    area.put(10, [0, 0, 1.0, 0, 0, 0])
    area.clear()
    assert area.latest() is None and area.samples == 0


def test_force_loop_delay_hands_each_reading_over_ticks_later():
    hw = HardwareEmulator(faults=[{"kind": "force_noise", "sigma_N": 0.0, "sigma_Nm": 0.0}])
    try:
        loop = ForceLoop(RegisterClient(InProcessTransport(hw)), delay=2)
        loop.open()
        seen = []
        for k in range(6):
            hw.advance(10)
            hw.set_tool_force([0.0, 0.0, -10.0 * k])
            hw.advance(1)                 # the board converts the new force
            loop.tick(hw.time_ms)
            s = loop.area.latest()
            seen.append(None if s is None else (s.t_ms, s.wrench))
        assert seen[:2] == [None, None]
        for k in range(2, 6):
            t_ms, w = seen[k]
            assert t_ms == 11 * (k - 2) + 11
            # the reading of two ticks before: |F| = 10 (k - 2) N (sensor axes;
            # within the board's quantisation)
            assert np.linalg.norm(w[:3]) == pytest.approx(10.0 * (k - 2), abs=0.5)
        with pytest.raises(UserError, match="delay"):
            ForceLoop(loop.client, delay=-1)
    finally:
        hw.close()


def test_a_one_period_old_force_makes_the_held_contact_hunt():
    """Adaptive contact held on the table: with the force read just before
    each cycle the force wanders a few newtons around the model's
    k (surface - command) = 20 N; with the sample one period old (the
    four-process lockstep run) the joints' stick-slip turns into a hunt of
    twice the size or more - around the same mean."""
    from experiments.impedance.scenarios import simulate

    out = {}
    for delay in (0, 1):
        r = simulate("adaptive-contact", {"duration_s": 6.0, "t_event": 1.5,
                                          "force_delay_cycles": delay})
        f = r.force_z[r.t >= r.t[-1] - 2.0]
        out[delay] = (f.mean(), f.std())
    k_depth = 200.0 * 0.10
    assert out[0][0] == pytest.approx(k_depth, abs=3.0)
    assert out[1][0] == pytest.approx(k_depth, abs=3.0)
    assert out[1][1] > 2.0 * out[0][1]
    with pytest.raises(UserError, match="force_delay_cycles"):
        simulate("adaptive-contact", {"force_delay_cycles": 0.5})
