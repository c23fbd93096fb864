"""A live view of a session another server process holds: relayed from that process.

The dashboard's process opens the live view WebSocket of the holding process on its internal
address (``live_process.address``) with a signed short-lived token
(``server.admin.internal_token``) and forwards every message to the researcher's browser as it
comes. The holding process serves it like any live view of its own, from its own session, and
never relays further. The view follows the participant: when their session moves (a reload
that reaches another process, a killed process's participant resuming elsewhere), it switches
between watching here and relaying from there.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI

from server.admin.internal_token import HEADER, sign
from server.admin.live_view import INTERACTION_POLL, LiveView
from server.live.presence import Presence, ProcessInfo

log = logging.getLogger(__name__)

RETRY = 1.0
"""Seconds before a relay that failed to connect is tried again (while the holder looks live)."""
NO_SECRET = (
    "the participant trains on server process {name}; set the same COACHABLE_INTERNAL_SECRET "
    "on every process to watch them from here"
)


def live_view_url(process: ProcessInfo, participant_id: int) -> str:
    """The holding process's live view WebSocket of one participant, on its internal address."""
    base = process.address.rstrip("/")
    if base.startswith("https://"):
        base = "wss://" + base.removeprefix("https://")
    elif base.startswith("http://"):
        base = "ws://" + base.removeprefix("http://")
    return f"{base}/ws/admin/live/{participant_id}"


async def relay(
    view: LiveView,
    process: ProcessInfo,
    secret: str,
    now: float,
    reader: asyncio.Task[str],
    until: Callable[[], bool],
) -> bool:
    """Forward ``process``'s live view of the participant to the researcher until ``until()``
    or the researcher goes; False if the connection failed or the holder closed it."""
    token = sign(secret, process.id, view.participant_id, now)
    try:
        async with connect(
            live_view_url(process, view.participant_id),
            additional_headers={HEADER: token},
            max_size=None,
            compression=None,
            open_timeout=5,
        ) as upstream:
            while not reader.done() and not until():
                try:
                    data = await asyncio.wait_for(upstream.recv(), INTERACTION_POLL)
                except TimeoutError:
                    continue
                await view.send(data)
            return True
    except (OSError, TimeoutError, ConnectionClosed, InvalidHandshake, InvalidURI) as err:
        log.info("live view of participant #%d from %s: %s", view.participant_id, process.name, err)
        return False


async def watch(
    view: LiveView, presence: Presence | None, secret: str | None, reader: asyncio.Task[str]
) -> None:
    """Show the participant's session wherever it runs, until the researcher goes away."""
    participant_id = view.participant_id

    def elsewhere() -> ProcessInfo | None:
        if presence is None or participant_id in view.hub.sessions:
            return None
        remote = presence.holder(participant_id)
        return None if remote is None else remote.process

    relayed = False
    while not reader.done():
        holder = elsewhere()
        if holder is None:
            if relayed:
                await view.send('{"type": "relayed", "process": null}')
                relayed = False
            await view.run(reader, until=lambda: elsewhere() is not None)
            continue
        view.leave()
        relayed = True
        moved = lambda holder=holder: elsewhere() != holder  # noqa: E731
        if secret is None:
            message = {"type": "error", "message": NO_SECRET.format(name=holder.name)}
            await view.send(json.dumps(message))
            while not reader.done() and not moved():
                await asyncio.wait({reader}, timeout=INTERACTION_POLL)
            continue
        await view.send(json.dumps({"type": "relayed", "process": holder.public()}))
        if not await relay(view, holder, secret, view.hub.clock.now(), reader, moved):
            # Gone (killed?) or refusing: try again while its heartbeat says it holds them.
            await view.send('{"type": "idle"}')
            await asyncio.wait({reader}, timeout=RETRY)
