"""The start-up timeline of one process of a run (docs/runtime.md, Start-up).

The supervisor passes the monotonic time at which it spawned the process
(CLOCK_MONOTONIC is system-wide on one host); the process marks its phases
(``imported``, ``session``, ``built``, ``ready``) and, when it declares its
liveliness token, logs the timeline at INFO in the run's log - never in the
recording, which stays byte-identical whatever the start-up took. Each mark
also keeps the CPU time the process has used by then (its threads included):
on a loaded machine the seconds since the spawn say more about the others than
about the process, its CPU time does not.
"""

from __future__ import annotations

import time

__all__ = ["cpu_marks", "mark", "marks", "set_spawned", "timeline"]

_spawned: float | None = None
_marks: list[tuple[str, float, float]] = []


def set_spawned(t_monotonic: float | None) -> None:
    """The supervisor's monotonic time of the spawn (None: started by hand)."""
    global _spawned
    _spawned = t_monotonic


def mark(phase: str) -> None:
    """The end of the phase ``phase``, now."""
    _marks.append((phase, time.monotonic(), time.process_time()))


def marks() -> dict[str, float]:
    """Seconds since the spawn (or since the first mark) at each phase's end."""
    if not _marks:
        return {}
    t0 = _spawned if _spawned is not None else _marks[0][1]
    return {phase: round(t - t0, 4) for phase, t, _ in _marks}


def cpu_marks() -> dict[str, float]:
    """CPU seconds of this process (user and system, all its threads) at each
    phase's end."""
    return {phase: round(cpu, 4) for phase, _, cpu in _marks}


def timeline() -> str:
    """``interpreter 0.410 s, imported 0.930 s, ...; CPU 0.120, 0.450, ... s``
    (seconds since the spawn at each phase's end; the CPU time by then)."""
    if not _marks:
        return ""
    return (", ".join(f"{phase} {t:.3f} s" for phase, t in marks().items())
            + "; CPU " + ", ".join(f"{c:.3f}" for c in cpu_marks().values()) + " s")
