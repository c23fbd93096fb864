"""Evaluations of the learned models: queued at each training run's end, played off-line later."""
