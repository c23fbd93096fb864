"""The live monitor's figures: every live session of every server process where it is.

The monitor reads the live sessions of this process (``LiveHub.sessions``) on the event loop,
those of the other live processes from their last heartbeat (``server.live.presence``), and
adds from the database what the sessions do not keep: the participant's page and study, the
interactions committed in the current episode, and its attention figures (seconds hidden, idle
and paused, events: ``server.participants.attention``).
"""

from __future__ import annotations

import asyncio
from collections import Counter
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.db.models import Episode, Interaction, Participant, Study
from server.live.hub import LiveHub
from server.live.presence import Presence, sessions_elsewhere
from server.live.scheduler import lateness_summary
from server.live.session import LiveSession
from server.live.status import EpisodeState
from server.participants.service import current_page, participant_pages

RATE_WINDOW = 5.0
"""Seconds over which the monitor's step rate is measured."""


def step_rate(steps: list[tuple[float, float]], now: float, window: float = RATE_WINDOW) -> float:
    """Steps per second over the last ``window`` seconds, from (due, sent) times of the steps.

    The steps sent in the window, counted from the deadline of the first of them up to
    ``now``: a session that stalls shows its rate falling instead of keeping the last one, and
    a late first step (the episode's start) does not make the rate look faster than the pace.
    """
    recent = sorted((due, sent) for due, sent in steps if now - window <= sent <= now)
    if len(recent) < 2 or now <= recent[0][0]:
        return 0.0
    return (len(recent) - 1) / (now - recent[0][0])


def step_times(ep: EpisodeState) -> list[tuple[float, float]]:
    """When each step of the episode was due and when its first frame went out."""
    return [
        (due, first.t_sent)
        for step, due in ep.due.items()
        if (first := ep.screen.first_frame(step)) is not None
    ]


def episode_lateness(ep: EpisodeState) -> dict[str, float | None]:
    """p50, p99 and max lateness (ms) of the episode's steps so far: sent minus due."""
    late = [sent - due for due, sent in step_times(ep)]
    if not late:
        return {"p50": None, "p99": None, "max": None}
    return lateness_summary(late)


def ms(seconds: float | None) -> float | None:
    """Seconds as milliseconds, None kept."""
    return None if seconds is None else seconds * 1000.0


def connection_health(session: LiveSession, loop_time: float) -> dict[str, Any]:
    """The page's connection: state (``hidden`` while a study that pauses for a hidden page
    waits for it), grace left, round trips and the browser clock's offset."""
    conn = session.connection
    health: dict[str, Any] = {
        "state": "connected",
        "grace_left": None,
        "rtt_min_ms": None,
        "rtt_recent_ms": None,
        "offset_ms": None,
        "drift_ppm": None,
    }
    if not session.connected:
        health["state"] = "reconnecting"
        health["grace_left"] = session.grace_left(loop_time)
        return health
    sync = conn.sync
    if not sync.synced:
        health["state"] = "syncing"
        return health
    if session.hidden.hidden:
        health["state"] = "hidden"
    health.update(
        rtt_min_ms=ms(sync.rtt_min),
        rtt_recent_ms=ms(sync.recent_rtt),
        offset_ms=ms(sync.offset()),
        drift_ppm=sync.drift_ppm,
    )
    return health


def session_figures(session: LiveSession, now: float, loop_time: float) -> dict[str, Any]:
    """What the monitor shows of one live session, from the session itself."""
    state = session.state
    c, plan, ep = state.condition, state.plan, state.episode
    frames = {"sent": 0, "shown": 0, "dropped": 0}
    row: dict[str, Any] = {
        "participant_id": session.participant.id,
        "code": session.participant.code,
        "condition": c.name,
        "env": c.env.name,
        "kinds": list(c.kinds),
        "step_wait_ms": round(c.step_wait * 1000),
        "phase": plan.kind if plan else None,
        "run": plan.number if plan else None,
        "runs": c.runs,
        "episodes": plan.episodes if plan else c.episodes,
        "episode": None,
        "episode_id": None,
        "step": None,
        "running": False,
        "seq": state.seq,
        "step_rate": 0.0,
        "lateness_p99_ms": None,
        "frames": frames,
        "connection": connection_health(session, loop_time),
        "viewers": len(session.viewers),
    }
    if ep is not None:
        screen = ep.screen
        frames.update(sent=screen.sent, shown=screen.shown, dropped=screen.dropped)
        row.update(
            episode=ep.number,
            episode_id=ep.episode_id,
            step=ep.step,
            running=ep.running,
            step_rate=step_rate(step_times(ep), now),
            lateness_p99_ms=episode_lateness(ep)["p99"],
        )
    return row


# -- what the database adds ----------------------------------------------------------------------


def interaction_counts(session: Session, episode_ids: list[int]) -> dict[int, Counter[str]]:
    """Committed interactions per episode: accepted ones by kind (and good / bad), refused."""
    counts: dict[int, Counter[str]] = {}
    if not episode_ids:
        return counts
    query = (
        select(
            Interaction.episode_id,
            Interaction.kind,
            Interaction.value,
            Interaction.accepted,
            func.count(),
        )
        .where(Interaction.episode_id.in_(episode_ids))
        .group_by(Interaction.episode_id, Interaction.kind, Interaction.value, Interaction.accepted)
    )
    for episode_id, kind, value, accepted, n in session.execute(query):
        c = counts.setdefault(episode_id, Counter())
        if not accepted:
            c["refused"] += n
            continue
        c[kind] += n
        if kind == "feedback":
            c["good" if (value or 0) > 0 else "bad"] += n
    return counts


def episode_attention(session: Session, episode_ids: list[int]) -> dict[int, dict[str, Any]]:
    """Each episode's attention figures so far: seconds hidden, idle and paused, events."""
    if not episode_ids:
        return {}
    query = select(
        Episode.id, Episode.hidden_s, Episode.idle_s, Episode.paused_s, Episode.attention_events
    ).where(Episode.id.in_(episode_ids))
    return {
        episode_id: {"hidden_s": hidden, "idle_s": idle, "paused_s": paused, "events": events}
        for episode_id, hidden, idle, paused, events in session.execute(query)
    }


def watched_participants(
    session: Session, participant_ids: list[int], episode_ids: list[int]
) -> tuple[dict[int, dict[str, Any]], dict[int, Counter[str]], dict[int, dict[str, Any]]]:
    """The participants' study, page and frame totals; the episodes' interaction counts and
    attention figures."""
    people: dict[int, dict[str, Any]] = {}
    if participant_ids:
        rows = session.execute(
            select(Participant, Study.slug, Study.name)
            .join(Study, Study.id == Participant.study_id)
            .where(Participant.id.in_(participant_ids))
        )
        for participant, slug, name in rows:
            people[participant.id] = {
                "study": slug,
                "study_name": name,
                "pilot": participant.pilot,
                "page": {
                    "index": participant.progress,
                    "kind": current_page(participant).kind,
                    "pages": len(participant_pages(participant)),
                },
                "frames_before": {
                    "sent": participant.frames_sent,
                    "shown": participant.frames_shown,
                    "dropped": participant.frames_dropped,
                },
            }
    return people, interaction_counts(session, episode_ids), episode_attention(session, episode_ids)


def local_figures(hub: LiveHub) -> dict[int, dict[str, Any]]:
    """The figures of this process's live sessions, by participant (what its heartbeat
    publishes for the other processes' monitors)."""
    now, loop_time = hub.clock.now(), asyncio.get_running_loop().time()
    return {pid: session_figures(s, now, loop_time) for pid, s in list(hub.sessions.items())}


def monitored(
    session: Session,
    local: list[dict[str, Any]],
    me: str | None,
    fresh_since: float,
    now: float,
) -> tuple[
    list[dict[str, Any]],
    dict[int, dict[str, Any]],
    dict[int, Counter[str]],
    dict[int, dict[str, Any]],
]:
    """The other live processes' sessions as monitor rows (none a local row has; none at all
    without ``me``, a process that publishes no heartbeat), then what the database adds to
    every row (``watched_participants``)."""
    here = {row["participant_id"] for row in local}
    remote = []
    others = [] if me is None else sessions_elsewhere(session, me, fresh_since)
    for other in others:
        if other.participant_id in here or not other.figures:
            # Moved here, or two old processes (the newest figures first); or a process that
            # was alone at its last heartbeat and published only whom it holds.
            continue
        here.add(other.participant_id)
        row = {**other.figures, "process": other.process.public()}
        row["age_s"] = max(0.0, now - other.updated)
        remote.append(row)
    rows = local + remote
    people, counts, attention = watched_participants(
        session,
        [r["participant_id"] for r in rows],
        [r["episode_id"] for r in rows if r["episode_id"] is not None],
    )
    return remote, people, counts, attention


async def live_rows(
    hub: LiveHub | None, db: Any, presence: Presence | None = None
) -> list[dict[str, Any]]:
    """One row per live session of every live server process: the monitor's table.

    Each row names the process that holds the session (``process``, None without a presence);
    another process's figures are ``age_s`` seconds old (its last heartbeat).
    """
    if hub is None:
        return []
    rows = list(local_figures(hub).values())
    me = None if presence is None else presence.me
    for row in rows:
        row["process"] = None if me is None else me.public()
        row["age_s"] = 0.0
    now = hub.clock.now()
    fresh_since = now - (presence.stale_after if presence else 0.0)
    remote, people, counts, attention = await db.run(
        monitored, rows, None if me is None else me.id, fresh_since, now
    )
    rows += remote
    for row in rows:
        person = people.get(row["participant_id"], {})
        before = person.pop("frames_before", {"sent": 0, "shown": 0, "dropped": 0})
        row.update({"study": None, "study_name": None, "page": None}, **person)
        # Episodes add their frames to the participant's totals when they end.
        row["frames_total"] = {k: before[k] + row["frames"][k] for k in before}
        c = counts.get(row["episode_id"], Counter())
        row["interactions"] = {k: c[k] for k in ("feedback", "good", "bad", "advice", "veto")}
        row["refused"] = c["refused"]
        nothing = {"hidden_s": 0.0, "idle_s": 0.0, "paused_s": 0.0, "events": 0}
        row["attention"] = attention.get(row["episode_id"], nothing)
        pid = row["participant_id"]
        row["links"] = {
            "live": f"/admin/live/{pid}",
            "participant": f"/admin/participants/{pid}",
            "replay": None if row["episode_id"] is None else f"/admin/replay/{row['episode_id']}",
        }
    rows.sort(key=lambda r: (r["study"] or "", r["code"]))
    return rows


def app_hub(app: Any) -> LiveHub | None:
    """The app's live hub (None when the app runs without its lifespan, as in some tests)."""
    return getattr(app.state, "hub", None)


def app_presence(app: Any) -> Presence | None:
    """The app's heartbeat (None when the app runs without its lifespan)."""
    return getattr(app.state, "presence", None)
