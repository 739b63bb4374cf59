"""Home status and home latch enable of a Reis I/O card.

Home status (read, per card): the upper four bits tell per joint of the card
which side of its home edge the joint is on (0 = positive side, 1 = negative
side); the lower four bits, when enabled by the lower four bits of home latch
enable, latch low on the encoder's reference pulse (once per motor revolution)
and stay low until the enable bit is cleared. Bit k (and 4 + k) is the card's
joint k + 1. Joints that are not modelled read side 0 and latch 1.

Geometry (a parameter, robots.toml ``[robots.NAME.io]``): every motor gives its
reference pulse at the motor angles of the home posture ``home_q`` plus whole
revolutions; the home edge of joint k lies ``home_edge_offset_rev[k]`` motor
revolutions on the joint's positive side of its home pulse, so the homing
procedure (approach the edge from the positive side, enable the latch, creep
negative) always latches the pulse at ``home_q``.
"""

from __future__ import annotations

import math

from hil_interface.registers import BusError, BusErrorCode

__all__ = ["HomeSwitches"]

TWO_PI = 2.0 * math.pi


class HomeSwitches:
    """Home edges and reference-pulse latches of the (up to four) joints of a card.

    :param joints: per card joint, None (not modelled) or a tuple
        (plant index, home edge joint angle, home motor angle).
    """

    def __init__(self, joints: list[tuple[int, float, float] | None]) -> None:
        if len(joints) > 4:
            raise ValueError("a card has at most four joints")
        self.joints = list(joints) + [None] * (4 - len(joints))
        self.enable = 0      # lower four bits of home latch enable
        self.latched = 0     # bits whose latch dropped since enabled
        self.armed = False   # some modelled joint is enabled and not yet latched

    def write_enable(self, value: int, addr: int) -> None:
        if value & 0xF0 != 0xF0:
            raise BusError(addr, f"home latch enable {value:#04x}: the upper four bits must be "
                                 "kept high", BusErrorCode.VALUE)
        new = value & 0x0F
        self.latched &= new  # clearing an enable bit releases its latch
        self.enable = new
        self._update_armed()

    def _update_armed(self) -> None:
        self.armed = any(
            j is not None and self.enable >> k & 1 and not self.latched >> k & 1
            for k, j in enumerate(self.joints))

    def status(self, q) -> int:
        """The home status byte for joint angles q (plant order)."""
        side = 0
        for k, j in enumerate(self.joints):
            if j is not None and q[j[0]] < j[1]:
                side |= 1 << k
        return (side << 4) | (~self.latched & 0x0F)

    def observe(self, motor_before, motor_after) -> None:
        """Latch every enabled joint whose motor passed a reference pulse between
        two plant samples."""
        for k, j in enumerate(self.joints):
            if j is None or not self.enable >> k & 1 or self.latched >> k & 1:
                continue
            i, _, home_motor = j
            if (math.floor((motor_before[i] - home_motor) / TWO_PI)
                    != math.floor((motor_after[i] - home_motor) / TWO_PI)):
                self.latched |= 1 << k
        self._update_armed()
