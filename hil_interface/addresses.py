"""Bus addresses of the emulated I/O hardware (io.md), the RTI-600 channel
assignment and the scaling constants, as named constants.

Addresses are the VME addresses the original CPUs used. Tuples are indexed by
joint (``ENCODER[0]`` is joint 1) or by card (``SERVO_ENABLE[1]`` is card 1).
The channel map and the scalings are robot facts, read from the V15's
``[robots.v15.io]`` table of robot_model/robots.toml; the I/O emulator of another
robot reads its own table (see :func:`io_emulator.io_parameters.load_io`).

>>> hex(ENCODER[0]), hex(SERVO_DRIVER[2])
('0xfc0000', '0xfc0084')
>>> STATUS_CARD0 == WATCHDOG_CARD0   # one address, read: status, write: watchdog
True
"""

from __future__ import annotations

import math

from io_emulator.io_parameters import load_io
from robot_model.parameters import load_robot

__all__ = [
    "AD8",
    "AD_START",
    "AD_STOP",
    "BINARY_INPUTS",
    "BINARY_INPUT_LATCH",
    "BINARY_INPUT_LATCH_CARD0",
    "BINARY_INPUT_LATCH_CARD1",
    "BINARY_IO_BASE",
    "BINARY_OUTPUTS",
    "COUNTS_PER_REV",
    "CURRENT_MONITOR",
    "CURRENT_MONITOR_A_PER_V",
    "ENCODER",
    "FORCE_BOARD_BASE",
    "FORCE_DATA",
    "FORCE_DATA_WORDS",
    "HAND_CONTROLLER",
    "HOME_LATCH",
    "HOME_LATCH_CARD0",
    "HOME_LATCH_CARD1",
    "HOME_STATUS",
    "HOME_STATUS_CARD0",
    "HOME_STATUS_CARD1",
    "JOINT_RAD_PER_COUNT",
    "K_DAC",
    "RD_START",
    "RD_STOP",
    "RTI600_BASE",
    "RTI600_BUSY",
    "RTI600_DATA_MASK",
    "RTI600_SIZE",
    "SERVO_DRIVER",
    "SERVO_ENABLE",
    "SERVO_ENABLE_CARD0",
    "SERVO_ENABLE_CARD1",
    "STATUS",
    "STATUS_CARD0",
    "STATUS_CARD1",
    "STATUS_INTERFACE_FAILURE",
    "STATUS_WATCHDOG",
    "TACHOMETER",
    "TACH_DIVIDER",
    "TACH_V_PER_KRPM",
    "WATCHDOG",
    "WATCHDOG_CARD0",
    "WATCHDOG_CARD1",
    "WATCHDOG_FULL",
]

CARD_STRIDE = 8  # card 1's byte registers sit 8 bytes above card 0's

# ---- Reis I/O cards (card 0: joints 1-4, card 1: joints 5-6) ----
ENCODER = (0x00FC0000, 0x00FC0002, 0x00FC0004, 0x00FC0006, 0x00FC0008, 0x00FC000A)
SERVO_DRIVER = (0x00FC0080, 0x00FC0082, 0x00FC0084, 0x00FC0086, 0x00FC0088, 0x00FC008A)
AD8 = (0x00FC0180, 0x00FC0188)                  # 8-bit A/D converter (unused)
SERVO_ENABLE = (0x00FC0281, 0x00FC0289)         # write 1: relays closed, 0: open
STATUS = (0x00FC0301, 0x00FC0309)               # read
WATCHDOG = STATUS                               # write: reload the count-down
HOME_STATUS = (0x00FC0381, 0x00FC0389)          # read
HOME_LATCH = (0x00FC0001, 0x00FC0009)           # byte write (word access: encoder)
BINARY_INPUT_LATCH = (0x00FC0207, 0x00FC020F)   # write 0: latch the inputs
BINARY_IO_BASE = 0x00FC0201
BINARY_INPUTS = tuple(range(0x00FC0201, 0x00FC0209))   # 8 bytes = 64 inputs, read
BINARY_OUTPUTS = tuple(range(0x00FC0201, 0x00FC0207))  # 6 bytes = 48 outputs, write

SERVO_ENABLE_CARD0, SERVO_ENABLE_CARD1 = SERVO_ENABLE
STATUS_CARD0, STATUS_CARD1 = STATUS
WATCHDOG_CARD0, WATCHDOG_CARD1 = WATCHDOG
HOME_STATUS_CARD0, HOME_STATUS_CARD1 = HOME_STATUS
HOME_LATCH_CARD0, HOME_LATCH_CARD1 = HOME_LATCH
BINARY_INPUT_LATCH_CARD0, BINARY_INPUT_LATCH_CARD1 = BINARY_INPUT_LATCH

STATUS_INTERFACE_FAILURE = 0x01  # status bit 0
STATUS_WATCHDOG = 0x08           # status bit 3
WATCHDOG_FULL = 0xFF             # the longest count-down (about 20 ms)

# ---- RTI-600 A/D card ----
RTI600_BASE = 0xFFFFB400
RTI600_SIZE = 256
RTI600_BUSY = 0x8000             # D15 while converting
RTI600_DATA_MASK = 0x0FFF

# ---- force-sensor A/D controller board ----
FORCE_BOARD_BASE = 0xFFFFC000
FORCE_DATA = 0xFFFFC000                                     # Force_Data: eight raw values
FORCE_DATA_WORDS = tuple(FORCE_DATA + 2 * i for i in range(8))  # their addresses
AD_STOP = 0xFFFFC010
AD_START = 0xFFFFC012
RD_START = 0xFFFFC014
RD_STOP = 0xFFFFC016

# ---- robot facts of the V15 (robots.toml [robots.v15.io]) ----
_IO = load_io("v15")
K_DAC = _IO.K_DAC
COUNTS_PER_REV = _IO.encoder_counts_per_rev
CURRENT_MONITOR = _IO.rti600_current_monitor
TACHOMETER = _IO.rti600_tachometer
HAND_CONTROLLER = _IO.rti600_hand_controller
CURRENT_MONITOR_A_PER_V = _IO.current_monitor_A_per_V
TACH_V_PER_KRPM = _IO.tach_V_per_krpm
TACH_DIVIDER = _IO.tach_divider
# one software encoder count in joint angle, gear ratio included (io.md: 5e-6 pi rad)
JOINT_RAD_PER_COUNT = (2.0 * math.pi / COUNTS_PER_REV
                       * abs(float(load_robot("v15").drives.motor_to_joint[0][0])))
del _IO
