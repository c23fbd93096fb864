"""What a dashboard account's name and password must be: rules with messages that name the fault.

Names are normalised (NFKC, surrounding spaces removed) and compared ignoring case, so that
``alice`` and ``ALICE`` are one researcher; they may hold ASCII letters, digits and ``. _ - @``
only, which leaves no room for look-alikes, spaces or invisible characters. A new password
needs ``MIN_PASSWORD`` characters and must not be a common password (``common_passwords.txt``,
also with digits or symbols around it or with letters written as digits), one character
repeated, a short pattern repeated, a run along the alphabet, the digits or a keyboard row, or
contain the account's name.
"""

from __future__ import annotations

import re
import unicodedata
from functools import cache
from pathlib import Path

MIN_PASSWORD = 10
"""Characters a dashboard password needs at least."""
MAX_USERNAME = 64
"""Characters an account name may have at most (the column's width)."""
COMMON_PASSWORDS = Path(__file__).with_name("common_passwords.txt")

_NAME = re.compile(r"[A-Za-z0-9._@-]+")
_AFFIXES = re.compile(r"^[\d\W_]+|[\d\W_]+$")
_DIGITS_FOR_LETTERS = (
    str.maketrans("@4310$5!7", "aaeiossit"),
    str.maketrans("@4310$5!7", "aaelossit"),
)
_RUNS = (
    "abcdefghijklmnopqrstuvwxyz",
    "01234567890",
    "1234567890-=qwertyuiop[]asdfghjkl;'zxcvbnm,./",
    "1234567890qwertyuiopasdfghjklzxcvbnm",
    "1234567890qwertzuiopasdfghjklyxcvbnm",
    "1234567890azertyuiopqsdfghjklmwxcvbn",
    "qazwsxedcrfvtgbyhnujmikolp",
    "1qaz2wsx3edc4rfv5tgb6yhn7ujm8ik9ol0p",
)
"""Sequences a password may not be a stretch of, forwards or backwards, wrapping round."""


@cache
def common_passwords() -> frozenset[str]:
    """The bundled list of common passwords, in lower case."""
    lines = COMMON_PASSWORDS.read_text(encoding="utf-8").splitlines()
    return frozenset(line.strip() for line in lines if line.strip() and not line.startswith("#"))


def username_key(name: str) -> str:
    """What two names are compared by: NFKC, without surrounding spaces, in lower case."""
    return unicodedata.normalize("NFKC", name).strip().lower()


def normal_username(name: str) -> str:
    """``name`` as a new account is called (NFKC, stripped); ValueError naming what is wrong."""
    name = unicodedata.normalize("NFKC", name).strip()
    if not name:
        raise ValueError("username: must not be empty")
    if len(name) > MAX_USERNAME:
        raise ValueError(f"username: may have at most {MAX_USERNAME} characters")
    if not _NAME.fullmatch(name):
        bad = next(c for c in name if not _NAME.fullmatch(c))
        raise ValueError(
            "username: may contain only the letters A-Z and a-z, digits and . _ - @; "
            f"{name!r} contains {describe(bad)}"
        )
    return name


def describe(char: str) -> str:
    """A character as a message names it: ``U+200B ZERO WIDTH SPACE``."""
    return f"U+{ord(char):04X} {unicodedata.name(char, 'an unnamed character')}"


def password_problem(password: str, username: str = "") -> str | None:
    """Why ``password`` is too weak for the account ``username``, or None if it is not."""
    if len(password) < MIN_PASSWORD:
        return f"needs at least {MIN_PASSWORD} characters"
    lowered = password.lower()
    if len(set(lowered)) == 1:
        return "is one character repeated"
    if is_repeated_pattern(lowered):
        return "is a short pattern repeated"
    if is_run(lowered):
        return "is a run along the alphabet, the digits or a keyboard row"
    if is_common(lowered):
        return "is one of the most common passwords (or one with digits or symbols added)"
    key = username_key(username)
    if len(key) >= 3 and key in lowered:
        return "must not contain the account's name"
    return None


def check_new_password(password: str, username: str = "") -> None:
    """ValueError ``password: ...`` if ``password`` may not become ``username``'s password."""
    problem = password_problem(password, username)
    if problem is not None:
        raise ValueError(f"password: {problem}")


def is_repeated_pattern(text: str) -> bool:
    """True for a pattern of up to four characters over and over (``abababab``, ``123123``)."""
    return any(
        (text[:unit] * (len(text) // unit + 1))[: len(text)] == text
        for unit in range(1, min(4, len(text) // 2) + 1)
    )


def is_run(text: str) -> bool:
    """True for a stretch of one of ``_RUNS``, forwards or backwards, or any constant step."""
    steps = {ord(b) - ord(a) for a, b in zip(text, text[1:], strict=False)}
    if len(steps) == 1:
        return True
    for run in _RUNS:
        for sequence in (run, run[::-1]):
            if text in sequence * (len(text) // len(sequence) + 2):
                return True
    return False


def is_common(text: str) -> bool:
    """True if ``text`` (lower case) is a common password, also with digits or symbols around it
    or with letters written as digits (``p@ssw0rd``)."""
    listed = common_passwords()
    candidates = set()
    for candidate in (text, _AFFIXES.sub("", text)):
        candidates.add(candidate)
        for table in _DIGITS_FOR_LETTERS:
            written = candidate.translate(table)
            candidates |= {written, _AFFIXES.sub("", written)}
    return any(len(c) >= 3 and c in listed for c in candidates)
