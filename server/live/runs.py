"""The runs and episodes of a live session, played on a deadline schedule.

``RunLoop`` plays the familiarization and the training runs of the condition: each episode's
steps follow absolute deadlines (``server.live.scheduler``), a countdown comes between
episodes, and a checkpoint is stored after every counted episode and at the run's end. The
worker executes each step when the loop says so; a page that goes away pauses the steps until
it is back.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import TYPE_CHECKING, Protocol

from pydantic import BaseModel

from server.live import store
from server.live.intake import Intake
from server.live.protocol import Countdown, EpisodeEnd, FrameHeader, RunEnd, RunStart, encode_frame
from server.live.queries import QueryDesk
from server.live.recorder import Recorder
from server.live.scheduler import DeadlineSchedule, lateness_summary
from server.live.status import EpisodeState, RunPlan, SessionState
from server.live.worker_api import Advanced, EpisodeSummary, Frame, RunHandle, RunSpec
from server.live.workers import WorkerError

if TYPE_CHECKING:
    from server.live.connection import Connection
    from server.live.services import LiveServices

ACK_WAIT = 1.0
"""Seconds an episode's end waits for the page to report its last frames and for the events
pressed on its last frame to arrive."""
LATE_MARGIN = 0.05
"""Seconds added to two round trips for the events pressed on an episode's last frame."""


class Page(Protocol):
    """What the run loop needs of its session: the page, and what a returning page is sent."""

    key: str
    resent: list[BaseModel]
    connection: Connection | None

    @property
    def connected(self) -> bool: ...

    @property
    def watched(self) -> bool: ...

    async def wait_connected(self) -> Connection: ...

    async def send(self, message: BaseModel) -> None: ...

    async def send_frame(self, data: bytes) -> None: ...

    def log_unreported(self, frames: int, episode: int) -> None: ...


class RunLoop:
    """Plays a session's runs on the page its session keeps attached."""

    def __init__(
        self,
        session: Page,
        state: SessionState,
        services: LiveServices,
        intake: Intake,
        recorder: Recorder,
        queries: QueryDesk | None = None,
    ) -> None:
        self.session = session
        self.state = state
        self.services = services
        self.intake = intake
        self.recorder = recorder
        self.queries = queries
        self._command: str | None = None
        self._last_episode: int | None = None
        self._wake = asyncio.Event()

    def command(self, name: str) -> None:
        """A reset or finish from the page: the episode ends before its next step."""
        self._command = name
        self._wake.set()

    def wake(self) -> None:
        """The page came or went: a waiting step looks again."""
        self._wake.set()

    async def play(self, plan: RunPlan) -> None:
        """Play one run to its end (or until the participant finishes it)."""
        c, services, session = self.state.condition, self.services, self.session
        self.state.plan = plan
        worker = await services.pool.assign(session.key)
        run = self.state.run = RunHandle(worker, session.key)
        self.intake.new_run(await services.db.run(store.run_event_ids, plan.run_id))
        asked = 0
        if self.queries is not None and self.queries.active and not plan.familiarization:
            asked, answered = await services.db.run(store.run_queries, plan.run_id)
            self.queries.new_run(answered)
        spec = RunSpec(
            condition=c,
            seed=plan.seed,
            episodes=plan.episodes,
            familiarization=plan.familiarization,
            checkpoint=plan.checkpoint,
            pipeline=services.settings.frame_pipeline,
            queries_asked=asked,
        )
        await run.open(spec)
        run_start = RunStart(
            phase=plan.kind,
            run=plan.number,
            runs=c.runs,
            episodes=plan.episodes,
            episodes_done=plan.episodes_done,
        )
        session.resent = [run_start]
        await session.send(run_start)
        done, index, finished = plan.episodes_done, plan.episode_index, False
        while done < plan.episodes and not finished:
            await self._countdown(done + 1)
            seed = (plan.seed + 7919 * index) % 2**31
            end = await self._episode(plan, run, index, done + 1, seed)
            index += 1
            if plan.familiarization:
                if c.understood(end.outcome, end.success):
                    done = 1
            elif end.outcome == "finished":
                finished = True
            else:
                done += 1
                agent = await run.save()
                await services.db.run(
                    store.save_checkpoint, plan.run_id, "episode", done, index, agent
                )
                if self.queries is not None and done < plan.episodes:  # none after the last
                    await self.queries.ask(plan, run, self._last_episode)
        if self.queries is not None:
            await self.queries.close_run(run)
        if not plan.familiarization:
            agent = await run.save()
            await services.db.run(store.save_checkpoint, plan.run_id, "run", done, index, agent)
        status = "finished_early" if finished else "completed"
        await services.db.run(store.end_run, plan.run_id, status, {"episodes_done": done})
        services.run_ended()
        session.resent = []
        await session.send(
            RunEnd(
                phase=plan.kind,
                run=plan.number,
                runs=c.runs,
                episodes_done=done,
                finished_early=finished,
                more=plan.familiarization or plan.number < c.runs,
            )
        )

    async def _countdown(self, number: int) -> None:
        seconds, session = self.state.condition.countdown, self.session
        ends = self.services.clock.now() + seconds
        message = Countdown(seconds=seconds, ends_at=ends * 1000.0, episode=number)
        session.resent = session.resent[:1] + [message]
        await session.send(message)
        await asyncio.sleep(seconds)
        session.resent = session.resent[:1]

    async def _episode(
        self, plan: RunPlan, run: RunHandle, index: int, number: int, seed: int
    ) -> EpisodeSummary:
        clock, db, session = self.services.clock, self.services.db, self.session
        episode_id = await db.run(
            store.start_episode, plan.run_id, index, number, seed, clock.now()
        )
        await session.wait_connected()
        ep = EpisodeState(plan.run_id, episode_id, index, number)
        self.state.begin(ep)
        self._command = None
        t = clock.now()
        frame = await run.start(seed, t, t + self.intake.display_latency(), index)
        schedule = DeadlineSchedule(self.state.condition.step_wait, anchor=t)
        ep.running = True
        schedule.sent(0, await self.send_frame(ep, frame, first=True, due=schedule.due(0)))
        while True:
            command = await self._sleep_until(schedule.due(ep.step + 1))
            if command in ("reset", "finish"):
                ep.running = False
                end = await run.abort("reset" if command == "reset" else "finished")
                break
            if command == "paused":
                await session.wait_connected()
                t = clock.now()
                frame = await run.reshow(t + self.intake.display_latency())
                schedule.reanchor(ep.step, t)
                await self.send_frame(ep, frame, first=False, due=t)
                continue
            t = clock.now()
            request = run.advance(self.intake.take_paints(), t, t + self.intake.display_latency())
            result = await self._executed(ep, request)
            if result.end is not None:
                ep.running = False
                end = result.end
                break
            ep.step += 1
            sent = await self.send_frame(ep, result.frame, first=True, due=schedule.due(ep.step))
            # More than a step behind (an overloaded machine): the pace slips rather than
            # catching up in a burst of frames the participant could not follow.
            schedule.sent(ep.step, sent)
        ep.t_end = clock.now()
        ep.late_open = end.outcome in ("terminated", "truncated")
        page = session.connection if session.connected else None
        rtt = (page.sync.recent_rtt if page is not None else None) or 0.0
        # A page learns of the end about half a round trip after it: what it pressed until then
        # was pressed on the last step.
        ep.late_reach = rtt / 2 + LATE_MARGIN
        ep.lateness = {
            k: None if math.isnan(v) else v for k, v in lateness_summary(schedule.lateness).items()
        }
        ep.reanchors = schedule.reanchors
        return await self._finish(plan, run, ep, end)

    async def _executed(self, ep: EpisodeState, request: asyncio.Future[Advanced]) -> Advanced:
        """The worker's answer to a step it executes; the step's row is queued even if the
        session is stopped while the worker answers, so no executed step goes unrecorded."""
        try:
            result = await asyncio.shield(request)
        except asyncio.CancelledError:
            with contextlib.suppress(WorkerError):
                self.recorder.step(ep, (await request).step)
            raise
        self.recorder.step(ep, result.step)
        return result

    async def _sleep_until(self, deadline: float) -> str | None:
        """Wait for ``deadline``; returns early with a command (reset, finish) or "paused"."""
        loop = asyncio.get_running_loop()
        while True:
            if self._command is not None:
                command, self._command = self._command, None
                return command
            if not self.session.watched:
                return "paused"
            delay = deadline - self.services.clock.now()
            if delay <= 0:
                return None
            self._wake.clear()
            timer = loop.call_later(delay, self._wake.set)
            await self._wake.wait()
            timer.cancel()

    async def send_frame(self, ep: EpisodeState, frame: Frame, first: bool, due: float) -> float:
        """Send a frame of ``ep``; returns when it went out."""
        seq, plan = self.state.next_seq(), self.state.plan
        t = self.services.clock.now()
        header = FrameHeader(
            seq=seq,
            phase=plan.kind,
            run=plan.number,
            runs=self.state.condition.runs,
            episode=ep.number,
            episodes=plan.episodes,
            step=frame.step,
            planned=frame.planned,
            overlay=frame.overlay,
            interactions_left=frame.interactions_left,
            observation=frame.observation,
            t=t * 1000.0,
        )
        ep.screen.sent_frame(seq, frame.step, first, t)
        if first:
            ep.due[frame.step] = due
            if self.queries is not None:
                self.queries.keep_png(ep.index, seq, frame.png)
        await self.session.send_frame(encode_frame(header, frame.png))
        return t

    async def replan(self, ep: EpisodeState, frame: Frame) -> None:
        """The current step again, with the plan an event changed."""
        await self.send_frame(ep, frame, first=False, due=self.services.clock.now())

    async def _finish(
        self, plan: RunPlan, run: RunHandle, ep: EpisodeState, end: EpisodeSummary
    ) -> EpisodeSummary:
        """Tell the page, wait for its last reports and late events, and store the end."""
        session, clock = self.session, self.services.clock
        counted = plan.kind == "training" and end.outcome != "finished"
        await session.send(
            EpisodeEnd(
                phase=plan.kind,
                run=plan.number,
                episode=ep.number,
                episodes=plan.episodes,
                outcome=end.outcome,
                ret=end.ret,
                steps=end.steps,
                success=end.success,
                counted=counted,
            )
        )
        page = session.connection if session.connected else None
        if page is not None:
            # Events pressed on the last frame arrive within a round trip of this message.
            rtt = page.sync.recent_rtt or 0.0
            late_by = clock.now() + min(ACK_WAIT, 2 * rtt + LATE_MARGIN)
            if not ep.screen.all_reported:
                self.intake.all_reported.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.intake.all_reported.wait(), ACK_WAIT)
            if ep.late_open:
                await asyncio.sleep(max(0.0, late_by - clock.now()))
        if ep.late_open:
            ep.late_open = False
            end = await run.summary()  # the late events are counted in it
        if self.queries is not None:
            self.queries.episode_over(ep)
        self._last_episode = ep.episode_id
        dropped_late = ep.screen.close()
        self.state.episode = None
        sync = page.sync if page is not None else None
        await self.recorder.episode_end(plan, ep, end, counted, clock.now(), sync)
        if dropped_late:
            session.log_unreported(dropped_late, ep.index)
        return end
