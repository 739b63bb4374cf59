"""The I/O hardware figures CPU_2's software is configured with: the same
[robots.NAME.io] table of robots.toml the I/O emulator is built from (the
original software carried them as constants: counts per revolution, D/A
scale, the joint angles at home, the watchdog time). Parsed once, by
:func:`io_emulator.io_parameters.load_io`.

>>> hw = hardware_parameters("v15")
>>> hw.encoder_counts_per_rev
4000
"""

from __future__ import annotations

from io_emulator.io_parameters import IoParameters, load_io

__all__ = ["IoParameters", "hardware_parameters"]


def hardware_parameters(robot="v15") -> IoParameters:
    """The I/O figures of a robot (a name of robots.toml or a Robot; a robot
    derived from another one, such as a truth or robot file, has its base's)."""
    if isinstance(robot, str):
        return load_io(robot)
    return load_io(getattr(robot, "io_robot", "") or robot.name)
