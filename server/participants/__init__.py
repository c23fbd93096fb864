"""Participants: their anonymous codes, condition orders, progress through the study, answers."""
