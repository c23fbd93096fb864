"""Studies and their conditions: what is trained, how, and in which order."""
