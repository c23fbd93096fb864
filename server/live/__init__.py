"""Live training sessions: the protocol, clocks, the deadline scheduler, workers and storage."""
