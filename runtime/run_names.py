"""The names a run's configuration chooses among - its time modes, CPU_1's
path planners - in a module that imports nothing: ``v15 --help`` offers them
without loading what a run needs (docs/runtime.md, Start-up).
:class:`runtime.run_config.RunConfig` checks its fields against them."""

from __future__ import annotations

__all__ = ["MODES", "PLANNERS"]

MODES = ("realtime", "lockstep")
PLANNERS = ("hold", "sinewave", "file", "hand")
