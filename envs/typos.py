"""Messages about a misspelt name: the closest valid one; the unknown key of a settings table."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(word: object, valid: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the valid name closest to ``word``, or "" for none close."""
    close = difflib.get_close_matches(str(word), list(valid), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_settings(settings: Iterable[str], valid: list[str], what: str) -> None:
    """ValueError for the first of ``settings`` not in ``valid``: ``unknown {what} setting``,
    the closest valid name and all of them."""
    for key in settings:
        if key not in valid:
            raise ValueError(
                f"unknown {what} setting {key!r}{did_you_mean(key, valid)}; valid settings: "
                + ", ".join(valid)
            )
