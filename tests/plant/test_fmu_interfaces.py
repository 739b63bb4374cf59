"""Both FMI interfaces simulate and agree; FMU state round trips exactly; bad
inputs and illegal call sequences are refused with a logged reason."""

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from plant_fmu.plant import Plant
from plant_fmu.signals import zero_order_hold


OUT = ["q[1]", "q[2]", "q[3]", "current[2]", "energy_total", "brake_engaged"]


def _input_signal(servo_off_at=None):
    """A 100 Hz zero-order-hold voltage sequence that moves all three joints."""
    t = np.arange(0.0, 2.0, 0.01)
    enable = np.ones(len(t), dtype=bool)
    if servo_off_at is not None:
        enable[t >= servo_off_at] = False
    return zero_order_hold(t, {
        "servo_voltage[1]": 2.0 * np.sin(2 * np.pi * 0.5 * t),
        "servo_voltage[2]": 0.2 + 0.5 * np.sin(2 * np.pi * 0.7 * t),
        "servo_voltage[3]": -0.5 * np.sin(2 * np.pi * 0.9 * t),
        "force_ext[1]": 0.0 * t, "force_ext[2]": 0.0 * t, "force_ext[3]": 0.0 * t,
        "servo_enable": enable,
    })


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_simulates_in_both_interfaces(fmu_file, kind):
    r = simulate_fmu(str(fmu_file), fmi_type=kind, stop_time=2.0, output_interval=0.01,
                     input=_input_signal(), output=OUT)
    assert len(r) >= 200
    assert np.ptp(r["q[1]"]) > 0.01 and np.ptp(r["q[3]"]) > 0.001  # it moved
    assert np.all(np.isfinite(r["energy_total"])) and r["energy_total"][-1] > 0
    assert not r["brake_engaged"][-1]


def test_model_exchange_agrees_with_co_simulation(fmu_file):
    kw = dict(stop_time=2.0, output_interval=0.01, input=_input_signal(), output=OUT)
    cs = simulate_fmu(str(fmu_file), fmi_type="CoSimulation", **kw)
    me = simulate_fmu(str(fmu_file), fmi_type="ModelExchange", relative_tolerance=1e-7,
                      record_events=False, **kw)
    n = min(len(cs), len(me))
    assert np.allclose(cs["time"][:n], me["time"][:n])
    for name in ("q[1]", "q[2]", "q[3]"):
        assert np.max(np.abs(cs[name][:n] - me[name][:n])) < 2e-4, name
    assert me["energy_total"][n - 1] == pytest.approx(cs["energy_total"][n - 1], rel=5e-3)


# fmpy's root function re-applies every input, servo_enable included, in
# continuous-time mode; the FMU refuses that change (FMI 2.0: discrete inputs
# change in event mode) and fmpy applies it at the input event right after -
# the refusal inside fmpy's callback shows as an unraisable exception
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_brakes_in_model_exchange_hold_after_servo_off(fmu_file):
    sig = _input_signal(servo_off_at=1.0)
    r = simulate_fmu(str(fmu_file), fmi_type="ModelExchange", stop_time=2.0,
                     output_interval=0.01, input=sig, output=OUT)
    after = r[r["time"] > 1.05]
    assert after["brake_engaged"].all()
    assert np.ptp(after["q[2]"]) < 1e-9 and np.ptp(after["q[3]"]) < 1e-9


def test_fmu_state_round_trip_resumes_bit_identically(fmu_file):
    with Plant() as plant:
        plant.set_inputs(servo_voltage=(1.0, 0.3, -0.4), servo_enable=True)
        for _ in range(50):
            plant.step(0.01)
        snap = plant.get_state()
        ref = []
        for k in range(50):
            plant.set_inputs(servo_voltage=(math.sin(k / 7), 0.2, -0.1))
            plant.step(0.01)
            ref.append(plant.outputs())
        plant.set_state(snap)
        for k in range(50):
            plant.set_inputs(servo_voltage=(math.sin(k / 7), 0.2, -0.1))
            plant.step(0.01)
            o = plant.outputs()
            for field in ("q", "qd", "current", "energy", "motor_angle"):
                assert np.array_equal(getattr(o, field), getattr(ref[k], field)), (k, field)
            assert o.energy_total == ref[k].energy_total
        plant.free_state(snap)


def test_serialized_state_round_trip(raw_fmu):
    raw = raw_fmu()
    raw.init(servo_enable=True)
    f = raw.fmu
    f.setReal([raw.vr["servo_voltage[1]"]], [1.5])
    f.doStep(0.0, 0.2)
    blob = f.serializeFMUstate(f.getFMUstate())
    f.doStep(0.2, 0.2)
    q_ref = f.getReal([raw.vr["q[1]"]])[0]
    state = f.deSerializeFMUstate(blob)
    f.setFMUstate(state)
    f.doStep(0.2, 0.2)
    assert f.getReal([raw.vr["q[1]"]])[0] == q_ref
    with pytest.raises(FMICallException):
        f.deSerializeFMUstate(b"not a state" * 3)
    assert "not a state of this model" in raw.last_error()


def test_co_simulation_step_grouping_is_bit_identical(fmu_file):
    with Plant() as a, Plant() as b:
        for p in (a, b):
            p.set_inputs(servo_voltage=(2.0, -0.5, 0.7), servo_enable=True)
        a.step(0.050)
        for _ in range(50):
            b.step(0.001)
        assert np.array_equal(a.outputs().q, b.outputs().q)
        assert a.outputs().energy_total == b.outputs().energy_total


def test_nan_input_is_refused_and_changes_nothing(raw_fmu):
    raw = raw_fmu()
    raw.init(servo_enable=True)
    f = raw.fmu
    vr = raw.vr["servo_voltage[1]"]
    f.setReal([vr], [0.5])
    with pytest.raises(FMICallException):
        f.setReal([vr, raw.vr["servo_voltage[2]"]], [1.0, float("nan")])
    assert "servo_voltage[2]" in raw.last_error() and "not finite" in raw.last_error()
    assert f.getReal([vr]) == [0.5]  # the whole call was refused
    f.doStep(0.0, 0.01)  # the instance goes on


def test_out_of_range_parameter_is_refused(raw_fmu):
    raw = raw_fmu()
    with pytest.raises(FMICallException):
        raw.fmu.setReal([raw.vr["step_size"]], [1.0])
    assert "step_size" in raw.last_error() and "outside" in raw.last_error()
    with pytest.raises(FMICallException):
        raw.fmu.setReal([raw.vr["link_mass[3]"]], [-1.0])
    raw.init()  # defaults untouched: initialises fine


def test_parameter_after_initialisation_is_refused(raw_fmu):
    raw = raw_fmu()
    raw.init()
    with pytest.raises(FMICallException):
        raw.fmu.setReal([raw.vr["link_mass[3]"]], [28.5])
    assert "cannot be set now" in raw.last_error()
    with pytest.raises(FMICallException):
        raw.fmu.setReal([raw.vr["q[1]"]], [0.0])  # an output


def test_illegal_call_sequences_are_refused(raw_fmu):
    raw = raw_fmu()
    f = raw.fmu
    with pytest.raises(FMICallException):
        f.doStep(0.0, 0.01)  # before initialisation
    assert "fmi2DoStep: not allowed" in raw.last_error()
    with pytest.raises(FMICallException):
        f.exitInitializationMode()  # not in initialisation mode
    raw.init()
    with pytest.raises(FMICallException):
        f.doStep(5.0, 0.01)  # wrong communication point
    assert "communication point" in raw.last_error()
    with pytest.raises(FMICallException):
        f.doStep(0.0, -1.0)
    with pytest.raises(FMICallException):
        f.getReal([100000])
    assert "no Real with value reference" in raw.last_error()
    f.terminate()
    with pytest.raises(FMICallException):
        f.doStep(0.0, 0.01)  # after terminate
    f.reset()
    raw.init()  # usable again after reset
    f.doStep(0.0, 0.01)


def test_model_exchange_calls_refused_in_co_simulation(raw_fmu):
    raw = raw_fmu()
    raw.init()
    from ctypes import POINTER, byref, c_int, c_void_p

    from fmpy.fmi2 import fmi2EventInfo
    fn = raw.fmu.dll.fmi2NewDiscreteStates
    fn.argtypes, fn.restype = [c_void_p, POINTER(fmi2EventInfo)], c_int
    info = fmi2EventInfo()
    status = fn(raw.fmu.component, byref(info))
    assert status == 3
    assert "not allowed" in raw.last_error() or "Model Exchange" in raw.last_error()


def test_singular_transmission_refused_at_initialisation(raw_fmu):
    raw = raw_fmu()
    f = raw.fmu
    f.setupExperiment(startTime=0.0)
    f.setReal([raw.vr[f"motor_to_joint[{k},{k}]"] for k in (1, 2, 3)], [0.0, 0.0, 0.0])
    f.enterInitializationMode()
    with pytest.raises(FMICallException):
        f.exitInitializationMode()
    assert "motor_to_joint is singular" in raw.last_error()


def test_contact_and_release_events_in_model_exchange_agree_with_co_simulation(fmu_file):
    """Lowering the tool onto a padded surface (state events) with a hanging
    mass released at 0.5 s (a time event): ME and CS tell the same story."""
    t = np.arange(0.0, 1.5, 0.01)
    sig = zero_order_hold(t, {
        "servo_voltage[1]": 0.0 * t, "servo_voltage[2]": np.where(t < 1.0, -0.8, 0.8),
        "servo_voltage[3]": 0.0 * t, "force_ext[1]": 0.0 * t, "force_ext[2]": 0.0 * t,
        "force_ext[3]": 0.0 * t, "servo_enable": np.ones(len(t), bool)})
    start = {"surface_enabled": True, "surface_height": 0.93, "pad_thickness": 0.01,
             "hanging_mass": 2.0, "hanging_release_time": 0.5}
    out = ["tip_position[3]", "contact_force[3]", "tool_force[3]", "q[2]"]
    kw = dict(stop_time=1.5, output_interval=0.01, input=sig, output=out, start_values=start)
    cs = simulate_fmu(str(fmu_file), fmi_type="CoSimulation", **kw)
    me = simulate_fmu(str(fmu_file), fmi_type="ModelExchange", relative_tolerance=1e-7,
                      record_events=False, **kw)
    assert cs["contact_force[3]"].max() > 10.0  # it did touch
    assert np.all(cs["contact_force[3]"] >= 0.0) and np.all(me["contact_force[3]"] >= 0.0)
    n = min(len(cs), len(me))
    assert np.max(np.abs(cs["tip_position[3]"][:n] - me["tip_position[3]"][:n])) < 1e-3
    before, after = me["time"] < 0.49, me["time"] > 0.51
    assert np.allclose(me["tool_force[3]"][before & (me["contact_force[3]"] == 0)], -2.0 * 9.81)
    assert np.all(me["tool_force[3]"][after] == me["contact_force[3]"][after])
