"""The pause of a study with ``pause_when_hidden``: the steps wait while the page is hidden.

The page says over the live socket when it is hidden and shown again (``visibility``, sent
where the welcome says ``pause_when_hidden``, and once after the welcome if it connects
hidden). The session keeps its socket, so the grace period does not run: a hidden page keeps
its episode however long it stays away, as long as its browser answers the keep-alive (a tab
the browser freezes stops answering and counts as gone, as any page that goes silent). Each
pause and its end are stored as attention events (``pause``, ``resume``:
``server.participants.attention.store_pause``), in the order they happened.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from server.db.engine import Database, StorageError
from server.participants.attention import PauseKind, store_pause

log = logging.getLogger(__name__)


class HiddenPause:
    """Whether a session's page is hidden, and the record of its pauses."""

    def __init__(self, participant_id: int, db: Database) -> None:
        self.participant_id = participant_id
        self.db = db
        self.hidden = False
        """True while the page said it is hidden (the steps wait)."""
        self.storing: set[asyncio.Task[Any]] = set()

    def change(self, hidden: bool, t_browser: float, received: float) -> bool:
        """The page is now ``hidden`` (or shown), by its clock at ``t_browser``, as the server
        heard at ``received``; True if the pause began or ended (and is stored)."""
        if hidden == self.hidden:
            return False
        self.hidden = hidden
        kind: PauseKind = "pause" if hidden else "resume"
        task = asyncio.create_task(self._store(kind, t_browser, received))
        self.storing.add(task)
        task.add_done_callback(self.storing.discard)
        return True

    async def _store(self, kind: PauseKind, t_browser: float, received: float) -> None:
        try:
            await self.db.run(store_pause, self.participant_id, kind, t_browser, received)
        except StorageError as err:
            log.warning("participant %d: a %s was not stored: %s", self.participant_id, kind, err)
