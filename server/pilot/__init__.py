"""Pilots: a study taken end to end by simulated participants before real ones see it."""
