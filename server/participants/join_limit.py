"""How fast anonymous visitors may join a study: per client address and per study.

Joining needs no account, so a script could otherwise make participants as fast as the server
answers (30 in 0.7 s). Each server process counts the joins it admitted over a sliding window;
beyond the limit of the address or of the study the join is refused (429 with ``Retry-After``)
and nobody is created. A participant counts against the study's cap only once they have
consented (``service.participant_count``), so joins alone fill no study.
"""

from __future__ import annotations

from collections import deque
from typing import Annotated

from fastapi import Depends, Request

from server.deps import SettingsDep


class JoinLimiter:
    """Admitted joins per address and per study in the last ``window_s`` seconds."""

    def __init__(self, per_address: int, per_study: int, window_s: float) -> None:
        self.per_address = per_address
        self.per_study = per_study
        self.window_s = window_s
        self._joins: dict[tuple[str, str], deque[float]] = {}
        self._since_sweep = 0

    def _recent(self, key: tuple[str, str], now: float) -> deque[float]:
        joins = self._joins.get(key) or deque()
        while joins and joins[0] <= now - self.window_s:
            joins.popleft()
        return joins

    def _sweep(self, now: float) -> None:
        # Forget addresses that have not joined within the window, so the table stays small.
        self._joins = {k: j for k, j in self._joins.items() if j and j[-1] > now - self.window_s}

    def admit(self, address: str, study: str, now: float) -> float:
        """Count a join of ``address`` to ``study`` at ``now`` and return 0, or return the
        seconds until it would be admitted (and count nothing)."""
        self._since_sweep += 1
        if self._since_sweep >= 1000:
            self._since_sweep = 0
            self._sweep(now)
        keys = (("address", address), ("study", study))
        limits = (self.per_address, self.per_study)
        recent = [self._recent(key, now) for key in keys]
        waits = [
            j[0] + self.window_s - now for j, n in zip(recent, limits, strict=True) if len(j) >= n
        ]
        if waits:
            return max(waits)
        for key, joins in zip(keys, recent, strict=True):
            joins.append(now)
            self._joins[key] = joins
        return 0.0


def join_limiter(request: Request, settings: SettingsDep) -> JoinLimiter:
    """The app's join limit (one per server process)."""
    limiter = getattr(request.app.state, "join_limiter", None)
    if limiter is None:
        limiter = JoinLimiter(
            settings.joins_per_address, settings.joins_per_study, settings.join_window_s
        )
        request.app.state.join_limiter = limiter
    return limiter


JoinLimitDep = Annotated[JoinLimiter, Depends(join_limiter)]


def client_address(request: Request) -> str:
    """The joining client's address (the proxy's forwarded one where it is trusted)."""
    return request.client.host if request.client else "unknown"
