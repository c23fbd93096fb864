"""Preference queries of a live session: asked after an episode, answered in any later one.

The worker's query source (``agents.preferences.queries``) chooses the two clips; ``QueryDesk``
names each clip by the frames the page was sent for its steps (so the page plays it from the
frames it holds), sends the ``query``, stores it, and takes the page's ``answer`` like every
event: checked (kind, id, query, time), mapped onto the server's clock, handed to the worker,
which trains r̂ on it between two steps, committed, and only then acknowledged. The episodes go
on all the while: nothing here waits for an answer.
"""

from __future__ import annotations

import asyncio
import logging
import struct
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel

from agents.refusal import Refusal
from server.db.engine import StorageError
from server.live import store
from server.live.protocol import (
    Ack,
    Answer,
    ClipRef,
    ErrorMessage,
    Fatal,
    Frames,
    QueryClosed,
    QueryMessage,
)
from server.live.query_messages import ClipFrame
from server.live.status import EpisodeState, RunPlan, SessionState
from server.live.worker_api import QueryAnswer, RunHandle
from server.live.workers import WorkerError

if TYPE_CHECKING:
    from server.live.connection import Connection
    from server.live.services import LiveServices

log = logging.getLogger(__name__)

KEPT_EPISODES = 20
"""Episodes whose frame numbers are kept for the clips (more than a query source draws from)."""
PNG_EPISODES = 6
"""Episodes whose pictures are kept to send again to a page that lost them (one more than the
query source's default ``recent``); the pictures of open queries are kept until they close."""


class QueryAnswered(BaseModel):
    """What the researcher's live view is told of a stored answer (not sent to the page)."""

    type: Literal["query_answered"] = "query_answered"
    id: int
    answer: str
    response_s: float


@dataclass
class OpenQuery:
    """A query sent and not answered yet."""

    run_id: int
    t_asked: float
    stored: asyncio.Task[None]
    message: QueryMessage

    @property
    def frames(self) -> tuple[int, ...]:
        """The frames of both clips."""
        return self.message.left.frames + self.message.right.frames


class QueryDesk:
    """The preference queries of one session."""

    def __init__(self, state: SessionState, services: LiveServices, send: Any, mirror: Any) -> None:
        self.state = state
        self.services = services
        self.send = send
        """Sends a message to the page and its live views."""
        self.mirror = mirror
        """Sends a message to the live views alone."""
        self._frames: OrderedDict[int, dict[int, int]] = OrderedDict()
        self.open: dict[int, OpenQuery] = {}
        self.answered: set[int] = set()
        self.seen: set[str] = set()
        self._pngs: OrderedDict[int, dict[int, bytes]] = OrderedDict()
        """The first frame of each step's picture, by episode and sequence number."""
        self._resent: set[tuple[int, int]] = set()
        """(query, page) pairs whose frames were sent again: once per page."""
        self.in_flight: set[asyncio.Task[Any]] = set()

    @property
    def active(self) -> bool:
        """Whether the condition asks preference queries."""
        return self.state.condition.takes("preference")

    # -- what the run loop does ------------------------------------------------------------------

    def episode_over(self, ep: EpisodeState) -> None:
        """Keep the frame of each step of the episode that ended, for the clips."""
        if not self.active:
            return
        first = {}
        for step in range(ep.step + 1):
            frame = ep.screen.first_frame(step)
            if frame is not None:
                first[step] = frame.seq
        self._frames[ep.index] = first
        while len(self._frames) > KEPT_EPISODES:
            self._frames.popitem(last=False)

    def new_run(self, answered: list[int]) -> None:
        """A run starts (or resumes): the queries its earlier part had answered."""
        self.open.clear()
        self.answered = set(answered)
        self._resent.clear()
        self._frames.clear()
        self._pngs.clear()

    def keep_png(self, index: int, seq: int, png: bytes) -> None:
        """Keep the picture of frame ``seq`` (a step's first) of episode ``index``."""
        if not self.active:
            return
        self._pngs.setdefault(index, {})[seq] = png
        while len(self._pngs) > PNG_EPISODES:
            _, dropped = self._pngs.popitem(last=False)
            wanted = {s for q in self.open.values() for s in q.frames}
            if wanted & dropped.keys():
                kept = {s: p for s, p in dropped.items() if s in wanted}
                self._pngs.setdefault(-1, {}).update(kept)  # open queries' frames
                self._pngs.move_to_end(-1)

    def _png(self, seq: int) -> bytes | None:
        return next((pngs[seq] for pngs in self._pngs.values() if seq in pngs), None)

    def _clip(self, clip: dict[str, int]) -> ClipRef:
        frames = self._frames.get(clip["episode"], {})
        steps = range(clip["first"], clip["last"] + 2)  # the state after the last step too
        seqs = tuple(frames[s] for s in steps if s in frames)
        return ClipRef(episode=clip["episode"], first=clip["first"], last=clip["last"], frames=seqs)

    async def ask(self, plan: RunPlan, run: RunHandle, episode_id: int) -> None:
        """Send the queries the worker finds due after the episode that ended."""
        if not self.active or plan.familiarization:
            return
        c, clock = self.state.condition, self.services.clock
        settings = c.hyperparameters.get("preferences", {})
        when = settings.get("when", "between")
        for query in await run.ask():
            left, right = self._clip(query["left"]), self._clip(query["right"])
            t = clock.now()
            message = QueryMessage(
                id=query["id"],
                when=when,
                left=left,
                right=right,
                step_wait_ms=round(c.step_wait * 1000),
                t=t * 1000.0,
            )
            await self.send(message)
            row = {
                "run_id": plan.run_id,
                "episode_id": episode_id,
                "query": query["id"],
                **{f"left_{k}": query["left"][k] for k in ("episode", "first", "last")},
                **{f"right_{k}": query["right"][k] for k in ("episode", "first", "last")},
                "left_frames": list(left.frames),
                "right_frames": list(right.frames),
                "t_asked": t,
            }
            stored = asyncio.create_task(self._store(store.add_query, row))
            self.open[query["id"]] = OpenQuery(plan.run_id, t, stored, message)

    def reopen(self) -> list[QueryMessage]:
        """The open queries, sent again to a page that came back (it asks for their frames)."""
        return [q.message for q in self.open.values()]

    async def close_run(self, run: RunHandle) -> None:
        """The run ends: the queries still open are withdrawn and the page is told."""
        if not self.active:
            return
        ids = await run.withdraw()
        for query in ids:
            self.open.pop(query, None)
        if ids:
            await self.send(QueryClosed(ids=tuple(ids)))
        self._frames.clear()
        self._pngs.clear()

    async def _store(self, fn: Any, *args: Any) -> None:
        """Run a store function, tried again while the database refuses."""
        while True:
            try:
                await self.services.db.run(fn, *args)
                return
            except StorageError as err:
                log.error("%s: a preference query is not stored yet: %s", self.state, err)
                await asyncio.sleep(self.services.settings.writer_interval)

    # -- what the page sends ---------------------------------------------------------------------

    def receive(self, message: Answer, received: float, page: Connection, tolerance: float) -> None:
        """Check an answer, hand it to the worker and acknowledge it once it is stored."""
        ref = message.id
        wrong = self._check(message)
        t_browser = message.t / 1000.0
        t_server, offset = page.to_server(t_browser, received)
        if wrong is None and t_server > received + tolerance:
            late = t_server - received
            wrong = (Refusal.BAD_TIME, f"the answer is stamped {late:.3f} s after it arrived")
        if wrong is None and self.state.run is None:
            wrong = (Refusal.NOT_RUNNING, "no run is going on")
        if wrong is not None:
            page.refuse(ErrorMessage(code=wrong[0], message=wrong[1], ref=ref), received)
            return
        self.seen.add(ref)
        query = self.open[message.query]
        ep = self.state.episode
        values = {
            "answer": message.answer,
            "client_id": ref,
            "answer_episode_id": ep.episode_id if ep is not None else None,
            "t_browser": t_browser,
            "t_server": t_server,
            "t_received": received,
            "clock_offset": None if offset is None else t_browser - t_server,
            "response_s": max(0.0, (message.t - message.shown) / 1000.0),
        }
        future = self.state.run.answer(message.query, message.answer)
        task = asyncio.create_task(self._complete(message, query, future, values, page))
        self.in_flight.add(task)
        task.add_done_callback(self.in_flight.discard)

    def resend(self, message: Frames, received: float, page: Connection) -> None:
        """Send the frames of an open query's clips again, each as a ``clip_frame``."""
        query = self.open.get(message.query)
        wrong = None
        if not self.active:
            wrong = (Refusal.WRONG_KIND, "this condition asks no preference queries")
        elif query is None:
            wrong = (Refusal.UNKNOWN_QUERY, f"query {message.query} is not open")
        elif (message.query, id(page)) in self._resent:
            text = f"the frames of query {message.query} were sent to this page again already"
            wrong = (Refusal.DUPLICATE, text)
        if wrong is not None:
            page.refuse(ErrorMessage(code=wrong[0], message=wrong[1]), received)
            return
        self._resent.add((message.query, id(page)))
        for seq in dict.fromkeys(query.frames):
            png = self._png(seq)
            if png is not None:
                head = ClipFrame(seq=seq, query=message.query).model_dump_json().encode()
                task = asyncio.create_task(
                    page.send_bytes(struct.pack(">I", len(head)) + head + png)
                )
                self.in_flight.add(task)
                task.add_done_callback(self.in_flight.discard)

    def _check(self, message: Answer) -> tuple[Refusal, str] | None:
        if not self.active:
            takes = " and ".join(self.state.condition.kinds)
            return Refusal.WRONG_KIND, f"this condition takes {takes}, not preference answers"
        if message.id in self.seen:
            return Refusal.DUPLICATE, f"event {message.id!r} was received before"
        if message.query in self.answered:
            return Refusal.ANSWERED, f"query {message.query} was answered before"
        if message.query not in self.open:
            return Refusal.UNKNOWN_QUERY, f"query {message.query} is not open"
        return None

    async def _complete(
        self,
        message: Answer,
        query: OpenQuery,
        future: asyncio.Future[QueryAnswer],
        values: dict[str, Any],
        page: Connection,
    ) -> None:
        try:
            result = await future
        except WorkerError as err:
            text = f"the answer could not be applied: {err}"
            await page.send(ErrorMessage(code=Fatal.SERVER_ERROR, ref=message.id, message=text))
            return
        if not result.accepted:
            code = result.refusal or Refusal.UNKNOWN_QUERY
            text = result.reason or code
            await page.send(ErrorMessage(code=code, message=text, ref=message.id))
            return
        self.open.pop(message.query, None)
        self.answered.add(message.query)
        await query.stored
        await self._store(store.answer_query, query.run_id, message.query, values)
        ep = self.state.episode
        ack = Ack(
            id=message.id,
            kind="answer",
            step=ep.step if ep is not None else 0,
            interactions_left=None,
        )
        await self.send(ack)  # to the page and its live views
        self.mirror(
            QueryAnswered(id=message.query, answer=message.answer, response_s=values["response_s"])
        )
