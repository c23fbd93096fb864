"""Researchers watching a session live: bounded queues of what the page is sent."""

from __future__ import annotations

import asyncio
from collections.abc import Iterable, Iterator

from pydantic import BaseModel

VIEWER_QUEUE = 32
"""Messages a researcher's live view may lag behind before its oldest ones are dropped."""


class Viewer:
    """A researcher's read-only live view of a session: a bounded queue of what the page gets.

    The session hands each message over with ``put_nowait``; a viewer that reads too slowly
    loses its oldest messages (counted in ``dropped``), so it can never hold the session up.
    """

    def __init__(self, size: int = VIEWER_QUEUE) -> None:
        self.queue: asyncio.Queue[str | bytes] = asyncio.Queue(maxsize=size)
        self.dropped = 0

    def offer(self, data: str | bytes) -> None:
        """Queue ``data`` at once, dropping the oldest message if the queue is full."""
        if self.queue.full():
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(data)


class Viewers:
    """A session's live views, and the frame sent last for a view that starts between two."""

    def __init__(self) -> None:
        self.views: frozenset[Viewer] = frozenset()
        """Replaced, never changed in place, so a send iterates a snapshot while views come
        and go."""
        self.last_frame: bytes | None = None

    def __len__(self) -> int:
        return len(self.views)

    def __iter__(self) -> Iterator[Viewer]:
        return iter(self.views)

    def add(self, opening: Iterable[BaseModel], frame: bool, size: int = VIEWER_QUEUE) -> Viewer:
        """A new view, first given ``opening`` (what describes the phase) and, with ``frame``,
        the frame on screen."""
        viewer = Viewer(size)
        for message in opening:
            viewer.offer(message.model_dump_json())
        if frame and self.last_frame is not None:
            viewer.offer(self.last_frame)
        self.views = self.views | {viewer}
        return viewer

    def remove(self, viewer: Viewer) -> None:
        """The live view went away."""
        self.views = self.views - {viewer}

    def mirror(self, message: BaseModel | bytes) -> None:
        """Hand a message the page is sent (a model, or frame bytes) to every live view."""
        if isinstance(message, bytes):
            self.last_frame = message
        if not self.views:
            return
        data = message if isinstance(message, bytes) else message.model_dump_json()
        for viewer in self.views:
            viewer.offer(data)
