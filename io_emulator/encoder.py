"""A joint encoder counter of the Reis I/O card: a 16-bit up/down counter of
the motor encoder's quadrature pulses, derived from the motor angle.

The counter reads ``floor(angle * counts_per_rad) + base`` modulo 65536, so it
wraps in both directions exactly as the hardware counter does; ``base`` holds
the arbitrary power-up value and any preload written by the software.

>>> enc = EncoderCounter(4000, initial=65530)
>>> enc.value(0.0), enc.value(2 * 3.141592653589793 * 10 / 4000)   # +10 counts: wraps
(65530, 4)
"""

from __future__ import annotations

import math

__all__ = ["EncoderCounter"]


class EncoderCounter:
    """One 16-bit encoder counter.

    :param counts_per_rev: quadrature counts per motor revolution.
    :param initial: the counter value at motor angle 0 (power-up value).
    """

    def __init__(self, counts_per_rev: int, initial: int = 0) -> None:
        self.counts_per_rad = counts_per_rev / (2.0 * math.pi)
        self._base = int(initial)
        self._lost = 0.0  # counts the counter missed (encoder fault), signed

    def counts(self, motor_angle: float) -> int:
        """Pulses counted since angle 0, without the 16-bit wrap."""
        return math.floor(motor_angle * self.counts_per_rad)

    def value(self, motor_angle: float) -> int:
        """The 16-bit counter reading at this motor angle."""
        return (self._base + math.floor(motor_angle * self.counts_per_rad)
                - int(self._lost)) & 0xFFFF

    def preload(self, value: int, motor_angle: float) -> None:
        """Software wrote the counter: it reads ``value`` at this angle."""
        self._base = value - math.floor(motor_angle * self.counts_per_rad) + int(self._lost)

    def miss(self, counts: float) -> None:
        """The counter failed to register ``counts`` pulses (signed)."""
        self._lost += counts
