"""The preference queries of a recorded episode, for its replay: those asked after it and those
answered while it ran, at their latency-corrected times."""

from __future__ import annotations

from typing import Any

from sqlalchemy import or_, select
from sqlalchemy.orm import Session

from server.db.models import PreferenceQuery


def episode_queries(session: Session, episode_id: int, t0: float) -> list[dict[str, Any]]:
    """The queries asked after episode ``episode_id`` or answered during it; times in seconds
    from ``t0`` (the episode's first frame)."""
    rows = session.scalars(
        select(PreferenceQuery)
        .where(
            or_(
                PreferenceQuery.episode_id == episode_id,
                PreferenceQuery.answer_episode_id == episode_id,
            )
        )
        .order_by(PreferenceQuery.query)
    )
    return [
        {
            "query": q.query,
            "asked_after": q.episode_id == episode_id,
            "answered_here": q.answer_episode_id == episode_id,
            "left": {"episode": q.left_episode, "first": q.left_first, "last": q.left_last},
            "right": {"episode": q.right_episode, "first": q.right_first, "last": q.right_last},
            "answer": q.answer,
            "t": None if q.t_server is None else q.t_server - t0,
            "response_s": q.response_s,
        }
        for q in rows
    ]
