"""Counts in the commands' output: "1 run", "2 runs", "1 study"."""

from __future__ import annotations


def singular(plural: str) -> str:
    """The singular of an English plural as the commands use them (runs, studies, answers)."""
    if plural.endswith("ies"):
        return plural[:-3] + "y"
    if plural.endswith("s"):
        return plural[:-1]
    return plural


def counted(n: int, plural: str) -> str:
    """``1 run``, ``0 runs``, ``2 runs`` for ``plural`` "runs"."""
    return f"{n} {singular(plural) if n == 1 else plural}"
