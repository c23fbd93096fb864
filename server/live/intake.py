"""What a participant's page sends, turned into accepted or refused events.

Each message is stamped with its arrival time by the connection and handed to ``Intake``:
paint reports become the steps' measured times on screen, a reset or a finish becomes a
command for the run loop, and feedback, advice and vetoes are checked (kind, action, duplicate,
frame, time), mapped onto the server's clock, sent to the worker at once, in order with the
steps, committed, and only then acknowledged. Every refusal names a ``Refusal`` code.

Credit that cancels the clock estimate's error: a press and the paints it is credited against
are mapped onto the server's clock with one offset, the press's, from the browser times the
page reported. Whatever that offset's error, it shifts the press and the paints alike, so the
weights are those the page's own clock gives.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, Any

from agents.refusal import Refusal
from server.db.engine import StorageError
from server.live.protocol import (
    Ack,
    Answer,
    AnyBrowserMessage,
    ErrorMessage,
    Fatal,
    Finish,
    Frames,
    Hello,
    InteractionMessage,
    Pong,
    Reset,
    Shown,
)
from server.live.queries import QueryDesk
from server.live.recorder import Recorder
from server.live.status import EpisodeState, SessionState
from server.live.worker_api import Event, EventResult, Frame, Paint
from server.live.workers import WorkerError

if TYPE_CHECKING:
    from server.live.connection import Connection

log = logging.getLogger(__name__)

CREDIT_HORIZON = 8.0
"""Seconds of paints before a press that are mapped again with the press's offset: more than
the credit window reaches back (the reaction window plus ``agent_host.RETAIN``)."""


class Intake:
    """The messages of one session's page."""

    def __init__(
        self,
        state: SessionState,
        recorder: Recorder,
        time_tolerance: float,
        command: Callable[[str], None],
        replan: Callable[[EpisodeState, Frame], Awaitable[None]],
        queries: QueryDesk | None = None,
    ) -> None:
        self.state = state
        self.recorder = recorder
        self.time_tolerance = time_tolerance
        """Seconds a mapped time may lie outside what is possible (``ws_time_tolerance``)."""
        self.command = command
        """Hands a reset or a finish to the run loop."""
        self.replan = replan
        """Sends the current step again with the plan an event changed."""
        self.queries = queries
        """Takes the answers to preference queries."""
        self.seen: set[str] = set()
        """Event ids taken in this run (a replayed id is refused)."""
        self.in_flight: set[asyncio.Task[Any]] = set()
        """The tasks still committing (then acknowledging) events."""
        self.all_reported = asyncio.Event()
        self._paints: list[Paint] = []
        self._latency: deque[float] = deque(maxlen=16)

    # -- what the run loop asks ------------------------------------------------------------------

    def take_paints(self) -> list[Paint]:
        """The measured paints not yet sent to the worker."""
        paints, self._paints = self._paints, []
        return paints

    def display_latency(self) -> float:
        """Seconds from sending a frame to its painting, by the recent frames (median)."""
        if not self._latency:
            return 0.0
        ordered = sorted(self._latency)
        return ordered[len(ordered) // 2]

    def new_run(self, seen: list[str]) -> None:
        """A run starts: the ids its events used already."""
        self.seen = set(seen)

    # -- what the page sends ---------------------------------------------------------------------

    def receive(self, message: AnyBrowserMessage, received: float, page: Connection) -> None:
        """Handle one message from the page, stamped with its arrival time."""
        if isinstance(message, Pong):
            page.pong(message, received)
        elif isinstance(message, Shown):
            self._shown(message, received, page)
        elif isinstance(message, Reset | Finish):
            self._control(message, received, page)
        elif isinstance(message, Answer | Frames):
            if self.queries is None:
                text = "this session asks no preference queries"
                page.refuse(ErrorMessage(code=Refusal.WRONG_KIND, message=text), received)
            elif isinstance(message, Frames):
                self.queries.resend(message, received, page)
            else:
                self.queries.receive(message, received, page, self.time_tolerance)
        elif isinstance(message, Hello):
            again = ErrorMessage(code=Refusal.BAD_MESSAGE, message="hello was sent already")
            page.refuse(again, received)
        else:
            self._interaction(message, received, page)

    def _time_refusal(
        self, what: str, t_server: float, sent: float | None, received: float, ref: str | None
    ) -> ErrorMessage | None:
        """``bad_time`` if ``what`` happened, by the page's clock mapped onto the server's,
        after it arrived or before the frame it names was ``sent`` (give or take the clock
        estimate's error, ``ws_time_tolerance``); None if its time is possible."""
        slack = self.time_tolerance
        if t_server > received + slack:
            off, when = t_server - received, "after it arrived"
        elif sent is not None and t_server < sent - slack:
            off, when = sent - t_server, "before its frame was sent"
        else:
            return None
        return ErrorMessage(
            code=Refusal.BAD_TIME, ref=ref, message=f"{what} is stamped {off:.3f} s {when}"
        )

    def _shown(self, message: Shown, received: float, page: Connection) -> None:
        ep = self.state.episode
        if message.seq > self.state.seq:
            text = f"frame {message.seq} was never sent"
            page.refuse(ErrorMessage(code=Refusal.UNKNOWN_FRAME, message=text), received)
            return
        if ep is None or message.seq not in ep.screen.frames:
            return  # a late report of an earlier episode's frame
        t_browser = message.t / 1000.0
        t_shown, _ = page.to_server(t_browser, received)
        frame = ep.screen.frames[message.seq]
        refusal = self._time_refusal("the paint", t_shown, frame.t_sent, received, None)
        if refusal is not None:
            page.refuse(refusal, received)
            return
        starts = ep.screen.painted(message.seq, t_shown, t_browser)
        if frame.t_shown is not None:
            self._latency.append(frame.t_shown - frame.t_sent)
        for step, t in starts:
            self._paints.append(Paint(step, t))
            if ep.screen.first_frame(step) is frame:
                self.recorder.shown(ep, step, t, t_browser)
        if ep.screen.all_reported:
            self.all_reported.set()

    def _control(self, message: Reset | Finish, received: float, page: Connection) -> None:
        c, ep, plan = self.state.condition, self.state.episode, self.state.plan
        control = message.type
        if not c.may_end(control, plan is not None and plan.familiarization):
            text = (
                "this condition has no reset"
                if control == "reset"
                else "this condition cannot be finished early"
            )
            refusal = ErrorMessage(code=Refusal.NOT_ALLOWED, message=text)
        elif ep is None or not ep.running:
            refusal = ErrorMessage(code=Refusal.NOT_RUNNING, message="no episode is running")
        else:
            self.command(control)
            return
        page.refuse(refusal, received)

    def _check(self, message: InteractionMessage) -> tuple[Refusal, str] | None:
        """What is wrong with an event before its time is looked at (None: nothing)."""
        c = self.state.condition
        if not c.takes(message.type):
            takes = " and ".join(c.kinds)
            return Refusal.WRONG_KIND, f"this condition takes {takes}, not {message.type}"
        if message.type == "advice" and message.action >= len(c.actions):
            names = c.action_names()
            return (
                Refusal.BAD_ACTION,
                f"action {message.action} does not exist; the actions are {names}",
            )
        if message.id in self.seen:
            return Refusal.DUPLICATE, f"event {message.id!r} was received before"
        if message.frame is not None and message.frame > self.state.seq:
            return Refusal.UNKNOWN_FRAME, f"frame {message.frame} was never sent"
        return None

    def _interaction(self, message: InteractionMessage, received: float, page: Connection) -> None:
        ref = message.id
        wrong = self._check(message)
        if wrong is None and (ep := self.state.episode_of(message.frame)) is None:
            wrong = (
                (Refusal.NOT_RUNNING, "no episode is running")
                if message.frame is None
                else (Refusal.STALE_FRAME, f"frame {message.frame} is not of a recent episode")
            )
        if wrong is not None:
            page.refuse(ErrorMessage(code=wrong[0], message=wrong[1], ref=ref), received)
            return
        t_browser = message.t / 1000.0
        t_server, offset = page.to_server(t_browser, received)
        frames = ep.screen.frames
        named = message.frame if message.frame is not None else next(iter(frames), None)
        sent = None if named is None else frames[named].t_sent
        refusal = self._time_refusal(f"the {message.type}", t_server, sent, received, ref)
        if refusal is not None:
            page.refuse(refusal, received)
            return
        self.seen.add(message.id)
        if message.frame is not None:
            step = frames[message.frame].step
        else:
            on_screen = ep.screen.step_at(t_server)
            step = ep.step if on_screen is None else on_screen
        event = Event(
            kind=message.type,
            time=t_server,
            step=step,
            value=message.value if message.type == "feedback" else None,
            action=message.action if message.type == "advice" else None,
            late=not ep.running,
            sent_up_to=ep.step,
        )
        row = {
            "run_id": ep.run_id,
            "episode_id": ep.episode_id,
            "client_id": message.id,
            "kind": event.kind,
            "value": event.value,
            "action": event.action,
            "step": step,
            "frame_seq": message.frame,
            "t_browser": t_browser,
            "t_server": t_server,
            "t_received": received,
            # The offset this event's time was mapped with (None: the arrival time stood in).
            "clock_offset": None if offset is None else t_browser - t_server,
        }
        if ep.takes_events and self.state.run is not None and self._late_ok(ep, event):
            paints = self._credit_paints(ep, message.frame, t_browser, t_server)
            # Sent now, without awaiting: the worker sees events and steps in arrival order.
            future = self.state.run.interact(paints, event)
        else:  # pressed on an episode's last frame, or during the countdown after it
            future = asyncio.get_running_loop().create_future()
            future.set_result(
                EventResult(
                    accepted=False,
                    refusal=Refusal.NOT_RUNNING,
                    reason="the episode is over",
                    credited=(),
                    planned=None,
                    interactions_left=None,
                    current=ep.step,
                )
            )
        task = asyncio.create_task(self._complete(ep, future, row, page))
        self.in_flight.add(task)
        task.add_done_callback(self.in_flight.discard)

    @staticmethod
    def _late_ok(ep: EpisodeState, event: Event) -> bool:
        """An event of an episode that ended is taken if it was pressed while the episode's
        last step was on screen: before the page could have learned of the end."""
        if not event.late:
            return True
        return ep.t_end is not None and event.time <= ep.t_end + ep.late_reach

    def _credit_paints(
        self, ep: EpisodeState, seq: int | None, t_browser: float, t_server: float
    ) -> list[Paint]:
        """The paints an event is credited against: those not sent yet, those of the last
        seconds mapped again with the event's own offset, and the steps the page could not
        have had on screen yet, which start no earlier than the press."""
        offset = t_browser - t_server
        since = ep.screen.starts_since(t_browser - CREDIT_HORIZON)
        unseen = ep.screen.unseen(seq)
        return (
            self.take_paints()
            + [Paint(step, browser - offset) for step, browser in since]
            + [Paint(step, t_server) for step in unseen]
        )

    async def _complete(
        self,
        ep: EpisodeState,
        future: asyncio.Future[EventResult],
        row: dict[str, Any],
        page: Connection,
    ) -> None:
        """Commit an event the worker has taken, then acknowledge (or refuse) it."""
        ref = row["client_id"]
        try:
            result = await future
        except WorkerError as err:
            message = f"the event could not be applied: {err}"
            await page.send(ErrorMessage(code=Fatal.SERVER_ERROR, ref=ref, message=message))
            return
        if result.frame is not None and self.state.episode is ep and ep.step == result.current:
            await self.replan(ep, result.frame)
        row.update(
            accepted=result.accepted,
            reason=result.reason,
            credited=[list(p) for p in result.credited],
            planned_after=result.planned,
        )

        async def tell(err: StorageError) -> None:
            text = f"{err.message}; the event is kept and acknowledged once it is stored"
            await page.send(ErrorMessage(code=Fatal(err.code), ref=ref, message=text))

        await self.recorder.event(row, tell)
        if result.accepted:
            ack = Ack(
                id=ref,
                kind=row["kind"],
                step=row["step"],
                interactions_left=result.interactions_left,
                credited=result.credited,
                planned=result.planned,
            )
            await page.send(ack)
        else:
            code = result.refusal or Refusal.NOT_RUNNING
            await page.send(ErrorMessage(code=code, message=result.reason or code, ref=ref))
