"""The query source: the driver's one object for preference queries, live or simulated.

A driver (the simulator's runner, the live server's worker) holds one ``QuerySource`` per run
of an agent that learns from preferences. Between episodes it calls :meth:`QuerySource.record`
with the episode that ended and, when :meth:`QuerySource.due` says so, takes
:meth:`QuerySource.next_queries` and shows them (between episodes or during the next countdown,
as ``settings.when`` says). The episode loop goes on meanwhile; an answer arrives later, in any
episode, as an event: :meth:`QuerySource.answer` stores it, and :meth:`QuerySource.update`
trains the reward model on everything answered so far. Every method is plain and synchronous:
the live server's worker runs ``update`` off the event loop, like every other update, and the
agent's next step uses the new r̂. Nothing here reads a clock; times are the driver's.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.preferences.clips import Answer, Clip, Comparison, Query, episode_clips
from agents.preferences.learner import PreferenceQ, preference_learner
from agents.preferences.selection import candidate_pairs, select_pair


@dataclass
class QueryLog:
    """What a run asked and what came back, in order."""

    asked: list[Query] = field(default_factory=list)
    answered: list[Comparison] = field(default_factory=list)
    """Every answer, "can't tell" included."""


class QuerySource:
    """Chooses preference queries from recent episodes and learns r̂ from their answers."""

    def __init__(self, learner: PreferenceQ, seed: int | None = None) -> None:
        self.learner = learner
        self.settings = learner.settings
        self.rng = np.random.default_rng(seed)
        self._recent: deque[list[Clip]] = deque(maxlen=self.settings.recent)
        self.pending: dict[int, Query] = {}
        """Queries asked and not yet answered, by id."""
        self.log = QueryLog()
        self._next_id = 0
        self._untrained = 0

    @classmethod
    def for_agent(cls, agent: Any, seed: int | None = None) -> QuerySource | None:
        """The query source of ``agent``, or None when it learns from no preferences."""
        learner = preference_learner(agent)
        return None if learner is None else cls(learner, seed)

    # -- between episodes ----------------------------------------------------------------------

    def record_steps(
        self,
        episode: int,
        states: Sequence[Any],
        actions: Sequence[int],
        rewards: Sequence[float],
    ) -> None:
        """Keep the clips of episode ``episode``: its states (one more than its steps: the
        state after the last step too), executed actions and the env's rewards."""
        if len(states) != len(actions) + 1 or len(rewards) != len(actions):
            raise ValueError("record_steps needs one state more than actions and rewards")
        if not actions:
            return
        features = self.learner.reward_features
        phis = np.stack([features(s) for s in states[:-1]])
        self._recent.append(
            episode_clips(episode, phis, actions, rewards, states, self.settings.clip_steps)
        )

    def record(self, index: int, episode: Any) -> None:
        """Keep the clips of an ``agents.episode.Episode`` that ended; ``index`` counts episodes
        of the run from 0."""
        steps = episode.steps
        states = [s.state for s in steps] + [episode.view.state]
        self.record_steps(index, states, [s.executed for s in steps], [s.reward for s in steps])

    @property
    def asked(self) -> int:
        """Queries asked in this run."""
        return len(self.log.asked)

    @property
    def budget_left(self) -> int | None:
        """Queries the run may still ask (None: unlimited)."""
        budget = self.settings.budget
        return None if budget is None else max(budget - self.asked, 0)

    def due(self, index: int) -> bool:
        """Whether to ask after episode ``index`` (counted from 0): every k-th, within budget."""
        left = self.budget_left
        return (index + 1) % self.settings.every == 0 and (left is None or left > 0)

    def next_queries(self) -> list[Query]:
        """The queries to show now (up to ``settings.queries``, within the budget)."""
        n = self.settings.queries
        if self.budget_left is not None:
            n = min(n, self.budget_left)
        queries = []
        for _ in range(n):
            pairs = candidate_pairs(list(self._recent), self.settings.candidates, self.rng)
            pair = select_pair(pairs, self.learner.model, self.settings.selection)  # type: ignore[arg-type]
            if pair is None:
                break
            query = Query(self._next_id, *pair)
            self._next_id += 1
            self.pending[query.id] = query
            self.log.asked.append(query)
            queries.append(query)
        return queries

    # -- when an answer arrives ------------------------------------------------------------------

    def answer(self, query_id: int, answer: Answer | str) -> Comparison:
        """Store the answer to query ``query_id``; ValueError for an unknown or answered query.

        "Can't tell" is stored in the log and not learned from; the others wait for
        :meth:`update`.
        """
        answer = Answer.parse(answer) if not isinstance(answer, Answer) else answer
        query = self.pending.pop(query_id, None)
        if query is None:
            raise ValueError(f"query {query_id} is not waiting for an answer")
        comparison = Comparison(query, answer)
        self.log.answered.append(comparison)
        if self.learner.model.add(comparison):
            self._untrained += 1
        return comparison

    def withdraw(self, query_id: int) -> None:
        """The query will not be answered (the page moved on, the run ended)."""
        self.pending.pop(query_id, None)

    @property
    def needs_update(self) -> bool:
        """Whether answers arrived since the reward model was last trained."""
        return self._untrained > 0

    def update(self) -> float:
        """Train the reward model on every answer so far (synchronous); returns its loss.

        Does nothing (NaN) when no new answer arrived since the last update.
        """
        if not self._untrained:
            return float("nan")
        self._untrained = 0
        return self.learner.model.train()
