"""The start-up timeline of one process of a run (docs/runtime.md, Start-up).

The supervisor passes the monotonic time at which it spawned the process
(CLOCK_MONOTONIC is system-wide on one host); the process marks its phases
(``imported``, ``session``, ``built``, ``ready``) and, when it declares its
liveliness token, logs the timeline at INFO in the run's log - never in the
recording, which stays byte-identical whatever the start-up took.
"""

from __future__ import annotations

import time

__all__ = ["mark", "marks", "set_spawned", "timeline"]

_spawned: float | None = None
_marks: list[tuple[str, float]] = []


def set_spawned(t_monotonic: float | None) -> None:
    """The supervisor's monotonic time of the spawn (None: started by hand)."""
    global _spawned
    _spawned = t_monotonic


def mark(phase: str) -> None:
    """The end of the phase ``phase``, now."""
    _marks.append((phase, time.monotonic()))


def marks() -> dict[str, float]:
    """Seconds since the spawn (or since the first mark) at each phase's end."""
    if not _marks:
        return {}
    t0 = _spawned if _spawned is not None else _marks[0][1]
    return {phase: round(t - t0, 4) for phase, t in _marks}


def timeline() -> str:
    """``imported 0.41 s, session 0.45 s, ...`` (seconds since the spawn)."""
    return ", ".join(f"{phase} {t:.3f} s" for phase, t in marks().items())
