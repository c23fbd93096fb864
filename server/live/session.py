"""A participant's live session: the runs of one condition, played as an asyncio task.

The session ties its parts together: the page that is attached (and the grace period when it
goes away), the run loop that paces runs and episodes (``server.live.runs``), the intake of
what the page sends (``server.live.intake``), the recorder of rows (``server.live.recorder``),
the researchers' live views (``server.live.viewers``) and the state the monitor reads
(``server.live.status``). The worker holds env, agent and ``Episode``.

If the page goes away the steps wait (the episode is paused) until it comes back; after the
grace period the task ends and the run resumes later from its last checkpoint. In a study with
``pause_when_hidden`` they also wait while the page says it is hidden (``server.live.hidden``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel

from agents.refusal import Refusal
from server.db.engine import StorageError
from server.live import store
from server.live.hidden import HiddenPause
from server.live.intake import Intake
from server.live.protocol import (
    CLOSE_REPLACED,
    ActionButton,
    ErrorMessage,
    Fatal,
    Hello,
    TrainingEnd,
    Visibility,
    Welcome,
)
from server.live.queries import QueryDesk
from server.live.recorder import Recorder
from server.live.runs import RunLoop
from server.live.services import LiveServices
from server.live.status import LiveParticipant, SessionState
from server.live.viewers import VIEWER_QUEUE, Viewer, Viewers
from server.live.workers import WorkerError

if TYPE_CHECKING:
    from server.live.connection import Connection

log = logging.getLogger(__name__)

RELOAD = "the training stopped because of a server error; reload the page to resume"
WORKER_FAILED = (
    "the process that ran your training stopped unexpectedly; reload the page to resume "
    "from the last finished episode"
)


class LiveSession:
    """The live training of one participant in one condition."""

    def __init__(self, services: LiveServices, participant: LiveParticipant) -> None:
        self.services = services
        self.participant = participant
        self.condition = participant.condition
        self.key = f"participant-{participant.id}"
        self.state = SessionState(participant)
        self.viewers = Viewers()
        self.recorder = Recorder(
            self.key,
            participant.id,
            services.db,
            services.writer,
            services.settings.writer_interval,
        )
        self.queries = QueryDesk(self.state, services, self.send, self.viewers.mirror)
        self.intake = Intake(
            self.state,
            self.recorder,
            services.settings.ws_time_tolerance,
            command=lambda name: self.runs.command(name),
            replan=lambda ep, frame: self.runs.replan(ep, frame),
            queries=self.queries,
        )
        self.runs = RunLoop(self, self.state, services, self.intake, self.recorder, self.queries)
        self.connection: Connection | None = None
        self.task: asyncio.Task[None] | None = None
        self.resent: list[BaseModel] = []
        """Messages that describe the current phase, sent again to a returning page."""
        self.hidden = HiddenPause(participant.id, services.db)
        self._connected = asyncio.Event()
        self._grace: asyncio.TimerHandle | None = None

    # -- the page comes and goes ---------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """True while a page is attached."""
        return self.connection is not None and self.connection.open

    @property
    def watched(self) -> bool:
        """True while a page is attached and not hidden: the steps go on."""
        return self.connected and not self.hidden.hidden

    def welcome(self, resumed: bool) -> Welcome:
        """What a page needs to know about the condition."""
        c = self.condition
        return Welcome(
            participant=self.participant.code,
            env=c.env.name,
            title=c.title,
            kinds=c.kinds,
            actions=tuple(
                ActionButton(
                    index=i,
                    name=a.name,
                    label=a.label,
                    glyph=a.glyph,
                    icon=a.icon,
                    keys=a.keys,
                    noop=a.noop,
                )
                for i, a in enumerate(c.actions)
            ),
            feedback_keys=c.feedback_keys,
            step_wait_ms=round(c.step_wait * 1000),
            interaction_limit=c.interaction_limit,
            episodes=c.episodes,
            runs=c.runs,
            familiarization=c.familiarization,
            resettable=c.resettable,
            stoppable=c.stoppable,
            resumed=resumed,
            t=self.services.clock.now() * 1000.0,
            playout_max_ms=c.playout_max_ms,
            pause_when_hidden=c.pause_when_hidden,
        )

    async def attach(self, page: Connection, hello: Hello) -> None:
        """A page connected (or came back): tell it where the session stands."""
        await page.send(self.welcome(self.task is not None))
        for message in [*self.resent, *self.queries.reopen()]:
            await page.send(message)
        previous, self.connection = self.connection, page
        if previous is not None and previous is not page:
            self._interrupted()  # the old page went without the server seeing it go
            await previous.send(ErrorMessage(code=Fatal.REPLACED, message="another page took over"))
            await previous.close(CLOSE_REPLACED, "replaced")
        if self._grace is not None:
            self._grace.cancel()
            self._grace = None
        self._connected.set()
        self.runs.wake()

    def detach(self, page: Connection) -> None:
        """The page went away; the steps wait for it during the grace period."""
        if self.connection is not page:
            return
        self.connection = None
        if self.hidden.hidden:
            # The pause for the hidden page ends: the episode waits as for any page that is gone.
            now, offset = self.services.clock.now(), 0.0
            with contextlib.suppress(RuntimeError, ArithmeticError):
                offset = page.sync.offset()
            self.hidden.change(False, now + offset, now)
        self._interrupted()
        self._connected.clear()
        self.runs.wake()
        if self.task is not None and not self.task.done():
            self._grace = asyncio.get_running_loop().call_later(
                self.services.settings.grace_period, self.task.cancel
            )

    def grace_left(self, loop_time: float) -> float | None:
        """Seconds until a session whose page went away gives up on it (None: not waiting)."""
        handle = self._grace
        return None if handle is None else max(0.0, handle.when() - loop_time)

    def rate_limited(self) -> None:
        """The page's connection refused an event over the rate limit (counted in the episode)."""
        ep = self.state.episode
        if ep is not None and ep.running:
            ep.rate_limited += 1

    def _interrupted(self) -> None:
        """The page went away in the middle of an episode (counted even when another page
        takes over before the steps noticed)."""
        ep = self.state.episode
        if ep is not None and ep.running:
            ep.pauses += 1

    def receive(self, message: Any, received: float, page: Connection) -> None:
        """One message from the attached page, stamped with its arrival time."""
        if page is not self.connection:
            return
        if isinstance(message, Visibility):
            self._visibility(message, received, page)
        else:
            self.intake.receive(message, received, page)

    def _visibility(self, message: Visibility, received: float, page: Connection) -> None:
        """The page was hidden or shown: the steps wait, or go on (``pause_when_hidden``)."""
        if not self.condition.pause_when_hidden:
            text = "this study does not pause while the page is hidden"
            page.refuse(ErrorMessage(code=Refusal.NOT_ALLOWED, message=text), received)
            return
        if not self.hidden.change(message.hidden, message.t / 1000.0, received):
            return
        if message.hidden:
            self._connected.clear()
        else:
            self._connected.set()
        self.runs.wake()

    @property
    def events_in_flight(self) -> set[asyncio.Task[Any]]:
        """The tasks still committing (then acknowledging) events the page sent."""
        return self.intake.in_flight | self.queries.in_flight

    async def wait_connected(self) -> Connection:
        """The attached page, once its clock is synced; waits while there is none (or it is
        hidden, where the study pauses for that)."""
        while True:
            await self._connected.wait()
            page = self.connection
            if page is None or not page.open or self.hidden.hidden:
                # A socket that failed counts as gone until a page attaches again; a hidden
                # page, until it is shown.
                self._connected.clear()
                continue
            await page.wait_synced()
            if page is self.connection and page.open and not self.hidden.hidden:
                return page

    async def send(self, message: BaseModel) -> None:
        """Send a control message to the page and its live views."""
        self.viewers.mirror(message)
        if self.connected:
            await self.connection.send(message)

    async def send_frame(self, data: bytes) -> None:
        """Send a binary frame message to the page and its live views."""
        self.viewers.mirror(data)
        if self.connected:
            await self.connection.send_bytes(data)

    # -- researchers watching ------------------------------------------------------------------

    def add_viewer(self, size: int = VIEWER_QUEUE) -> Viewer:
        """A read-only live view: the condition, the current phase and frame, then what follows."""
        opening = [self.welcome(resumed=self.task is not None), *self.resent]
        return self.viewers.add(opening, frame=self.state.episode is not None, size=size)

    def remove_viewer(self, viewer: Viewer) -> None:
        """The live view went away."""
        self.viewers.remove(viewer)

    # -- the task ------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the session's task."""
        self.task = asyncio.create_task(self._main(), name=self.key)

    async def _main(self) -> None:
        db = self.services.db
        try:
            await self.wait_connected()
            while plan := await db.run(store.next_run, self.participant.id, self.condition):
                await self.runs.play(plan)
            page = await db.run(store.finish_training, self.participant.id, self.participant.page)
            self.resent = []
            await self.send(TrainingEnd(page=page))
        except WorkerError as err:
            log.error("session %s lost its worker: %s", self.key, err)
            await self._stopped(Fatal.WORKER_FAILED, WORKER_FAILED)
        except StorageError as err:
            log.error("session %s could not store its training: %s", self.key, err)
            await self._stopped(Fatal(err.code), f"{err.message}; {RELOAD}", tell_first=True)
        except Exception:
            log.exception("session %s failed", self.key)
            await self._stopped(Fatal.SERVER_ERROR, RELOAD)
        finally:
            self.services.pool.release(self.key)
            self.services.ended(self)

    async def _stopped(self, code: Fatal, message: str, tell_first: bool = False) -> None:
        """The session cannot go on: its run is marked interrupted and the page is told why
        (first, when the database is the trouble and marking the run may take long)."""
        if tell_first:
            await self.send(ErrorMessage(code=code, message=message))
        plan = self.state.plan
        if plan is not None:
            try:
                now = self.services.clock.now()
                await self.services.db.run(store.interrupt_run, plan.run_id, now)
            except Exception:
                log.exception("session %s: its run could not be marked interrupted", self.key)
        if not tell_first:
            await self.send(ErrorMessage(code=code, message=message))

    def log_unreported(self, frames: int, episode: int) -> None:
        """Frames of an episode the page never reported."""
        log.info("%s: %d frames of episode %d were never reported", self.key, frames, episode)
