"""The I/O hardware's manual (io.md) as named constants: bus addresses, bit
layouts, and the RTI-600 channel assignment (the wiring).

Addresses are the VME addresses the original CPUs used. Tuples are indexed by
joint (``ENCODER[0]`` is joint 1) or by card (``SERVO_ENABLE[1]`` is card 1).
Both sides read this module: the emulated hardware to decode an access and to
wire its signals, the software to address the cards. Scalings are not here:
each side has its own (the hardware's in robot_model/robots.toml
``[robots.NAME.io]``, the software's in controller/calibration.toml).

io.md gives no wiring figure for the RTI-600 ("the project defines the channel
assignment and documents it"): the channels below are that definition, one
wiring for every robot (docs/io_registers.md).

>>> hex(ENCODER[0]), hex(SERVO_DRIVER[2])
('0xfc0000', '0xfc0084')
>>> STATUS_CARD0 == WATCHDOG_CARD0   # one address, read: status, write: watchdog
True
>>> CURRENT_MONITOR, TACHOMETER
((0, 1, 2), (3, 4, 5))
"""

from __future__ import annotations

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
    "CURRENT_MONITOR",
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
    "RD_START",
    "RD_STOP",
    "RTI600_BASE",
    "RTI600_BUSY",
    "RTI600_CHANNELS",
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
RTI600_CHANNELS = 32             # single-ended, select by writing 0-31 to the base
RTI600_BUSY = 0x8000             # D15 while converting
RTI600_DATA_MASK = 0x0FFF        # the 12 data bits, offset binary

# the wiring (the project's channel assignment, see the module text)
CURRENT_MONITOR = (0, 1, 2)                 # amplifier current monitors, joints 1-3
TACHOMETER = (3, 4, 5)                      # divided tachometers, joints 1-3
HAND_CONTROLLER = (8, 9, 10, 11, 12, 13)    # hand controller axes x, y, z, roll, pitch, yaw

# ---- force-sensor A/D controller board ----
FORCE_BOARD_BASE = 0xFFFFC000
FORCE_DATA = 0xFFFFC000                                     # Force_Data: eight raw values
FORCE_DATA_WORDS = tuple(FORCE_DATA + 2 * i for i in range(8))  # their addresses
AD_STOP = 0xFFFFC010
AD_START = 0xFFFFC012
RD_START = 0xFFFFC014
RD_STOP = 0xFFFFC016

