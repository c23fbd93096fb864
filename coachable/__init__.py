"""Coachable."""
