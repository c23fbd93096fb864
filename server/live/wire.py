"""The live protocol's shared types: times, ids, sequence numbers and the message base."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat

MAX_SAFE_INTEGER = 2**53 - 1
"""The largest integer a page's JavaScript holds exactly (``Number.MAX_SAFE_INTEGER``)."""
BROWSER_TIME_MAX = 1e14
"""Milliseconds since the epoch no browser clock reaches (the year 5138): larger times are
refused, so clock arithmetic on them cannot overflow."""

BrowserTime = Annotated[FiniteFloat, Field(ge=0, le=BROWSER_TIME_MAX)]
"""Milliseconds since the Unix epoch on the browser's clock."""
PRINTABLE = r"^[!-~]+$"
"""Printable ASCII without spaces: what tokens and event ids are made of (never a NUL, which
PostgreSQL refuses in text)."""
EventId = Annotated[str, Field(min_length=1, max_length=64, pattern=PRINTABLE)]
"""The browser's id of an interaction event, unique within a run."""
Seq = Annotated[int, Field(ge=0, le=MAX_SAFE_INTEGER)]


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
