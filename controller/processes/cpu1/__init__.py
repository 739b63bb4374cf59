"""CPU_1: the path planner task and its planners (hold, sinewave, file, hand
controller), the switch path planner task, the user task and the upload task."""
