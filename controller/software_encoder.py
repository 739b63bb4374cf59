"""The software encoder of CPU_2: extended counts from the I/O card's 16-bit
up/down counters, and the encoder jump check.

Each cycle the difference between successive 16-bit readings is added to the
software count; a difference above +32767 is an underflow of the card's
counter (subtract 65536), below -32768 an overflow (add 65536), as io.md says.

A difference larger than the motor can physically turn in one cycle is a fatal
error (a broken encoder line, a counter glitch): :meth:`SoftwareEncoder.update`
reports it and leaves the software count unchanged for that joint.

>>> enc = SoftwareEncoder([65530, 0, 0], max_step=100)
>>> enc.update([4, 0, 0])      # 65530 -> 4 is +10 through the rollover
[]
>>> enc.counts
[10, 0, 0]
"""

from __future__ import annotations

import math
from typing import Sequence

from controller.joint_angles import encoder_counts_per_rev

__all__ = ["COUNTER_MODULUS", "SoftwareEncoder", "max_counts_per_cycle", "unwrap_difference"]

COUNTER_MODULUS = 65536  # the card's 16-bit counters


def unwrap_difference(new: int, old: int) -> int:
    """Signed count difference between two 16-bit readings (rollover handled)."""
    d = int(new) - int(old)
    if d > 32767:
        d -= COUNTER_MODULUS
    elif d < -32768:
        d += COUNTER_MODULUS
    return d


def max_counts_per_cycle(robot, period_s: float, margin: float = 1.5) -> int:
    """Largest encoder change per cycle a motor can physically make, with a margin.

    The motor speed limit is the servo amplifier's full-scale speed: at
    v_in_max the velocity loop settles where K_tach * omega = v_in_max
    (10 V / 0.024 V s/rad = 417 rad/s, the "about 4000 rpm" of io.md); the
    supply's no-load speed V_cc / K_m is the hard ceiling, and the larger of
    the two is taken so that an external push cannot trip the check. Both come
    from robots.toml; counts per revolution from the software's calibration.
    """
    r = robot
    if r.amplifier is None:
        raise ValueError(f"robot {r.name!r} has no servo amplifier parameters")
    omega_amp = r.amplifier.v_in_max / r.amplifier.K_tach
    omega_supply = r.drives.V_cc / float(max(r.drives.K_m))
    omega = max(omega_amp, omega_supply)
    counts_per_s = omega / (2.0 * math.pi) * encoder_counts_per_rev(r)
    if not margin >= 1.0:
        raise ValueError(f"margin = {margin} must be >= 1")
    return int(math.ceil(counts_per_s * period_s * margin))


class SoftwareEncoder:
    """Extended counts of the joints' motor encoders (one per joint).

    :param first: the counters' first 16-bit readings (software count 0 there).
    :param max_step: encoder jump threshold, counts per cycle.
    """

    def __init__(self, first: Sequence[int], max_step: int) -> None:
        self._last = [int(x) for x in first]
        self.counts = [0] * len(self._last)
        self.max_step = int(max_step)

    def update(self, readings: Sequence[int]) -> list[tuple[int, int]]:
        """Add one cycle's readings. Returns [(joint index, difference), ...]
        for joints whose difference exceeds max_step (their count is kept)."""
        jumps = []
        last, counts, limit = self._last, self.counts, self.max_step
        for j, raw in enumerate(readings):
            d = unwrap_difference(raw, last[j])
            last[j] = int(raw)
            if -limit <= d <= limit:
                counts[j] += d
            else:
                jumps.append((j, d))
        return jumps

    def zero(self, joint: int) -> None:
        """Zero one joint's software count (homing)."""
        self.counts[joint] = 0

    def set_count(self, joint: int, value: int) -> None:
        self.counts[joint] = int(value)
