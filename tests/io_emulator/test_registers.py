"""The register map: every row of io.md resolves by (address, width,
direction); everything else is a bus error naming the address, and changes
nothing."""

from __future__ import annotations

import pickle

import pytest

from hil_interface import addresses as A
from hil_interface.registers import BusError, BusErrorCode, RegisterResult, check_value, signed
from io_emulator.register_map import Register, RegisterMap
from v15base.errors import UserError

# io.md's table, typed from the spec (not from hil_interface.addresses)
IO_MD_ROWS = (
    [(0x00FC0180, 8, d) for d in "rw"] + [(0x00FC0188, 8, d) for d in "rw"]
    + [(0x00FC0281, 8, "w"), (0x00FC0289, 8, "w")]
    + [(a, 16, d) for a in (0x00FC0000, 0x00FC0002, 0x00FC0004, 0x00FC0006, 0x00FC0008,
                            0x00FC000A) for d in "rw"]
    + [(a, 16, d) for a in (0x00FC0080, 0x00FC0082, 0x00FC0084, 0x00FC0086, 0x00FC0088,
                            0x00FC008A) for d in "rw"]
    + [(0x00FC0301, 8, "r"), (0x00FC0309, 8, "r"), (0x00FC0301, 8, "w"), (0x00FC0309, 8, "w")]
    + [(0x00FC0381, 8, "r"), (0x00FC0389, 8, "r")]
    + [(0x00FC0001, 8, "w"), (0x00FC0009, 8, "w")]
    + [(0x00FC0207, 8, "w"), (0x00FC020F, 8, "w")]
    + [(0x00FC0201, 8, "r"), (0x00FC0202, 8, "r"), (0x00FC0203, 8, "r")]
    + [(0x00FC0201, 8, "w"), (0x00FC0202, 8, "w"), (0x00FC0203, 8, "w")]
    + [(0xFFFFB400, 16, "w"), (0xFFFFB400, 16, "r")]
    + [(0xFFFFC000 + 2 * i, 16, "r") for i in range(8)]
    + [(a, 16, "r") for a in (0xFFFFC010, 0xFFFFC012, 0xFFFFC014, 0xFFFFC016)]
)


def access(hw, addr, width, direction):
    if direction == "r":
        return hw.read(addr, width)
    # a value every register of the table accepts
    value = 0xF0 if addr in (0x00FC0001, 0x00FC0009) else 0
    return hw.write(addr, width, value)


@pytest.mark.parametrize("addr,width,direction", IO_MD_ROWS,
                         ids=[f"{a:#010x}/{w}/{d}" for a, w, d in IO_MD_ROWS])
def test_every_row_of_io_md_is_mapped(hw, addr, width, direction):
    access(hw, addr, width, direction)  # no BusError


def test_constants_match_io_md():
    assert A.ENCODER == (0x00FC0000, 0x00FC0002, 0x00FC0004, 0x00FC0006, 0x00FC0008, 0x00FC000A)
    assert A.SERVO_DRIVER[0] == 0x00FC0080 and A.SERVO_DRIVER[5] == 0x00FC008A
    assert (A.SERVO_ENABLE_CARD0, A.STATUS_CARD0, A.WATCHDOG_CARD0) == (0x00FC0281, 0x00FC0301,
                                                                         0x00FC0301)
    assert (A.HOME_STATUS_CARD0, A.HOME_LATCH_CARD0, A.BINARY_INPUT_LATCH_CARD0) == (
        0x00FC0381, 0x00FC0001, 0x00FC0207)
    assert (A.RTI600_BASE, A.FORCE_DATA, A.AD_STOP, A.AD_START, A.RD_START, A.RD_STOP) == (
        0xFFFFB400, 0xFFFFC000, 0xFFFFC010, 0xFFFFC012, 0xFFFFC014, 0xFFFFC016)
    assert (A.CURRENT_MONITOR, A.TACHOMETER, A.HAND_CONTROLLER) == (
        (0, 1, 2), (3, 4, 5), (8, 9, 10, 11, 12, 13))
    wired = A.CURRENT_MONITOR + A.TACHOMETER + A.HAND_CONTROLLER
    assert len(set(wired)) == len(wired) and all(0 <= c < A.RTI600_CHANNELS for c in wired)


@pytest.mark.parametrize("addr,width,direction,code", [
    (0x00FC0001, 8, "r", BusErrorCode.DIRECTION),    # home latch enable is write-only
    (0x00FC0000, 8, "r", BusErrorCode.WIDTH),        # encoder 1 is a word
    (0x00FC0003, 8, "w", BusErrorCode.WIDTH),        # low byte of encoder 2's word
    (0x00FC0001, 16, "r", BusErrorCode.MISALIGNED),  # odd word access
    (0x00FC0301, 16, "r", BusErrorCode.MISALIGNED),
    (0x00FC0300, 16, "r", BusErrorCode.UNMAPPED),
    (0x00FC0281, 8, "r", BusErrorCode.DIRECTION),    # relays are write-only
    (0x00FC0381, 8, "w", BusErrorCode.DIRECTION),    # home status is read-only
    (0x00FC0208, 8, "w", BusErrorCode.DIRECTION),    # input byte 8 exists, no output byte 8
    (0x00FC020F, 8, "r", BusErrorCode.DIRECTION),    # card 1's latch is write-only
    (0xFFFFB400, 8, "r", BusErrorCode.WIDTH),
    (0xFFFFB402, 16, "r", BusErrorCode.UNMAPPED),    # inside the RTI-600's window
    (0xFFFFC000, 16, "w", BusErrorCode.DIRECTION),   # the force board is read-only
    (0xFFFFC012, 8, "r", BusErrorCode.WIDTH),
    (0x12345678, 16, "r", BusErrorCode.UNMAPPED),
    (0x00FC0000, 32, "r", BusErrorCode.WIDTH),
])
def test_bus_errors_name_the_address_and_why(hw, addr, width, direction, code):
    with pytest.raises(BusError) as info:
        access(hw, addr, width, direction)
    assert info.value.addr == addr
    assert info.value.code == code
    assert f"0x{addr:08x}" in str(info.value)
    assert isinstance(info.value, UserError)


def test_rti600_window_named_in_error(hw):
    with pytest.raises(BusError, match="RTI-600 has no register at offset 0x10"):
        hw.read(0xFFFFB410, 16)


def _snapshot(hw):
    """Every readable register without a read side effect."""
    skip = {A.RTI600_BASE, A.AD_START, A.AD_STOP, A.RD_START, A.RD_STOP}
    return {(r.address, r.width): hw.read(r.address, r.width) for r in hw.map.registers
            if r.direction == "r" and r.address not in skip}


def test_a_refused_access_changes_nothing(hw):
    hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
    hw.write(A.SERVO_DRIVER[0], 16, 123)
    before = _snapshot(hw)
    refused = [
        lambda: hw.write(A.HOME_LATCH_CARD0, 8, 0x01),     # upper bits must be high
        lambda: hw.write(A.RTI600_BASE, 16, 32),           # no channel 32
        lambda: hw.write(A.SERVO_DRIVER[0], 8, 5),
        lambda: hw.write(A.SERVO_DRIVER[0], 16, 70000),    # does not fit 16 bits
        lambda: hw.write(A.SERVO_DRIVER[0] + 1, 16, 5),
        lambda: hw.write(A.ENCODER[0], 16, "12"),
        lambda: hw.write(A.STATUS_CARD0, 16, 0),
        lambda: hw.write(A.FORCE_DATA, 16, 1),
    ]
    for f in refused:
        with pytest.raises(BusError):
            f()
    assert _snapshot(hw) == before
    assert hw.time_ms == 0


def test_write_accepts_signed_and_unsigned_patterns(hw):
    hw.write(A.SERVO_DRIVER[0], 16, -500)
    assert hw.read(A.SERVO_DRIVER[0], 16) == 0x10000 - 500
    assert signed(hw.read(A.SERVO_DRIVER[0], 16)) == -500
    hw.write(A.SERVO_DRIVER[0], 16, 0xFE0C)
    assert signed(hw.read(A.SERVO_DRIVER[0], 16)) == -500


def test_check_value_and_signed():
    assert check_value(0, 8, -1) == 0xFF
    assert check_value(0, 16, 65535) == 0xFFFF
    for bad in (256, -129, 1.5, True, None):
        with pytest.raises(BusError) as info:
            check_value(0, 8, bad)
        assert info.value.code == BusErrorCode.VALUE
    assert [signed(v) for v in (0, 1, 0x7FFF, 0x8000, 0xFFFF)] == [0, 1, 32767, -32768, -1]


def test_map_refuses_duplicate_and_bad_declarations():
    hook = lambda: 0  # noqa: E731
    with pytest.raises(ValueError, match="both claim"):
        RegisterMap([Register(0x10, 16, "r", "a", hook), Register(0x10, 16, "r", "b", hook)])
    with pytest.raises(ValueError, match="odd address"):
        Register(0x11, 16, "r", "odd", hook)
    with pytest.raises(ValueError, match="width"):
        Register(0x10, 32, "r", "wide", hook)
    with pytest.raises(ValueError, match="direction"):
        Register(0x10, 8, "x", "dir", hook)


def test_bus_error_pickles_and_compares():
    e = BusError(0x10, "because", BusErrorCode.VALUE)
    assert pickle.loads(pickle.dumps(e)) == e
    assert BusError.from_code(0x10, 2).code == BusErrorCode.MISALIGNED
    assert BusError.from_code(0x10, 99).code == BusErrorCode.MALFORMED
    assert not e.timed_out and BusError.no_response(0x10).timed_out
    assert str(BusError.no_response(0x10)) == "bus error at 0x00000010: no response (timeout)"


def test_a_result_carries_the_value_or_the_error():
    assert RegisterResult(7).checked() == 7 and RegisterResult(7).ok
    assert RegisterResult().checked() is None
    failed = RegisterResult(error=BusError(0x10, "because", BusErrorCode.VALUE))
    assert not failed.ok and failed.value is None
    with pytest.raises(BusError, match="bus error at 0x00000010: because"):
        failed.checked()
    assert pickle.loads(pickle.dumps(failed)) == failed
