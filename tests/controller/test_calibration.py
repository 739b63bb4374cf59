"""The software's own calibration (controller/calibration.toml): it starts
equal to the emulated hardware's figures (robots.toml [robots.NAME.io]) value
by value, a bad file is refused with its file and field named, and a
calibration error on the software side alone shows in what the software
reads (a 2 % gauge gain: a 2 % force error, the hardware unchanged)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from controller.calibration import CALIBRATION_TOML, Calibration, calibration, load_calibration
from controller.force_sensor import ForceChain, read_raw, start_conversion
from hil_interface.client import RegisterClient
from hil_interface.transports.inprocess import InProcessTransport
from io_emulator import rti600
from io_emulator.hardware import HardwareEmulator
from io_emulator.io_parameters import IoParameters, load_io
from robot_model.parameters import ParameterError, derived_robot, robot_names, robot_section
from robot_model.pinocchio_model import PinocchioArm

QUIET = [{"kind": "force_noise", "sigma_N": 0.0, "sigma_Nm": 0.0}]
SHARED = [f.name for f in dataclasses.fields(Calibration)
          if f.name != "robot" and not f.name.startswith("rti600_")]


def _has_io(name: str) -> bool:
    try:
        robot_section(name, "io")
    except ParameterError:
        return False
    return True


HARDWARE_ROBOTS = [n for n in robot_names() if _has_io(n)]


def test_every_shared_figure_is_a_figure_of_the_hardware():
    hardware = {f.name for f in dataclasses.fields(IoParameters)}
    assert set(SHARED) <= hardware
    assert "v15" in HARDWARE_ROBOTS and "v15-mismatch" in HARDWARE_ROBOTS


@pytest.mark.parametrize("robot", HARDWARE_ROBOTS)
def test_the_software_starts_with_the_hardwares_figures(robot):
    cal, io = calibration(robot), load_io(robot)
    for name in SHARED:
        np.testing.assert_array_equal(getattr(cal, name), getattr(io, name), err_msg=name)
    # the RTI-600's conversion: the card's 12 bits over +-10 V
    assert (cal.rti600_bits, cal.rti600_full_scale_V) == (rti600.BITS, rti600.FULL_SCALE_V)
    assert cal.tach_V_per_rad_s == io.tach_V_per_rad_s
    assert (cal.dac_min, cal.dac_max, cal.counts_per_rad) == (io.dac_min, io.dac_max,
                                                              io.counts_per_rad)


def test_robots_without_io_hardware_have_no_calibration():
    for robot in ("three-link", "single-link"):
        with pytest.raises(ParameterError, match=r"calibration.toml: \[robots.three-link\]|"
                                                 r"calibration.toml: \[robots.single-link\]"):
            calibration(robot)


def test_a_derived_robot_has_its_bases_calibration():
    assert calibration("v15-mismatch") is calibration("v15")
    truth = derived_robot("a-truth", "v15", {"links": {"mass": [10.0, 20.0, 30.0]}})
    assert calibration(truth) is calibration("v15")


def test_the_software_reads_codes_back_into_the_hardwares_intervals():
    cal = calibration("v15")
    codes = np.arange(4096)
    v = cal.volts_of_code(codes)
    # the hardware's converter puts each interval middle back on its own code
    assert [rti600.code(x) for x in v] == codes.tolist()
    assert np.array_equal(cal.code_of_volts(v), codes)
    assert cal.volts_of_code(2048) == pytest.approx(20.0 / 4096 / 2, abs=0)
    assert isinstance(cal.volts_of_code(7), float)


def _write(tmp_path, text: str):
    p = tmp_path / "calibration.toml"
    p.write_text(text)
    return p


def _v15_with(tmp_path, old: str, new: str):
    text = CALIBRATION_TOML.read_text()
    assert old in text
    return _write(tmp_path, text.replace(old, new))


@pytest.mark.parametrize("old,new,message", [
    ("K_DAC = 0.0049", "K_DAC = -0.0049", r"\[robots.v15\]: K_DAC: must be positive"),
    ("K_DAC = 0.0049", "K_DAC = \"x\"", r"\[robots.v15\]: K_DAC: expected a finite number"),
    ("encoder_counts_per_rev = 4000", "", r"\[robots.v15\]: encoder_counts_per_rev: missing"),
    ("dac_bits = 12", "dac_bits = 12\ndac_bitz = 12", r"\[robots.v15\]: dac_bitz: unknown field"),
    ("home_q = [0.0, 0.0, 0.0]", "home_q = [0.0, 0.0]", r"home_q: expected 3 numbers"),
    ('force_sensor_frame = "tool"', 'force_sensor_frame = "wrist"', r"force_sensor_frame: 'wrist'"),
    ("0.007969, -0.506204, ", "0.007969, ", r"force_calibration: \[0\]: expected 8 numbers"),
    ("[robots.v15]", "[robots.v15", r"not valid TOML"),
])
def test_a_bad_file_is_refused_naming_file_and_field(tmp_path, old, new, message):
    p = _v15_with(tmp_path, old, new)
    with pytest.raises(ParameterError, match=message) as info:
        load_calibration("v15", p)
    text = str(info.value)
    assert text.startswith(str(p)) and "\n" not in text


def test_a_rank_deficient_matrix_is_refused(tmp_path):
    rows = "\n".join(f"    [{', '.join(['1.0'] * 8)}]," for _ in range(6))
    text = CALIBRATION_TOML.read_text()
    start = text.index("force_calibration = [")
    p = _write(tmp_path, text[:start] + f"force_calibration = [\n{rows}\n]\n")
    with pytest.raises(ParameterError, match=r"\[robots.v15\]: force_calibration: rank below 6"):
        load_calibration("v15", p)


def test_a_robot_missing_from_the_file_is_named(tmp_path):
    p = _write(tmp_path, "[robots.other]\n")
    with pytest.raises(ParameterError, match=r"\[robots.v15-mismatch\]: missing .*other"):
        load_calibration("v15-mismatch", p)


# ---- the two sides made to differ ----

def _sensor_axes_load(hw, force):
    """The known load in the sensor's axes (link 3's, pinocchio's kinematics)."""
    arm = PinocchioArm("v15")
    pin.framesForwardKinematics(arm.model, arm.data, hw.plant.outputs().q)
    return arm.data.oMf[arm.tool].rotation.T @ np.asarray(force, float)


def test_a_2_percent_gauge_gain_error_on_the_software_side_is_a_2_percent_force_error():
    nominal = calibration("v15")
    wrong = dataclasses.replace(nominal, force_calibration=nominal.force_calibration * 1.02)
    board_before = load_io("v15").force_calibration.copy()
    load = np.array([30.0, -40.0, -80.0])             # N, base frame: |F| = 94.3 N
    with HardwareEmulator(faults=QUIET) as hw:
        client = RegisterClient(InProcessTransport(hw))
        hw.set_tool_force(load)
        start_conversion(client)
        hw.advance(5)
        expected = _sensor_axes_load(hw, load)
        readings = []
        for cal in (nominal, wrong):                  # CPU_0's chain: registers, C raw, units
            raw = read_raw(client)
            readings.append((raw, ForceChain(cal).wrench(raw)))
    (raw_a, w_ok), (raw_b, w_off) = readings
    assert raw_a == raw_b                             # the hardware gave the same gauges
    np.testing.assert_array_equal(load_io("v15").force_calibration, board_before)
    # quantisation of the gauges (half a count each) bounds the nominal error
    q = np.abs(nominal.force_calibration[:3]).sum(axis=1) * 0.5 / 256.0 * 44.48
    assert np.all(np.abs(w_ok[:3] - expected) <= q + 1e-9)
    # the software side's gain error: every component 2 % off, the load's norm 2 % too
    np.testing.assert_allclose(w_off, 1.02 * w_ok, rtol=1e-12, atol=1e-12)
    error = np.linalg.norm(w_off[:3]) / np.linalg.norm(load) - 1.0
    assert error == pytest.approx(0.02, abs=np.linalg.norm(q) / np.linalg.norm(load) * 1.02)
    assert np.linalg.norm(w_off[:3] - expected) > 5 * np.linalg.norm(q)
