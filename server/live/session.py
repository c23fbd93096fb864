"""A participant's live session: the runs of one condition, played as an asyncio task.

The task owns the pace and the phases: it plays the familiarization and the training runs,
each episode on a deadline schedule, with a countdown between episodes. The worker holds env,
agent and ``Episode``; the task tells it when a step executes. The page's events arrive in
between (``receive``): each is mapped onto the server's clock, sent to the worker at once, in
order with the steps, committed, and only then acknowledged.

If the page goes away the steps wait (the episode is paused) until it comes back; after the
grace period the task ends and the run resumes later from its last checkpoint.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import statistics
from collections import deque
from typing import TYPE_CHECKING, Any

from envs import study_info
from server.db.engine import StorageError
from server.live import store
from server.live.agent_host import HostSpec
from server.live.protocol import (
    Ack,
    ActionButton,
    AnyBrowserMessage,
    Countdown,
    EpisodeEnd,
    ErrorMessage,
    Finish,
    FrameHeader,
    Hello,
    InteractionMessage,
    Pong,
    Reset,
    RunEnd,
    RunStart,
    Shown,
    TrainingEnd,
    Welcome,
    encode_frame,
)
from server.live.scheduler import DeadlineSchedule, lateness_summary
from server.live.screen import Screen
from server.live.workers import WorkerError

if TYPE_CHECKING:
    from server.live.connection import Connection
    from server.live.hub import LiveHub
    from server.live.workers import Worker

log = logging.getLogger(__name__)

RELOAD = "the training stopped because of a server error; reload the page to resume"
WORKER_FAILED = (
    "the process that ran your training stopped unexpectedly; reload the page to resume "
    "from the last finished episode"
)

ACK_WAIT = 1.0
"""Seconds an episode's end waits for the page to report its last frames."""


def refusal_code(reason: str | None) -> str:
    """The error code of an interaction the episode refused, from its reason."""
    reason = reason or ""
    if "interaction limit" in reason:
        return "interaction_limit"
    if "episode is over" in reason:
        return "not_running"
    if "vetoed" in reason:
        return "stale_step"
    return "refused"


def episode_kinds(condition: store.LiveCondition) -> tuple[str, ...]:
    """The kinds an ``Episode`` takes besides the veto, which it adds from ``veto`` itself."""
    return tuple(k for k in condition.kinds if k != "veto")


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


class EpisodeState:
    """The running episode as the event loop knows it."""

    def __init__(self, run_id: int, episode_id: int, index: int, number: int) -> None:
        self.run_id = run_id
        self.episode_id = episode_id
        self.index = index
        self.number = number
        self.step = 0
        self.running = False
        self.screen = Screen()
        self.rows: set[int] = set()
        """Steps whose rows are queued for the writer."""
        self.due: dict[int, float] = {}
        self.pauses = 0
        self.rate_limited = 0
        self.lateness: dict[str, float | None] = {}
        self.reanchors = 0


class LiveSession:
    """The live training of one participant in one condition."""

    viewers: frozenset[Viewer] = frozenset()
    """The researchers' live views; replaced, never changed in place, so a send iterates a
    snapshot while views come and go."""
    _last_frame: bytes | None = None
    """The frame message sent last, for a live view that starts between two frames."""

    def __init__(self, hub: LiveHub, participant: store.LiveParticipant) -> None:
        self.hub = hub
        self.participant = participant
        self.condition = participant.condition
        self.info = study_info(self.condition.env)
        self.key = f"participant-{participant.id}"
        self.connection: Connection | None = None
        self.task: asyncio.Task[None] | None = None
        self.worker: Worker | None = None
        self.plan: store.RunPlan | None = None
        self.episode: EpisodeState | None = None
        self.seq = 0
        self._connected = asyncio.Event()
        self._wake = asyncio.Event()
        self._command: str | None = None
        self._grace: asyncio.TimerHandle | None = None
        self._resent: list[Any] = []
        """Messages that describe the current phase, sent again to a returning page."""
        self._credit_starts: list[tuple[int, float]] = []
        self._latency: deque[float] = deque(maxlen=16)
        self._seen: set[str] = set()
        self._recent: deque[EpisodeState] = deque(maxlen=3)
        """The current episode and the ones just before it, whose frames may still be
        referred to by events in flight."""
        self._tasks: set[asyncio.Task[Any]] = set()
        self._all_reported = asyncio.Event()

    # -- the page comes and goes ---------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """True while a page is attached."""
        return self.connection is not None and self.connection.open

    def welcome(self, resumed: bool) -> Welcome:
        """What a page needs to know about the condition."""
        c = self.condition
        return Welcome(
            participant=self.participant.code,
            env=c.env,
            title=self.info.title,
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
                for i, a in enumerate(self.info.actions)
            ),
            feedback_keys=self.info.feedback_keys,
            step_wait_ms=round(c.step_wait * 1000),
            interaction_limit=c.interaction_limit,
            episodes=c.episodes,
            runs=c.runs,
            familiarization=c.familiarization,
            resettable=c.resettable,
            stoppable=c.stoppable,
            resumed=resumed,
            t=self.hub.clock.now() * 1000.0,
            playout_max_ms=c.playout_max_ms,
        )

    async def attach(self, conn: Connection, hello: Hello) -> None:
        """A page connected (or came back): tell it where the session stands."""
        resumed = self.task is not None
        await conn.send(self.welcome(resumed))
        for message in self._resent:
            await conn.send(message)
        previous, self.connection = self.connection, conn
        if previous is not None and previous is not conn:
            from server.live.connection import CLOSE_REPLACED

            self._interrupted()  # the old page went without the server seeing it go
            await previous.send(ErrorMessage(code="replaced", message="another page took over"))
            await previous.close(CLOSE_REPLACED, "replaced")
        if self._grace is not None:
            self._grace.cancel()
            self._grace = None
        self._connected.set()
        self._wake.set()

    def detach(self, conn: Connection) -> None:
        """The page went away; the steps wait for it during the grace period."""
        if self.connection is not conn:
            return
        self.connection = None
        self._interrupted()
        self._connected.clear()
        self._wake.set()
        if self.task is not None and not self.task.done():
            self._grace = asyncio.get_running_loop().call_later(
                self.hub.settings.grace_period, self.task.cancel
            )

    def grace_left(self, loop_time: float) -> float | None:
        """Seconds until a session whose page went away gives up on it (None: not waiting)."""
        handle = self._grace
        return None if handle is None else max(0.0, handle.when() - loop_time)

    def rate_limited(self) -> None:
        """The page's connection refused an event over the rate limit (counted in the episode)."""
        if self.episode is not None and self.episode.running:
            self.episode.rate_limited += 1

    def _interrupted(self) -> None:
        """The page went away in the middle of an episode (counted even when another page
        takes over before the steps noticed)."""
        if self.episode is not None and self.episode.running:
            self.episode.pauses += 1

    async def _wait_connected(self) -> Connection:
        """The attached page, once its clock is synced; waits while there is none."""
        while True:
            await self._connected.wait()
            conn = self.connection
            if conn is None or not conn.open:
                # A socket that failed counts as gone until a page attaches again.
                self._connected.clear()
                continue
            await conn.wait_synced()
            if conn is self.connection and conn.open:
                return conn

    def _post(self, message: Any) -> None:
        if self.connected:
            self.connection.post(message)

    async def _send(self, message: Any) -> None:
        self._mirror(message)
        if self.connected:
            await self.connection.send(message)

    # -- the runs --------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the session's task."""
        self.task = asyncio.create_task(self._main(), name=self.key)

    async def _main(self) -> None:
        db = self.hub.db
        try:
            await self._wait_connected()
            while plan := await db.run(store.next_run, self.participant.id, self.condition):
                await self._play_run(plan)
            page = await db.run(store.finish_training, self.participant.id, self.participant.page)
            self._resent = []
            await self._send(TrainingEnd(page=page))
        except WorkerError as err:
            log.error("session %s lost its worker: %s", self.key, err)
            await self._stopped("worker_failed", WORKER_FAILED)
        except StorageError as err:
            log.error("session %s could not store its training: %s", self.key, err)
            await self._stopped(err.code, f"{err.message}; {RELOAD}", tell_first=True)
        except Exception:
            log.exception("session %s failed", self.key)
            await self._stopped("server_error", RELOAD)
        finally:
            self.hub.pool.release(self.key)
            self.hub.forget(self)

    async def _stopped(self, code: str, message: str, tell_first: bool = False) -> None:
        """The session cannot go on: its run is marked interrupted and the page is told why
        (first, when the database is the trouble and marking the run may take long)."""
        if tell_first:
            await self._send(ErrorMessage(code=code, message=message))
        if self.plan is not None:
            try:
                await self.hub.db.run(store.interrupt_run, self.plan.run_id, self.hub.clock.now())
            except Exception:
                log.exception("session %s: its run could not be marked interrupted", self.key)
        if not tell_first:
            await self._send(ErrorMessage(code=code, message=message))

    @property
    def events_in_flight(self) -> set[asyncio.Task[Any]]:
        """The tasks still committing (then acknowledging) events the page sent."""
        return self._tasks

    def _call(self, op: str, **kwargs: Any) -> asyncio.Future[Any]:
        return self.worker.call(op, self.key, **kwargs)

    async def _executed(self, ep: EpisodeState, request: asyncio.Future[Any]) -> dict[str, Any]:
        """The worker's answer to a step it executes; the step's row is queued even if the
        session is stopped while the worker answers, so no executed step goes unrecorded."""
        try:
            result = await asyncio.shield(request)
        except asyncio.CancelledError:
            with contextlib.suppress(WorkerError):
                self._queue_step(ep, (await request)["step"])
            raise
        self._queue_step(ep, result["step"])
        return result

    async def _play_run(self, plan: store.RunPlan) -> None:
        c = self.condition
        self.plan = plan
        familiarization = plan.kind == "familiarization"
        self.worker = await self.hub.pool.assign(self.key)
        self._seen = set(await self.hub.db.run(store.run_event_ids, plan.run_id))
        await self._call(
            "open",
            spec=HostSpec(
                env=c.env,
                algorithm=c.algorithm,
                overrides=c.hyperparameters,
                seed=plan.seed,
                episodes=plan.episodes,
                kinds=episode_kinds(c),
                interaction_limit=c.interaction_limit,
                veto=c.veto,
                max_steps=store.FAMILIARIZATION_MAX_STEPS if familiarization else None,
                checkpoint=plan.checkpoint,
                pipeline=self.hub.settings.frame_pipeline,
            ),
        )
        run_start = RunStart(
            phase=plan.kind,
            run=plan.number,
            runs=c.runs,
            episodes=plan.episodes,
            episodes_done=plan.episodes_done,
        )
        self._resent = [run_start]
        await self._send(run_start)
        done, index, finished = plan.episodes_done, plan.episode_index, False
        while done < plan.episodes:
            await self._countdown(done + 1)
            seed = (plan.seed + 7919 * index) % 2**31
            end = await self._play_episode(index, done + 1, seed)
            index += 1
            if familiarization:
                reached = (
                    end["success"] if self.info.has_success else end["outcome"] == "terminated"
                )
                if end["outcome"] == "finished" or reached:
                    done = 1
            elif end["outcome"] == "finished":
                finished = True
            else:
                done += 1
                agent = await self._call("save")
                await self.hub.db.run(
                    store.save_checkpoint, plan.run_id, "episode", done, index, agent
                )
            if finished:
                break
        if not familiarization:
            agent = await self._call("save")
            await self.hub.db.run(store.save_checkpoint, plan.run_id, "run", done, index, agent)
        status = "finished_early" if finished else "completed"
        await self.hub.db.run(store.end_run, plan.run_id, status, {"episodes_done": done})
        self.hub.run_ended()
        more = familiarization or plan.number < c.runs
        self._resent = []
        await self._send(
            RunEnd(
                phase=plan.kind,
                run=plan.number,
                runs=c.runs,
                episodes_done=done,
                finished_early=finished,
                more=more,
            )
        )

    async def _countdown(self, number: int) -> None:
        seconds = self.condition.countdown
        ends = self.hub.clock.now() + seconds
        message = Countdown(seconds=seconds, ends_at=ends * 1000.0, episode=number)
        self._resent = self._resent[:1] + [message]
        await self._send(message)
        await asyncio.sleep(seconds)
        self._resent = self._resent[:1]

    # -- one episode -------------------------------------------------------------------------------

    async def _play_episode(self, index: int, number: int, seed: int) -> dict[str, Any]:
        clock, db, plan = self.hub.clock, self.hub.db, self.plan
        episode_id = await db.run(
            store.start_episode, plan.run_id, index, number, seed, clock.now()
        )
        conn = await self._wait_connected()
        ep = self.episode = EpisodeState(plan.run_id, episode_id, index, number)
        self._recent.append(ep)
        self._credit_starts = []
        self._command = None
        t = clock.now()
        frame = await self._call("start", seed=seed, t=t, t_show=t + self._display_latency())
        schedule = DeadlineSchedule(self.condition.step_wait, anchor=t)
        ep.running = True
        schedule.sent(0, await self._send_frame(ep, frame, first=True, due=schedule.due(0)))
        end: dict[str, Any] | None = None
        while end is None:
            command = await self._sleep_until(schedule.due(ep.step + 1))
            if command in ("reset", "finish"):
                ep.running = False
                end = await self._call(
                    "abort", outcome="reset" if command == "reset" else "finished"
                )
                break
            if command == "paused":
                conn = await self._wait_connected()
                t = clock.now()
                frame = await self._call("reshow", t_show=t + self._display_latency())
                schedule.reanchor(ep.step, t)
                await self._send_frame(ep, frame, first=False, due=t)
                continue
            t = clock.now()
            result = await self._executed(
                ep,
                self._call(
                    "advance",
                    shown=self._take_credit_starts(),
                    t=t,
                    t_show=t + self._display_latency(),
                ),
            )
            if "end" in result:
                ep.running = False
                end = result["end"]
                break
            ep.step += 1
            sent = await self._send_frame(
                ep, result["frame"], first=True, due=schedule.due(ep.step)
            )
            # More than a step behind (an overloaded machine): the pace slips rather than
            # catching up in a burst of frames the participant could not follow.
            schedule.sent(ep.step, sent)
        ep.lateness = {
            k: None if math.isnan(v) else v for k, v in lateness_summary(schedule.lateness).items()
        }
        ep.reanchors = schedule.reanchors
        await self._finish_episode(ep, end, conn)
        return end

    async def _sleep_until(self, deadline: float) -> str | None:
        """Wait for ``deadline``; returns early with a command (reset, finish) or "paused"."""
        loop = asyncio.get_running_loop()
        while True:
            if self._command is not None:
                command, self._command = self._command, None
                return command
            if not self.connected:
                return "paused"
            delay = deadline - self.hub.clock.now()
            if delay <= 0:
                return None
            self._wake.clear()
            timer = loop.call_later(delay, self._wake.set)
            await self._wake.wait()
            timer.cancel()

    async def _send_frame(
        self, ep: EpisodeState, frame: dict[str, Any], first: bool, due: float
    ) -> float:
        """Send a frame of ``ep``; returns when it went out."""
        self.seq += 1
        plan = self.plan
        t = self.hub.clock.now()
        header = FrameHeader(
            seq=self.seq,
            phase=plan.kind,
            run=plan.number,
            runs=self.condition.runs,
            episode=ep.number,
            episodes=plan.episodes,
            step=frame["step"],
            planned=frame["planned"],
            overlay=frame["overlay"],
            interactions_left=frame["interactions_left"],
            observation=tuple(frame["observation"]),
            t=t * 1000.0,
        )
        ep.screen.sent_frame(self.seq, frame["step"], first, t)
        if first:
            ep.due[frame["step"]] = due
        data = self._last_frame = encode_frame(header, frame["png"])
        self._mirror(data)
        if self.connected:
            await self.connection.send_bytes(data)
        return t

    # -- researchers watching ----------------------------------------------------------------------

    def add_viewer(self, size: int = VIEWER_QUEUE) -> Viewer:
        """A read-only live view: the condition, the current phase and frame, then what follows."""
        viewer = Viewer(size)
        viewer.offer(self.welcome(resumed=self.task is not None).model_dump_json())
        for message in self._resent:
            viewer.offer(message.model_dump_json())
        if self.episode is not None and self._last_frame is not None:
            viewer.offer(self._last_frame)
        self.viewers = self.viewers | {viewer}
        return viewer

    def remove_viewer(self, viewer: Viewer) -> None:
        """The live view went away."""
        self.viewers = self.viewers - {viewer}

    def _mirror(self, message: Any) -> None:
        """Hand a message the page is sent (a model, or frame bytes) to every live view."""
        if not self.viewers:
            return
        data = message if isinstance(message, bytes) else message.model_dump_json()
        for viewer in self.viewers:
            viewer.offer(data)

    def _queue_step(self, ep: EpisodeState, step: dict[str, Any]) -> None:
        index = step["index"]
        first = ep.screen.first_frame(index)
        row = {
            "episode_id": ep.episode_id,
            **step,
            "frame_seq": first.seq if first else None,
            "t_due": ep.due.get(index, step["t_planned"]),
            "t_sent": first.t_sent if first else step["t_planned"],
            "t_shown": first.t_shown if first else None,
            "t_shown_browser": first.t_browser if first else None,
        }
        ep.rows.add(index)
        self.hub.writer.add(row)

    async def _finish_episode(
        self, ep: EpisodeState, end: dict[str, Any], conn: Connection
    ) -> None:
        plan = self.plan
        counted = plan.kind == "training" and end["outcome"] != "finished"
        await self._send(
            EpisodeEnd(
                phase=plan.kind,
                run=plan.number,
                episode=ep.number,
                episodes=plan.episodes,
                outcome=end["outcome"],
                ret=end["ret"],
                steps=end["steps"],
                success=end["success"],
                counted=counted,
            )
        )
        if not ep.screen.all_reported and self.connected:
            self._all_reported.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._all_reported.wait(), ACK_WAIT)
        dropped_late = ep.screen.close()
        self.episode = None
        await self.hub.writer.flush()
        counts = end["counts"]
        screen = ep.screen
        await self.hub.db.run(
            store.end_episode,
            ep.episode_id,
            {
                "outcome": end["outcome"],
                "ret": end["ret"],
                "steps": end["steps"],
                "success": end["success"],
                "reset": end["outcome"] == "reset",
                "finished_early": end["outcome"] == "finished",
                "counted": counted,
                "feedback": counts.get("feedback", 0),
                "advice": counts.get("advice", 0),
                "vetoes": counts.get("veto", 0),
                "refused": counts.get("refused", 0),
                "pauses": ep.pauses,
                "rate_limited": ep.rate_limited,
                "frames_sent": screen.sent,
                "frames_shown": screen.shown,
                "frames_dropped": screen.dropped,
                "lateness_p50": ep.lateness["p50"],
                "lateness_p99": ep.lateness["p99"],
                "lateness_max": ep.lateness["max"],
                "reanchors": ep.reanchors,
                "t_ended": self.hub.clock.now(),
            },
        )
        await self.hub.db.run(
            store.add_frames,
            self.participant.id,
            plan.run_id,
            screen.sent,
            screen.shown,
            screen.dropped,
        )
        sync = conn.sync
        if sync.synced:
            await self.hub.db.run(
                store.record_clock,
                plan.run_id,
                {
                    "clock_offset": sync.offset(),
                    "rtt_min": sync.rtt_min,
                    "clock_drift_ppm": sync.drift_ppm,
                },
            )
        if dropped_late:
            log.info(
                "%s: %d frames of episode %d were never reported", self.key, dropped_late, ep.index
            )

    def _display_latency(self) -> float:
        """Seconds from sending a frame to its painting, by the recent frames."""
        return statistics.median(self._latency) if self._latency else 0.0

    def _take_credit_starts(self) -> list[tuple[int, float]]:
        starts, self._credit_starts = self._credit_starts, []
        return starts

    # -- what the page sends -----------------------------------------------------------------------

    def receive(self, message: AnyBrowserMessage, received: float, conn: Connection) -> None:
        """Handle one message from the page, stamped with its arrival time."""
        if conn is not self.connection:
            return
        if isinstance(message, Pong):
            conn.pong(message, received)
        elif isinstance(message, Shown):
            self._on_shown(message, received, conn)
        elif isinstance(message, Reset | Finish):
            self._on_control(message, received, conn)
        elif isinstance(message, Hello):
            again = ErrorMessage(code="bad_message", message="hello was sent already")
            conn.refuse(again, received)
        else:
            self._on_interaction(message, received, conn)

    def _time_refusal(
        self, what: str, t_server: float, sent: float | None, received: float, ref: str | None
    ) -> ErrorMessage | None:
        """``bad_time`` if ``what`` happened, by the page's clock mapped onto the server's,
        after it arrived or before the frame it names was ``sent`` (give or take the clock
        estimate's error, ``ws_time_tolerance``); None if its time is possible."""
        slack = self.hub.settings.ws_time_tolerance
        if t_server > received + slack:
            off, when = t_server - received, "after it arrived"
        elif sent is not None and t_server < sent - slack:
            off, when = sent - t_server, "before its frame was sent"
        else:
            return None
        return ErrorMessage(
            code="bad_time", ref=ref, message=f"{what} is stamped {off:.3f} s {when}"
        )

    def _on_shown(self, message: Shown, received: float, conn: Connection) -> None:
        ep = self.episode
        if message.seq > self.seq:
            conn.refuse(
                ErrorMessage(code="unknown_frame", message=f"frame {message.seq} was never sent"),
                received,
            )
            return
        if ep is None or message.seq not in ep.screen.frames:
            return  # a late report of an earlier episode's frame
        t_browser = message.t / 1000.0
        t_shown, _ = conn.to_server(t_browser, received)
        frame = ep.screen.frames[message.seq]
        refusal = self._time_refusal("the paint", t_shown, frame.t_sent, received, None)
        if refusal is not None:
            conn.refuse(refusal, received)
            return
        starts = ep.screen.painted(message.seq, t_shown, t_browser)
        if frame.t_shown is not None:
            self._latency.append(frame.t_shown - frame.t_sent)
        for step, t in starts:
            self._credit_starts.append((step, t))
            first = ep.screen.first_frame(step)
            if first is frame and step in ep.rows:
                self.hub.writer.shown(ep.episode_id, step, t, t_browser)
        if ep.screen.all_reported:
            self._all_reported.set()

    def _on_control(self, message: Reset | Finish, received: float, conn: Connection) -> None:
        c, ep = self.condition, self.episode
        familiarization = self.plan is not None and self.plan.kind == "familiarization"
        if isinstance(message, Reset) and not c.resettable:
            refusal = ErrorMessage(code="not_allowed", message="this condition has no reset")
        elif isinstance(message, Finish) and not (c.stoppable or familiarization):
            refusal = ErrorMessage(
                code="not_allowed", message="this condition cannot be finished early"
            )
        elif ep is None or not ep.running:
            refusal = ErrorMessage(code="not_running", message="no episode is running")
        else:
            self._command = "reset" if isinstance(message, Reset) else "finish"
            self._wake.set()
            return
        conn.refuse(refusal, received)

    def _on_interaction(
        self, message: InteractionMessage, received: float, conn: Connection
    ) -> None:
        c, ref = self.condition, message.id
        if message.type not in c.kinds:
            takes = " and ".join(c.kinds)
            conn.refuse(
                ErrorMessage(
                    code="wrong_kind",
                    ref=ref,
                    message=f"this condition takes {takes}, not {message.type}",
                ),
                received,
            )
            return
        if message.type == "advice" and message.action >= len(self.info.actions):
            names = ", ".join(f"{i} ({a.name})" for i, a in enumerate(self.info.actions))
            conn.refuse(
                ErrorMessage(
                    code="bad_action",
                    ref=ref,
                    message=f"action {message.action} does not exist; the actions are {names}",
                ),
                received,
            )
            return
        if message.id in self._seen:
            conn.refuse(
                ErrorMessage(
                    code="duplicate", ref=ref, message=f"event {message.id!r} was received before"
                ),
                received,
            )
            return
        if message.frame is not None and message.frame > self.seq:
            conn.refuse(
                ErrorMessage(
                    code="unknown_frame", ref=ref, message=f"frame {message.frame} was never sent"
                ),
                received,
            )
            return
        ep = self._episode_of(message.frame)
        if ep is None:
            code, text = (
                ("not_running", "no episode is running")
                if message.frame is None
                else ("stale_frame", f"frame {message.frame} is not of a recent episode")
            )
            conn.refuse(ErrorMessage(code=code, message=text, ref=ref), received)
            return
        t_browser = message.t / 1000.0
        t_server, offset = conn.to_server(t_browser, received)
        frames = ep.screen.frames
        named = message.frame if message.frame is not None else next(iter(frames), None)
        sent = None if named is None else frames[named].t_sent
        refusal = self._time_refusal(f"the {message.type}", t_server, sent, received, ref)
        if refusal is not None:
            conn.refuse(refusal, received)
            return
        self._seen.add(message.id)
        if message.frame is not None:
            step = ep.screen.frames[message.frame].step
        else:
            on_screen = ep.screen.step_at(t_server)
            step = ep.step if on_screen is None else on_screen
        value = message.value if message.type == "feedback" else None
        action = message.action if message.type == "advice" else None
        row = {
            "run_id": ep.run_id,
            "episode_id": ep.episode_id,
            "client_id": message.id,
            "kind": message.type,
            "value": value,
            "action": action,
            "step": step,
            "frame_seq": message.frame,
            "t_browser": t_browser,
            "t_server": t_server,
            "t_received": received,
            "clock_offset": offset,
        }
        if ep is self.episode and ep.running:
            # Sent now, without awaiting: the worker sees events and steps in arrival order.
            # Steps not yet painted when the key was pressed start no earlier than the press.
            unseen = [(k, t_server) for k in ep.screen.unseen(message.frame)]
            future = self._call(
                "interact",
                shown=self._take_credit_starts() + unseen,
                kind=message.type,
                time=t_server,
                step=step,
                value=value,
                action=action,
            )
        else:  # pressed on an episode's last frame, or during the countdown after it
            future = asyncio.get_running_loop().create_future()
            future.set_result(
                {
                    "accepted": False,
                    "reason": "the episode is over",
                    "credited": [],
                    "planned": None,
                    "interactions_left": None,
                    "current": ep.step,
                }
            )
        task = asyncio.create_task(self._complete(ep, future, row, conn))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _episode_of(self, seq: int | None) -> EpisodeState | None:
        """The recent episode that sent frame ``seq`` (None: the one on screen now)."""
        if seq is None:
            return self._recent[-1] if self._recent else None
        for ep in reversed(self._recent):
            if seq in ep.screen.frames:
                return ep
        return None

    async def _complete(
        self, ep: EpisodeState, future: asyncio.Future[Any], row: dict[str, Any], conn: Connection
    ) -> None:
        """Commit an event the worker has taken, then acknowledge (or refuse) it."""
        try:
            result = await future
        except WorkerError as err:
            await conn.send(
                ErrorMessage(
                    code="server_error",
                    ref=row["client_id"],
                    message=f"the event could not be applied: {err}",
                )
            )
            return
        if "frame" in result and self.episode is ep and ep.step == result["current"]:
            await self._send_frame(ep, result["frame"], first=False, due=self.hub.clock.now())
        row.update(
            accepted=result["accepted"],
            reason=result["reason"],
            credited=[list(p) for p in result["credited"]],
            planned_after=result["planned"],
        )
        await self._store_event(row, conn)
        if result["accepted"]:
            await conn.send(
                Ack(
                    id=row["client_id"],
                    kind=row["kind"],
                    step=row["step"],
                    interactions_left=result["interactions_left"],
                    credited=tuple((s, w) for s, w in result["credited"]),
                    planned=result["planned"],
                )
            )
        else:
            await conn.send(
                ErrorMessage(
                    code=refusal_code(result["reason"]),
                    message=result["reason"],
                    ref=row["client_id"],
                )
            )

    async def _store_event(self, row: dict[str, Any], conn: Connection) -> None:
        """Commit an event's row. The worker has taken the event, so it is never dropped: while
        the database refuses, the page is told once and the row is tried again every writer
        interval; the acknowledgement follows the commit."""
        told = False
        while True:
            try:
                await self.hub.db.run(store.add_interaction, row)
                return
            except StorageError as err:
                if not told:
                    told = True
                    log.error("%s: event %r not stored yet: %s", self.key, row["client_id"], err)
                    await conn.send(
                        ErrorMessage(
                            code=err.code,
                            ref=row["client_id"],
                            message=f"{err.message}; the event is kept and acknowledged once "
                            "it is stored",
                        )
                    )
            await asyncio.sleep(self.hub.settings.writer_interval)
