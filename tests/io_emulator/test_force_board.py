"""The force-sensor A/D controller board: AD_Start / AD_Stop, RD_Start /
RD_Stop hand-over, eight raw values consistent with the wrist wrench through
the calibration matrix, about 1200 Hz, configurable noise."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hil_interface import addresses as A
from io_emulator.force_board import wrench_to_raw
from io_emulator.hardware import HardwareEmulator
from io_emulator.io_parameters import load_io
from hil_interface.registers import BusError, BusErrorCode, signed
from robot_model.pinocchio_model import PinocchioArm

IO = load_io("v15")
QUIET = [{"kind": "force_noise", "sigma_N": 0.0, "sigma_Nm": 0.0}]


def take(hw):
    """What the force server does: RD_Start, the eight values, RD_Stop."""
    hw.read(A.RD_START, 16)
    raw = [signed(hw.read(a, 16)) for a in A.FORCE_DATA_WORDS]
    hw.read(A.RD_STOP, 16)
    return np.array(raw)


def raw_to_wrench(raw, io):
    """io.md's reading of the raw values: F = C raw, forces * 44.48 -> N,
    torques * 1.1298 -> N m (with the board's own figures)."""
    units = np.array([io.force_lb_to_N] * 3 + [io.force_inlb_to_Nm] * 3)
    return io.force_calibration @ (np.asarray(raw, float) / io.force_raw_counts_per_unit) * units


def quantisation_bound(io):
    units = np.array([io.force_lb_to_N] * 3 + [io.force_inlb_to_Nm] * 3)
    return np.abs(io.force_calibration).sum(axis=1) * 0.5 / io.force_raw_counts_per_unit * units


@pytest.mark.parametrize("wrench", [[10.0, -20.0, 50.0, 1.0, -2.0, 0.5],
                                    [-120.0, 80.0, -130.0, 10.0, 11.0, -9.0], [0.0] * 6])
def test_raw_to_wrench_round_trip_within_quantisation(wrench):
    raw = wrench_to_raw(wrench, IO)
    assert raw.dtype.kind == "i" and raw.shape == (8,)
    back = raw_to_wrench(raw, IO)
    assert np.all(np.abs(back - wrench) <= quantisation_bound(IO) + 1e-12)


def test_board_reads_the_tool_force_in_the_sensor_frame():
    force = np.array([15.0, -25.0, 40.0])
    with HardwareEmulator(faults=QUIET) as hw:
        hw.set_tool_force(force)
        hw.read(A.AD_START, 16)
        hw.advance(5)
        measured = raw_to_wrench(take(hw), IO)
        # the sensor's axes are link 3's (tool frame): pinocchio's independent kinematics
        arm = PinocchioArm("v15")
        q = hw.plant.outputs().q
        pin.framesForwardKinematics(arm.model, arm.data, q)
        R = arm.data.oMf[arm.tool].rotation
        expected = np.concatenate([R.T @ force, np.zeros(3)])
        assert np.all(np.abs(measured - expected) <= quantisation_bound(IO) + 1e-9)
        assert np.linalg.norm(measured[:3]) == pytest.approx(np.linalg.norm(force), abs=0.5)


def test_nothing_before_ad_start_and_no_updates_after_ad_stop():
    with HardwareEmulator() as hw:
        hw.set_tool_force([0, 0, 30])
        hw.advance(10)
        assert take(hw).tolist() == [0] * 8
        hw.read(A.AD_START, 16)
        hw.advance(10)
        a = take(hw)
        assert a.any()
        hw.read(A.AD_STOP, 16)
        hw.advance(50)
        assert take(hw).tolist() == a.tolist()


def test_about_1200_frames_per_second():
    with HardwareEmulator(seed=2) as hw:  # default noise: every frame differs
        hw.read(A.AD_START, 16)
        changes, last = 0, None
        for _ in range(1000):
            hw.advance(1)
            raw = [hw.read(a, 16) for a in A.FORCE_DATA_WORDS]
            changes += raw != last
            last = raw
        # a 1 ms reader sees every ms in which at least one frame completed
        frames = hw.force_board.frames
        assert frames == 1000  # one frame visible per read at 1.2 frames/ms
        assert changes == 1000
    with HardwareEmulator(seed=2) as hw:
        hw.read(A.AD_START, 16)
        seen = 0
        for _ in range(100):
            hw.advance(10)
            seen = hw.force_board._completed(hw.time_ms)
        assert seen == pytest.approx(1200, abs=1)


def test_rd_start_holds_the_data_until_rd_stop():
    with HardwareEmulator(seed=4) as hw:
        hw.read(A.AD_START, 16)
        hw.advance(3)
        hw.read(A.RD_START, 16)
        held = [hw.read(a, 16) for a in A.FORCE_DATA_WORDS]
        for _ in range(10):
            hw.advance(1)
            assert [hw.read(a, 16) for a in A.FORCE_DATA_WORDS] == held
        hw.read(A.RD_STOP, 16)
        hw.advance(1)
        assert [hw.read(a, 16) for a in A.FORCE_DATA_WORDS] != held


@pytest.mark.parametrize("sigma", [0.25, 5.0])
def test_noise_level(sigma):
    faults = [{"kind": "force_noise", "sigma_N": sigma, "sigma_Nm": 0.0}]
    with HardwareEmulator(seed=7, faults=faults) as hw:
        hw.set_tool_force([0.0, 0.0, 20.0])
        hw.read(A.AD_START, 16)
        samples = []
        for _ in range(800):
            hw.advance(1)
            samples.append(raw_to_wrench(take(hw), IO))
        f = np.array(samples)[:, :3]
        assert f.std(axis=0) == pytest.approx([sigma] * 3, rel=0.15, abs=0.12)


def test_the_board_is_read_only_16_bit(hw):
    with pytest.raises(BusError) as info:
        hw.write(A.AD_START, 16, 0)
    assert info.value.code == BusErrorCode.DIRECTION
    with pytest.raises(BusError) as info:
        hw.read(A.FORCE_DATA_WORDS[1], 8)
    assert info.value.code == BusErrorCode.WIDTH


def test_the_sensor_feels_the_plants_hanging_mass_until_its_release():
    m, g = 2.55, 9.81  # about 25 N, the step-force experiment of impedance.md
    overrides = {"hanging_mass": m, "hanging_release_time": 0.1}
    with HardwareEmulator(faults=QUIET, plant_overrides=overrides) as hw:
        hw.read(A.AD_START, 16)
        hw.advance(50)
        arm = PinocchioArm("v15")
        pin.framesForwardKinematics(arm.model, arm.data, hw.plant.outputs().q)
        R = arm.data.oMf[arm.tool].rotation
        weight = R.T @ np.array([0.0, 0.0, -m * g])   # gravity is -z in the base frame
        measured = raw_to_wrench(take(hw), IO)
        assert np.all(np.abs(measured[:3] - weight) <= quantisation_bound(IO)[:3] + 1e-9)
        hw.advance(100)  # released at 100 ms
        assert np.abs(raw_to_wrench(take(hw), IO)).max() <= quantisation_bound(IO).max()


def test_plant_overrides_need_our_own_plant():
    from plant_fmu.plant import Plant
    from v15base.errors import UserError

    with Plant() as plant:
        with pytest.raises(UserError, match="plant_overrides"):
            HardwareEmulator(plant=plant, plant_overrides={"hanging_mass": 1.0})
