"""The station that runs the hardware and the software together: the runners, the supervisor, recordings."""
