"""The watchdog of a Reis I/O card: a count-down clocked on board; the software
reloads it by writing the reset address, the value setting the time allowed.

The count-down clock is chosen so that 0xff allows ``full_scale_ms`` (about
20 ms): a value v allows v * full_scale_ms / 255 ms, rounded up to a whole
plant step (at least one step: a count of 0 is reached at the next clock
edge, which the emulator places at the next plant step). At power-up the
count-down stands at zero (expired) until the first reload.

>>> wd = Watchdog(full_scale_ms=20.0, step_ms=1)
>>> wd.expired
True
>>> wd.reload(0xFF, now_ms=100); wd.expires_at
120
>>> wd.reload(0x40, now_ms=100); wd.expires_at   # 64 * 20/255 = 5.02 ms -> 6 ms
106
"""

from __future__ import annotations

import math

__all__ = ["Watchdog"]


class Watchdog:
    """Count-down state of one card's watchdog."""

    def __init__(self, full_scale_ms: float = 20.0, step_ms: int = 1) -> None:
        self.full_scale_ms = float(full_scale_ms)
        self.step_ms = int(step_ms)
        self.expired = True
        self.expires_at: int | None = None

    def allowed_ms(self, value: int) -> int:
        """Time allowed by a reload value, in whole plant steps (ms)."""
        ms = (value & 0xFF) * self.full_scale_ms / 255.0
        steps = max(1, math.ceil(ms / self.step_ms - 1e-9))
        return steps * self.step_ms

    def reload(self, value: int, now_ms: int) -> None:
        self.expired = False
        self.expires_at = now_ms + self.allowed_ms(value)

    def due(self, now_ms: int) -> bool:
        """True once, when the count-down reaches zero at or before ``now_ms``."""
        if not self.expired and self.expires_at is not None and self.expires_at <= now_ms:
            self.expired = True
            return True
        return False

    def next_event(self) -> int | None:
        return None if self.expired else self.expires_at
