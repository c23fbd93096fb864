"""Preference queries in a simulated run, and the human effort every episode costs.

``PreferenceRun`` drives an agent's :class:`~agents.preferences.queries.QuerySource` with a
simulated preference teacher on the run's virtual clock, as the live server drives it with a
participant: after each episode the episode's clips are recorded and, when due, queries are
shown; the clips play for ``clip_steps * step_wait`` seconds and the answer comes the teacher's
answer time later, while the next episode already runs. An answer is learned at the first
episode boundary after it arrives (training never waits for one); answers still on their way
when the run ends are not learned.

Human effort is counted per episode in the same units for every kind of input:
``inputs`` (accepted feedback and advice presses plus preference answers) and
``teacher_seconds``: a press costs ``PRESS_SECONDS``, a query the clips' length plus the time
to answer it.
"""

from __future__ import annotations

import heapq
from typing import Any

PRESS_SECONDS = 1.0
"""Teacher seconds of one feedback or advice press: the reaction window of 0.2-0.9 s (thesis
3.2.2) and the decision before it."""

EFFORT_COLUMNS = ["queries", "answers", "inputs", "teacher_seconds"]
"""The effort columns of every episode row."""


class PreferenceRun:
    """The preference queries of one simulated training run."""

    def __init__(self, source: Any, teacher: Any, env: Any, step_wait: float) -> None:
        self.source = source
        self.teacher = teacher
        self.env = env
        self.clip_seconds = source.settings.clip_steps * step_wait
        self._arriving: list[tuple[float, int, Any]] = []
        self.losses: list[float] = []

    def begin_episode(self, index: int) -> None:
        """Episode ``index`` starts (the teacher's budget is per episode)."""
        self.teacher.begin_episode(index)

    def after_episode(self, index: int, episode: Any, t: float) -> dict[str, float]:
        """Episode ``index`` ended at ``t``: learn what arrived, record it, ask if due.

        Returns the episode's preference effort: queries shown, answers learned from or stored
        (those that arrived during the episode), and their teacher seconds.
        """
        answers, seconds = 0, 0.0
        while self._arriving and self._arriving[0][0] <= t:
            _, query_id, reply = heapq.heappop(self._arriving)
            if reply.answer is None:
                self.source.withdraw(query_id)
                continue
            self.source.answer(query_id, reply.answer)
            answers += 1
        if self.source.needs_update:
            self.losses.append(self.source.update())
        self.source.record(index, episode)
        shown = 0
        if self.source.due(index):
            for query in self.source.next_queries():
                reply = self.teacher.answer(self.env, query)
                arrival = t + self.clip_seconds + reply.seconds
                heapq.heappush(self._arriving, (arrival, query.id, reply))
                shown += 1
                seconds += self.clip_seconds + (reply.seconds if reply.answer else 0.0)
        return {"queries": shown, "answers": answers, "query_seconds": seconds}


def preference_run(
    agent: Any, env_name: str, teacher_spec: Any, env: Any, step_wait: float, seed: int
) -> PreferenceRun | None:
    """The preference queries of a run of ``agent``, or None when it asks none."""
    from agents.preferences.queries import QuerySource
    from envs.teachers.preference_teachers import make_preference_teacher

    source = QuerySource.for_agent(agent, seed)
    if source is None:
        return None
    teacher = make_preference_teacher(
        teacher_spec.oracle or env_name, teacher_spec.preference, teacher_spec.human, seed
    )
    teacher.begin_run(seed)
    return PreferenceRun(source, teacher, env, step_wait)


def effort(row: dict[str, Any], preferences: dict[str, float] | None) -> dict[str, float]:
    """The effort columns of an episode row with its interaction counts."""
    presses = row["feedback_good"] + row["feedback_bad"]
    presses += sum(v for k, v in row.items() if k.startswith("advice_"))
    prefs = preferences or {"queries": 0, "answers": 0, "query_seconds": 0.0}
    return {
        "queries": prefs["queries"],
        "answers": prefs["answers"],
        "inputs": presses + prefs["answers"],
        "teacher_seconds": presses * PRESS_SECONDS + prefs["query_seconds"],
    }


def judged_teacher(teacher: Any, teacher_spec: Any, env_name: str, agent: Any) -> Any:
    """``teacher`` judging against the agent's policy when the spec says ``judge = "advantage"``."""
    if teacher is None or teacher_spec.judge != "advantage":
        return teacher
    from envs.teachers import make_oracle
    from envs.teachers.policy_dependent import PolicyDependentTeacher, agent_policy

    oracle = make_oracle(teacher_spec.oracle or env_name)
    return PolicyDependentTeacher(teacher, oracle, agent_policy(agent))
