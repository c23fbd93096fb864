"""The check page's side of ``/ws/check`` in Python: what the tests and the pilots drive.

It does what ``web/static/check.js`` does, with a network and a clock it is told about: it
answers every ping ``delay_s`` late (a slow connection) on a clock ``clock_ahead_ms`` ahead of
the server's, pings the server once, reports every frame painted as it arrives, and, having no
display, reports the ``refresh_hz`` it is given.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosedError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass
class CheckVisit:
    """What a simulated check page saw: the welcome, the frames, the server's answers."""

    welcome: dict[str, Any] | None = None
    frames: list[int] = field(default_factory=list)
    pongs: int = 0
    rtt_ms: float | None = None
    """The round trip of the page's own ping, as it reports it."""
    offset_ms: float | None = None
    """The page's clock minus the server's by that ping's midpoint."""
    result: dict[str, Any] | None = None
    """The ``result`` message, or the ``error`` that ended the socket."""


def check_url(live_url: str) -> str:
    """The check socket's address next to the live socket's (``.../ws/live``)."""
    return live_url.removesuffix("/ws/live") + "/ws/check"


async def take_check(
    url: str,
    token: str,
    delay_s: float = 0.0,
    clock_ahead_ms: float = 0.0,
    refresh_hz: float = 60.0,
) -> CheckVisit:
    """Go through the check at ``url`` (``ws://host:port/ws/check``) as the page of ``token``."""
    visit = CheckVisit()
    answering: set[asyncio.Task[None]] = set()

    def page_clock() -> float:
        return time.time() * 1000.0 + clock_ahead_ms

    async with connect(url) as ws:

        async def send(message: dict[str, Any]) -> None:
            await ws.send(json.dumps(message))

        async def answer(ping_id: int) -> None:
            await asyncio.sleep(delay_s)
            await send({"type": "pong", "id": ping_id, "t": page_clock()})

        async def on_message(message: str | bytes) -> None:
            if isinstance(message, bytes):
                (n,) = struct.unpack(">I", message[:4])
                header = json.loads(message[4 : 4 + n])
                if message[4 + n : 4 + n + 8] != PNG_SIGNATURE:
                    raise ValueError(f"frame {header['seq']} holds no PNG")
                visit.frames.append(header["seq"])
                await send({"type": "shown", "seq": header["seq"], "t": page_clock()})
                return
            data = json.loads(message)
            if data["type"] == "welcome":
                visit.welcome = data
                await send({"type": "ping", "id": 0, "t": page_clock()})
            elif data["type"] == "ping":
                task = asyncio.create_task(answer(data["id"]))
                answering.add(task)
                task.add_done_callback(answering.discard)
            elif data["type"] == "pong":
                back = page_clock()
                visit.pongs += 1
                visit.rtt_ms = back - data["echo"]
                visit.offset_ms = (data["echo"] + back) / 2 - data["t"]
            elif data["type"] == "report_due":
                report = {
                    "refresh_hz": refresh_hz,
                    "rtt_ms": visit.rtt_ms,
                    "offset_ms": visit.offset_ms,
                }
                await send({"type": "report", **report})
            elif data["type"] in ("result", "error"):
                visit.result = data

        await send({"type": "hello", "token": token})
        try:
            async for message in ws:
                await on_message(message)
        except ConnectionClosedError:  # after an error, closed with 1008
            pass
    return visit
