"""The WebSocket endpoint of a participant's page: the hello, then dispatch until it goes.

The endpoint accepts the socket, waits for the hello, finds the participant and attaches the
page to their live session (a new one, or the one still in memory after a reload). Then it
reads messages until the page goes away, stamping each with the server's clock the moment it
arrives (a pong's arrival time is half of the clock-sync measurement).
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Any

from starlette.websockets import WebSocket, WebSocketDisconnect

from agents.refusal import Refusal
from server.live.connection import Connection, settle
from server.live.protocol import (
    CLOSE_NORMAL,
    CLOSE_POLICY,
    CLOSE_TOO_BIG,
    Closing,
    ErrorMessage,
    Hello,
    ProtocolError,
    parse_browser_message,
)
from server.live.store import LiveRefusal, find_live_participant

if TYPE_CHECKING:
    from server.live.hub import LiveHub


class TooBig(Exception):
    """A message larger than ``ws_max_size``; the socket closes with 1009 and this reason."""


def _check_size(message: dict[str, Any], limit: int) -> None:
    """``TooBig`` if the received ``message`` holds more than ``limit`` bytes.

    The server checks the limit itself, on whole messages, and closes with a closing handshake:
    the WebSocket layer's own limit (16 times this, ``Settings.websocket_options``) cuts the
    connection while the message still streams in, and a sender still writing may then never
    read why.
    """
    text, data = message.get("text"), message.get("bytes")
    if text is not None:
        size = len(text) if len(text) * 4 <= limit else len(text.encode())
    else:
        size = len(data or b"")
    if size > limit:
        raise TooBig(f"a message of {size} bytes exceeds the limit of {limit} bytes")


async def _first_text(websocket: WebSocket, limit: int) -> str:
    """The page's first message, which must be JSON text (the hello)."""
    message = await websocket.receive()
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", CLOSE_NORMAL))
    _check_size(message, limit)
    text = message.get("text")
    if text is None:
        raise ProtocolError(Closing.NOT_HELLO, "the first message must be a hello, as JSON text")
    return text


async def live_endpoint(websocket: WebSocket, hub: LiveHub) -> None:
    """Serve one participant page over its WebSocket until it goes away."""
    await websocket.accept()
    settings = hub.settings
    conn = Connection(websocket, hub.clock, settings)
    session = None
    try:
        try:
            text = await asyncio.wait_for(
                _first_text(websocket, settings.ws_max_size), settings.hello_timeout
            )
            hello = parse_browser_message(text)
            if not isinstance(hello, Hello):
                raise ProtocolError(Closing.NOT_HELLO, "the first message must be a hello")
            participant = await hub.db.run(find_live_participant, hello.token)
        except TimeoutError:
            await conn.send(ErrorMessage(code=Closing.NO_HELLO, message="no hello within the time"))
            await conn.close(CLOSE_POLICY, "no_hello")
            return
        except (ProtocolError, LiveRefusal) as err:
            await conn.send(ErrorMessage(code=err.code, message=err.message))
            await conn.close(CLOSE_POLICY, err.code)
            return
        session = await hub.attach(participant, conn, hello)
        conn.start_pings()
        while conn.open and conn.reading:
            message = await websocket.receive()
            received = hub.clock.now()
            if message["type"] == "websocket.disconnect":
                break
            _check_size(message, settings.ws_max_size)
            text = message.get("text")
            if text is None:
                refusal = ErrorMessage(
                    code=Refusal.BAD_MESSAGE, message="send JSON text, not binary"
                )
                conn.refuse(refusal, received)
                continue
            try:
                parsed = parse_browser_message(text)
            except ProtocolError as err:
                conn.refuse(ErrorMessage(code=err.code, message=err.message), received)
                continue
            if conn.admit(parsed, received):
                session.receive(parsed, received, conn)
            else:
                session.rate_limited()
    except TooBig as err:
        conn.shut(CLOSE_TOO_BIG, str(err))
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        if session is not None and conn.open:
            # The events already taken are committed and acknowledged before the close.
            await settle(session.events_in_flight)
        await conn.close()
        if session is not None:
            hub.detach(session, conn)
