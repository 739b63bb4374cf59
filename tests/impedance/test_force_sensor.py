"""The force sensor chain of CPU_0 (controller/force_sensor.py) against the
emulated board, read through the register protocol: calibration and units,
the 50-reading bias, tool transforms, and the lockstep LOOPREAD."""

import numpy as np
import pinocchio as pin
import pytest

from controller.force_sensor import (BIAS_SAMPLES, ForceArea, ForceChain, apply_tool,
                                     check_transform, read_raw, start_conversion)
from experiments.impedance.force_loop import ForceLoop
from hil_interface.client import RegisterClient
from io_emulator.hardware import HardwareEmulator
from hil_interface.transports.inprocess import InProcessTransport
from robot_model.pinocchio_model import PinocchioArm
from v15base.errors import UserError
from .conftest import IO

QUIET = [{"kind": "force_noise", "sigma_N": 0.0, "sigma_Nm": 0.0}]
Q_START = [0.7853, -0.7853, -0.524]           # the emulator's default start


def quantisation_N():
    return float(np.abs(IO.force_calibration[:3]).sum(axis=1).max() * 0.5
                 / IO.force_raw_counts_per_unit * IO.force_lb_to_N)


@pytest.fixture
def board():
    hw = HardwareEmulator(faults=QUIET)
    client = RegisterClient(InProcessTransport(hw))
    yield hw, client
    hw.close()


def tool_rotation(q):
    arm = PinocchioArm("v15")
    pin.framesForwardKinematics(arm.model, arm.data, np.asarray(q, float))
    return arm.data.oMf[arm.tool].rotation


def test_chain_gives_the_tool_force_in_sensor_axes(board):
    hw, client = board
    force = np.array([12.0, -7.0, -30.0])            # base frame
    hw.set_tool_force(force)
    start_conversion(client)
    hw.advance(5)
    w = ForceChain.for_robot("v15").wrench(read_raw(client))
    # the sensor sits on link 3: its axes are the tool frame's (robots.toml)
    assert IO.force_sensor_frame == "tool"
    np.testing.assert_allclose(tool_rotation(Q_START) @ w[:3], force, atol=quantisation_N())
    np.testing.assert_allclose(w[3:], 0.0, atol=0.05)   # the force acts at the sensor


def test_bias_is_the_mean_of_the_readings(board):
    hw, client = board
    hw.set_tool_force([0.0, 0.0, -20.0])
    start_conversion(client)
    hw.advance(5)
    chain = ForceChain.for_robot("v15")
    raws = [read_raw(client) for _ in range(BIAS_SAMPLES)]
    bias = chain.set_bias(raws)
    np.testing.assert_allclose(bias, chain.sensor_wrench(raws[0]))
    np.testing.assert_allclose(chain.wrench(read_raw(client)), 0.0, atol=1e-9)
    chain.zero_bias()
    assert np.linalg.norm(chain.wrench(read_raw(client))[:3]) == pytest.approx(20.0, abs=0.3)


def test_tool_transform_moves_the_wrench_to_the_tool_point():
    chain = ForceChain.for_robot("v15")
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(0.0, 0.0, np.pi / 2)    # tool axes turned 90 deg about z
    T[:3, 3] = [0.0, 0.0, 0.2]                                # 0.2 m along the sensor's z
    chain.set_tool(3, T)
    f_s = np.array([10.0, 0.0, 0.0])
    w = apply_tool(np.concatenate([f_s, np.zeros(3)]), T)
    # force 10 N along the sensor's x = the tool's -y; moment at the tool point
    # m = -p x f = (0, -2, 0) N m in sensor axes -> (-2, 0, 0) in tool axes
    np.testing.assert_allclose(w, [0.0, -10.0, 0.0, -2.0, 0.0, 0.0], atol=1e-12)
    chain.select(3)
    assert chain.tool == 3


@pytest.mark.parametrize("matrix, message", [
    (np.eye(3), "4x4"), ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "last row"),
    (np.diag([2.0, 1.0, 1.0, 1.0]), "rotation"), ("x", "not numeric")])
def test_bad_tool_transforms_are_refused(matrix, message):
    chain = ForceChain.for_robot("v15")
    with pytest.raises(UserError, match=message):
        chain.set_tool(0, matrix)
    np.testing.assert_array_equal(chain.tools[0], np.eye(4))
    with pytest.raises(UserError, match="tool number"):
        chain.select(5)
    assert chain.tool == 0
    np.testing.assert_array_equal(check_transform(np.eye(4)), np.eye(4))


def test_area_refuses_bad_samples():
    area = ForceArea()
    with pytest.raises(UserError, match="6 finite"):
        area.put(0, [1.0, 2.0])
    with pytest.raises(UserError, match="6 finite"):
        area.put(0, [np.nan] * 6)
    assert area.latest() is None and area.samples == 0
    area.put_message({"t_ms": 40, "wrench": [0, 0, 3.0, 0, 0, 0], "raw": [0] * 8})
    assert area.latest().t_ms == 40 and area.latest().wrench[2] == 3.0


def test_loop_biases_over_successive_ticks(board):
    hw, client = board
    hw.set_tool_force([0.0, 0.0, -15.0])
    loop = ForceLoop(client)
    with pytest.raises(UserError, match="not open"):
        loop.tick(0)
    loop.open()
    hw.advance(10)
    loop.begin_bias(3)
    for k in range(3):
        assert loop.biasing
        loop.tick(hw.time_ms)
        hw.advance(10)
    assert not loop.biasing
    loop.tick(hw.time_ms)
    np.testing.assert_allclose(loop.area.latest().wrench, 0.0, atol=1e-9)
    assert loop.area.samples == 4
    with pytest.raises(UserError, match="samples"):
        loop.begin_bias(0)
