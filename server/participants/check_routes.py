"""The pre-session check's page and the route of its socket (``server.participants.check``)."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from fastapi import APIRouter, WebSocket
from fastapi.responses import HTMLResponse

from envs import study_info
from server.db.models import Participant, Study
from server.i18n import default_catalog
from server.participants.check import LIMITS, CheckRecord, participant_check
from server.participants.check_socket import check_endpoint
from server.participants.recruiting import screen_out_page
from server.studies.service import condition_env

if TYPE_CHECKING:
    from server.participants.pages import View

router = APIRouter()


@router.websocket("/ws/check")
async def check_socket(websocket: WebSocket) -> None:
    """The check page's measurements (``server.participants.check_socket``)."""
    await check_endpoint(websocket)


def check_bundle(lang: str) -> dict[str, str]:
    """The messages the check page's script formats itself."""
    return default_catalog().bundle(lang, "check.")


def _number(value: float | None) -> str:
    return "–" if value is None else f"{value:.0f}"


def failure_texts(view: View, record: CheckRecord | None) -> list[str]:
    """One sentence per limit the check failed, with the figure and the limit."""
    if record is None or record.figures is None:
        return []
    figures, limits = record.figures, record.limits
    values = {
        "rtt": (figures.rtt_p50_ms, limits.max_rtt_ms),
        "jitter": (figures.jitter_ms, limits.max_jitter_ms),
        "refresh": (figures.refresh_hz, limits.min_refresh_hz),
        "frames": (figures.late_percent, limits.max_late_frames_percent),
    }
    return [
        view.t(
            f"check.failed_{name}", value=_number(values[name][0]), limit=_number(values[name][1])
        )
        for name in LIMITS
        if name in record.failed
    ]


def check_page(
    view: View, study: Study, participant: Participant, token: str, common: dict[str, Any]
) -> HTMLResponse:
    """The check page: the measurement, or after a failed check the screen-out with why."""
    record = participant_check(participant)
    if participant.screened_out is not None or (record is not None and record.state == "failed"):
        return view.render(
            "check_failed.html",
            **screen_out_page(study, participant, common),
            reasons=failure_texts(view, record),
        )
    first = min(study.conditions, key=lambda c: c.position)
    info = study_info(condition_env(first))
    messages = json.dumps(check_bundle(view.lang), ensure_ascii=False).replace("</", "<\\/")
    return view.render(
        "check.html",
        token=token,
        env_title=info.title.get(view.lang, info.title["en"]),
        messages=messages,
        **common,
    )
