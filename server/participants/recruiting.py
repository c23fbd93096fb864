"""Recruiting platforms: the study link's parameters, the redirects back, and screening out.

Prolific opens a study link with ``PROLIFIC_PID``, ``STUDY_ID`` and ``SESSION_ID``; MTurk with
``workerId``, ``assignmentId`` and ``hitId``. They are kept with the participant (with any
parameter the study's ``url_parameters`` names) and exported; the completion and screen-out
redirects take any of them as ``{NAME}``. A participant who refuses consent, fails an attention
check the study screens out on, or whose connection is unfit is *screened out*: their page
from then on is the screen-out page, with the study's screen-out code or redirect.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any
from urllib.parse import quote, urlencode

from server.db.models import Participant, Study, utcnow

PLATFORM_PARAMETERS = (
    "PROLIFIC_PID",
    "STUDY_ID",
    "SESSION_ID",
    "workerId",
    "assignmentId",
    "hitId",
)
"""The parameters Prolific and MTurk add to a study link, always kept."""
PARAMETER_LENGTH = 200
"""Characters kept of a parameter's value."""
SCREEN_OUT_REASONS = ("consent_refused", "attention_check", "connection")
"""Why a participant may be screened out."""
PLACEHOLDER = re.compile(r"\{([A-Za-z][A-Za-z0-9_]{0,39})\}")


def kept_parameters(study: Study) -> tuple[str, ...]:
    """The names of the link parameters the study keeps with a participant."""
    return PLATFORM_PARAMETERS + tuple(p for p in study.url_parameters or [] if p)


def link_parameters(study: Study, query: Mapping[str, str]) -> dict[str, str]:
    """The kept parameters a study link (or the join form after it) carries, values cut to
    ``PARAMETER_LENGTH`` and cleared of NUL characters, which no database stores."""
    kept = {}
    for name in kept_parameters(study):
        value = query.get(name)
        if value:
            kept[name] = value.replace("\x00", "")[:PARAMETER_LENGTH]
    return kept


def link_query(parameters: Mapping[str, str]) -> str:
    """``?A=1&B=2`` for a form action that carries the parameters on; empty for none."""
    return "?" + urlencode(dict(parameters)) if parameters else ""


def external_id(pid: str | None, parameters: Mapping[str, str]) -> str | None:
    """The participant's recruiting-platform id: ``pid``, else Prolific's, else MTurk's."""
    return pid or parameters.get("PROLIFIC_PID") or parameters.get("workerId") or None


def fill_placeholders(url: str, participant: Participant, study: Study) -> str:
    """``url`` with ``{code}``, ``{pid}`` and every kept ``{NAME}`` filled in, URL-encoded; a
    kept parameter the link did not carry becomes empty, any other braces stay as written."""
    values: dict[str, str] = {"code": participant.code, "pid": participant.external_id or ""}
    stored = participant.platform or {}
    for name in kept_parameters(study):
        values[name] = str(stored.get(name, ""))

    def value(match: re.Match[str]) -> str:
        name = match.group(1)
        return quote(values[name], safe="") if name in values else match.group(0)

    return PLACEHOLDER.sub(value, url)


def screens_out(study: Study) -> bool:
    """True when the study defines where a screened-out participant goes (a code or a URL)."""
    return bool(study.screen_out_code or study.screen_out_url)


def screen_out(participant: Participant, reason: str) -> None:
    """Screen the participant out for ``reason`` (the first reason stays)."""
    if reason not in SCREEN_OUT_REASONS:
        raise ValueError(f"reason: one of {', '.join(SCREEN_OUT_REASONS)}, got {reason!r}")
    if participant.screened_out is None:
        participant.screened_out = reason
        participant.screened_out_at = utcnow()


def screen_out_target(study: Study, participant: Participant) -> str | None:
    """Where the screen-out page sends the participant; None: nowhere."""
    if not study.screen_out_url:
        return None
    return fill_placeholders(study.screen_out_url, participant, study)


def screen_out_page(
    study: Study, participant: Participant, common: dict[str, Any]
) -> dict[str, Any]:
    """What the screen-out page shows: the code and the redirect, in the ``common`` context of
    every page but without the count of steps (the participant has left the study's steps)."""
    return {
        **common,
        "progress": None,
        "screen_out_code": study.screen_out_code,
        "redirect": screen_out_target(study, participant),
        "reason": participant.screened_out,
    }
