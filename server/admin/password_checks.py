"""Where dashboard passwords are hashed: a few threads of their own, and a short queue.

An argon2 check takes about half a second of a core on purpose. On the database thread, a flood
of logins would hold up every participant's acknowledgements behind it; here it holds up only
other logins. At most ``threads + queue`` logins are admitted at once; the next is refused at
once (``admit`` returns False), before any hashing or database work.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

from server.admin import accounts

THREAD_PREFIX = "coachable-login"
"""The names of the hashing threads (a test checks that no hash runs elsewhere)."""


class PasswordChecks:
    """A bounded executor for ``accounts.verify_password``."""

    def __init__(self, threads: int = 2, queue: int = 8) -> None:
        self.capacity = threads + queue
        self._taken = 0
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=THREAD_PREFIX)

    @contextmanager
    def admit(self) -> Iterator[Place | None]:
        """A place for one login while the block runs; None (at once) if all are taken."""
        with self._lock:
            if self._taken >= self.capacity:
                place = None
            else:
                self._taken += 1
                place = Place(self)
        try:
            yield place
        finally:
            if place is not None and place.held:
                self.release()

    def release(self) -> None:
        """Give back a place."""
        with self._lock:
            self._taken -= 1

    def close(self) -> None:
        """Let the hashing threads finish and end."""
        self._pool.shutdown(wait=True)


class Place:
    """One admitted login; its hash keeps the place until it is done, even if the request that
    asked for it is gone (so abandoned requests cannot pile up hashes past the bound)."""

    def __init__(self, checks: PasswordChecks) -> None:
        self.checks = checks
        self.held = True

    async def verify(self, password_hash: str | None, password: str) -> tuple[bool, str | None]:
        """``accounts.verify_password`` on a hashing thread."""
        job = asyncio.get_running_loop().run_in_executor(
            self.checks._pool, self._verify, password_hash, password
        )
        self.held = False
        return await job

    def _verify(self, password_hash: str | None, password: str) -> tuple[bool, str | None]:
        try:
            return accounts.verify_password(password_hash, password)
        finally:
            self.checks.release()
