"""The participant pages' message catalogs: one TOML file per language in ``web/i18n/``.

A catalog is a tree of TOML tables whose leaves are strings; a message is addressed by its dotted
path (``training.episode``) and may hold ``{placeholders}`` in ``str.format`` style. Adding a
language means adding one file, ``web/i18n/<code>.toml``, with the keys of ``en.toml``; whatever
it lacks is shown in English, and a key missing everywhere shows as a visible marker rather than
breaking the page. A message may hold paragraph breaks (a blank line, ``\\n\\n``).
"""

from __future__ import annotations

import math
import string
import tomllib
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

I18N_DIR = Path(__file__).resolve().parents[1] / "web" / "i18n"
DEFAULT_LANGUAGE = "en"
MISSING_MARKER = "⟦{key}⟧"
"""What a page shows for a key that no catalog holds, so the gap is seen, not hidden."""


def flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """The messages of a nested table by dotted key; ValueError names a leaf that is no string."""
    messages: dict[str, str] = {}
    for name, value in table.items():
        key = f"{prefix}{name}"
        if isinstance(value, Mapping):
            messages.update(flatten(value, f"{key}."))
        elif isinstance(value, str):
            messages[key] = value
        else:
            raise ValueError(f"{key}: a message must be a string, not {type(value).__name__}")
    return messages


def placeholders(message: str) -> set[str]:
    """The names of the ``{placeholders}`` in ``message`` (``{n}``, ``{i:d}`` -> ``n``, ``i``)."""
    names = set()
    for _, field, _, _ in string.Formatter().parse(message):
        if field is not None:
            names.add(field.split(".", 1)[0].split("[", 1)[0])
    return names


class _KeepUnknown(dict):
    """Format arguments that leave a placeholder nobody filled in visible, e.g. ``{n}``."""

    def __missing__(self, key: str) -> str:
        return "{" + key + "}"


def format_message(message: str, kwargs: Mapping[str, Any]) -> str:
    """``message`` with its placeholders filled in; never raises (a page must always render)."""
    try:
        return message.format_map(_KeepUnknown(kwargs))
    except (ValueError, IndexError, KeyError, AttributeError, TypeError):
        return message


def _quality(param: str) -> float:
    try:
        q = float(param)
    except ValueError:
        return 0.0
    return q if math.isfinite(q) and 0.0 <= q <= 1.0 else 0.0


def negotiate(
    accept_language: str | None, available: Sequence[str], default: str = DEFAULT_LANGUAGE
) -> str:
    """The language of ``available`` a browser's ``Accept-Language`` header prefers most.

    Exact tags first (``de-DE``), then the primary subtag (``de``); ``q=0`` excludes a tag; ``*``
    takes the first available language. Without a match: ``default`` if available, else the
    first available language.
    """
    by_lower = {code.lower(): code for code in available}
    ranked: list[tuple[float, int, str]] = []
    for position, item in enumerate((accept_language or "").split(",")):
        tag, *params = (part.strip() for part in item.split(";"))
        if not tag:
            continue
        q = 1.0
        for param in params:
            name, _, value = param.partition("=")
            if name.strip().lower() == "q":
                q = _quality(value.strip())
        if q > 0:
            # Sorting by -q keeps the header's order among equal qualities.
            ranked.append((-q, position, tag.lower()))
    for _, _, tag in sorted(ranked):
        if tag == "*" and available:
            return available[0]
        if tag in by_lower:
            return by_lower[tag]
        primary = tag.split("-", 1)[0]
        if primary in by_lower:
            return by_lower[primary]
    if default in available or not available:
        return default
    return available[0]


class Catalog:
    """All message catalogs of one directory, English as the fallback of every other language."""

    def __init__(self, directory: Path | str = I18N_DIR, default: str = DEFAULT_LANGUAGE) -> None:
        self.directory = Path(directory)
        self.default = default
        self.messages: dict[str, dict[str, str]] = {}
        for path in sorted(self.directory.glob("*.toml")):
            with path.open("rb") as f:
                try:
                    self.messages[path.stem] = flatten(tomllib.load(f))
                except (tomllib.TOMLDecodeError, ValueError) as err:
                    raise ValueError(f"{path.name}: {err}") from None
        if default not in self.messages:
            raise ValueError(f"{self.directory} has no catalog {default}.toml for the fallback")

    def languages(self) -> list[str]:
        """The language codes with a catalog, the fallback language first."""
        return [self.default] + sorted(code for code in self.messages if code != self.default)

    def names(self) -> dict[str, str]:
        """Each language's name in itself (``meta.name``), for the language choice."""
        return {code: self.messages[code].get("meta.name", code) for code in self.languages()}

    def has(self, lang: str, key: str) -> bool:
        """True when ``lang``'s own catalog holds ``key`` (without falling back)."""
        return key in self.messages.get(lang, {})

    def t(self, lang: str | None, key: str, **kwargs: Any) -> str:
        """The message ``key`` in ``lang`` (English if ``lang`` lacks it), formatted with kwargs."""
        message = self.messages.get(lang or "", {}).get(key)
        if message is None:
            message = self.messages[self.default].get(key)
        if message is None:
            return MISSING_MARKER.format(key=key)
        return format_message(message, kwargs)

    def bundle(self, lang: str | None, prefix: str = "") -> dict[str, str]:
        """Every message under ``prefix`` in ``lang`` with English filling the gaps, unformatted.

        What a page's script receives to format messages itself.
        """
        merged = {**self.messages[self.default], **self.messages.get(lang or "", {})}
        return {key: value for key, value in merged.items() if key.startswith(prefix)}

    def negotiate(self, accept_language: str | None) -> str:
        """The catalog language a browser's ``Accept-Language`` header prefers most."""
        return negotiate(accept_language, self.languages(), self.default)

    def missing_keys(self) -> dict[str, list[str]]:
        """Per language other than English, the English keys its catalog lacks (sorted)."""
        reference = self.messages[self.default].keys()
        return {
            code: sorted(reference - self.messages[code].keys())
            for code in self.languages()
            if code != self.default
        }

    def unknown_keys(self) -> dict[str, list[str]]:
        """Per language other than English, keys English does not have: typos or stale keys."""
        reference = self.messages[self.default].keys()
        return {
            code: sorted(self.messages[code].keys() - reference)
            for code in self.languages()
            if code != self.default
        }

    def mismatched_placeholders(self) -> dict[str, list[str]]:
        """Per language other than English, keys whose placeholders differ from English's."""
        reference = self.messages[self.default]
        return {
            code: sorted(
                key
                for key, message in self.messages[code].items()
                if key in reference and placeholders(message) != placeholders(reference[key])
            )
            for code in self.languages()
            if code != self.default
        }


@lru_cache(maxsize=1)
def default_catalog() -> Catalog:
    """The catalogs shipped in ``web/i18n``, loaded once."""
    return Catalog()


def languages() -> list[str]:
    """The languages of the shipped catalogs, English first."""
    return default_catalog().languages()


def t(lang: str | None, key: str, **kwargs: Any) -> str:
    """The shipped message ``key`` in ``lang`` (English fallback), formatted with kwargs."""
    return default_catalog().t(lang, key, **kwargs)


def missing_keys() -> dict[str, list[str]]:
    """Per shipped language, the English keys it lacks."""
    return default_catalog().missing_keys()
