"""Where a live session stands: its run, its episode and the frames it sent.

``SessionState`` is what the parts of a session share (the run loop writes it, the intake of
the page's messages reads it) and what the researcher's monitor reads; nothing in it talks to
the page, the worker or the database.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

from server.live.condition import LiveCondition
from server.live.screen import Screen

if TYPE_CHECKING:
    from server.live.worker_api import RunHandle

RECENT_EPISODES = 3
"""The current episode and the ones just before it, whose frames events in flight may name."""


@dataclass(frozen=True)
class LiveParticipant:
    """A participant on their training page."""

    id: int
    code: str
    page: int
    condition: LiveCondition


@dataclass(frozen=True)
class RunPlan:
    """The run a session plays next, from its start or from a checkpoint."""

    run_id: int
    kind: str
    """``familiarization`` or ``training``."""
    number: int
    seed: int
    episodes: int
    episodes_done: int
    episode_index: int
    checkpoint: bytes | None

    @property
    def familiarization(self) -> bool:
        """True for the familiarization run (nothing of it is kept)."""
        return self.kind == "familiarization"


class EpisodeState:
    """The running episode as the event loop knows it."""

    def __init__(self, run_id: int, episode_id: int, index: int, number: int) -> None:
        self.run_id = run_id
        self.episode_id = episode_id
        self.index = index
        self.number = number
        self.step = 0
        self.running = False
        self.late_open = False
        """True from the episode's end until its events pressed on the last frame are in: the
        worker still holds the episode and takes them as late."""
        self.t_end: float | None = None
        """Server time at which the episode ended."""
        self.late_reach = 0.0
        """Seconds after ``t_end`` until which a press still fell on the last step."""
        self.screen = Screen()
        self.rows: set[int] = set()
        """Steps whose rows are queued for the writer."""
        self.due: dict[int, float] = {}
        self.pauses = 0
        self.rate_limited = 0
        self.lateness: dict[str, float | None] = {}
        self.reanchors = 0

    @property
    def takes_events(self) -> bool:
        """True while the worker applies events to this episode (running, or late)."""
        return self.running or self.late_open


class SessionState:
    """One participant's session: the condition, the run and episode now, the frame counter."""

    def __init__(self, participant: LiveParticipant) -> None:
        self.participant = participant
        self.condition = participant.condition
        self.plan: RunPlan | None = None
        self.run: RunHandle | None = None
        """The worker's side of the run being played."""
        self.episode: EpisodeState | None = None
        """The episode being played (None between episodes)."""
        self.recent: deque[EpisodeState] = deque(maxlen=RECENT_EPISODES)
        self.seq = 0
        """The sequence number of the last frame sent."""

    def begin(self, ep: EpisodeState) -> None:
        """``ep`` is the episode being played from now on."""
        self.episode = ep
        self.recent.append(ep)

    def next_seq(self) -> int:
        """The sequence number of a new frame."""
        self.seq += 1
        return self.seq

    def episode_of(self, seq: int | None) -> EpisodeState | None:
        """The recent episode that sent frame ``seq`` (None: the one on screen now)."""
        if seq is None:
            return self.recent[-1] if self.recent else None
        for ep in reversed(self.recent):
            if seq in ep.screen.frames:
                return ep
        return None
