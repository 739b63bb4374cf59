"""The runtime of a run: the Zenoh layout, real-time pacing, the lockstep
clock, the process scaffold, the supervisor and the ``v15 run`` / ``v15
process`` / ``v15 export`` commands (docs/runtime.md)."""
