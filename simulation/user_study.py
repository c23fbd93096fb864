"""A user study of the thesis (5.3) with simulated participants instead of people.

A user-study file (``experiments/user_studies/``) names the study's conditions in the order the
participants met them, how many participants took part, and the tests the thesis ran::

    title = "Mountain Car (1)"
    env = "mountain_car"
    participants = 5
    order = "random"
    runs = 3
    episodes = 7
    eval_episodes = 100

    [[conditions]]
    label = "Advice"
    algorithm = "advice"
    a = { alpha = 0.05 }

Each condition is an experiment file's algorithm table (``simulation.experiment``) with, where it
differs from the study's, its own ``runs``, ``episodes``, ``step_wait`` and
``interaction_limit``. Participant i (``envs.teachers.participants``) does every condition's runs
one after the other, in the listed order or one drawn for them; the teacher carries the session
over, so a participant is more tired in the second condition than in the first. Every run is an
ordinary simulation job (``simulation.runner.run_job``) whose teacher is that participant at
that point of their session, so a study runs on the simulator's backends and resumes as an
experiment does. Run number ``i * runs + r`` is participant i's r-th run of a condition: the same
start states in every condition, which pairs participant i's r-th TAMER run with their r-th
Advice run as the thesis pairs them (5.3.1).
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from envs.teachers.participants import Participant, Population
from simulation.experiment import (
    Experiment,
    ExperimentError,
    _check_keys,
    _check_positive,
    _typed,
    experiment_from_dict,
)
from simulation.runner import Job, RunResult, run_job

ORDERS = ("fixed", "random")
MEASURES = (
    "train_return",
    "run_return",
    "train_success",
    "eval_return",
    "eval_success",
    "interactions",
)
"""What a study reports per condition (simulation.study_results says how each is computed)."""

_STUDY = {
    "title",
    "thesis",
    "description",
    "env",
    "participants",
    "order",
    "runs",
    "episodes",
    "eval_episodes",
    "seed",
    "step_wait",
    "interaction_limit",
    "population",
    "conditions",
    "tests",
    "plots",
}
_CONDITION_ONLY = {"step_wait", "interaction_limit", "thesis"}
_TEST = {"name", "measure", "a", "b", "condition", "first", "thesis_p", "thesis_statistic"}


@dataclass(frozen=True)
class StudyTest:
    """A Wilcoxon signed-rank test the thesis ran: two conditions paired by participant and run
    (``a`` against ``b``), or a condition's first ``first`` episodes against its last ones."""

    name: str
    measure: str
    a: str | None = None
    b: str | None = None
    condition: str | None = None
    first: int = 2
    thesis_p: float | None = None
    thesis_statistic: float | None = None


@dataclass(frozen=True)
class UserStudy:
    """A user study: its conditions (one experiment each), participants, order and tests."""

    conditions: tuple[Experiment, ...]
    """One single-algorithm experiment per condition, in the listed order."""
    participants: int
    order: str = "fixed"
    population: Population = field(default_factory=Population)
    tests: tuple[StudyTest, ...] = ()
    thesis: dict[str, dict[str, float]] = field(default_factory=dict)
    """The thesis's numbers per condition label and measure, reported beside ours."""
    title: str = ""
    reference: str = ""
    """Which thesis section this study is (5.3.1, ...)."""
    description: str = ""
    seed: int = 0
    source: str = "<user study>"

    @property
    def name(self) -> str:
        """The file's stem."""
        return Path(self.source).stem

    @property
    def env(self) -> str:
        """The environment of the study."""
        return self.conditions[0].env

    @property
    def labels(self) -> list[str]:
        """The conditions' labels in the listed order."""
        return [c.algorithms[0].label for c in self.conditions]

    def condition(self, label: str) -> Experiment:
        """The condition called ``label``."""
        return self.conditions[self.labels.index(label)]

    def combined(self) -> Experiment:
        """One experiment holding every condition, for the simulator's tables and figures."""
        first = self.conditions[0]
        specs = tuple(c.algorithms[0] for c in self.conditions)
        return dataclasses.replace(first, algorithms=specs, title=self.title, source=self.source)

    def with_budget(
        self,
        participants: int | None = None,
        runs: int | None = None,
        episodes: int | None = None,
        eval_episodes: int | None = None,
        seed: int | None = None,
    ) -> UserStudy:
        """The same study with other participants, runs, episodes or seed (command line)."""
        if participants is not None:
            _check_positive(self.source, "participants", participants)
        if seed is not None:
            _check_positive(self.source, "seed", seed, zero=True)
        seed = self.seed if seed is None else seed
        conditions = tuple(
            dataclasses.replace(c.with_budget(runs, episodes, eval_episodes), seed=seed)
            for c in self.conditions
        )
        return dataclasses.replace(
            self,
            conditions=conditions,
            participants=self.participants if participants is None else participants,
            seed=seed,
        )


def session_order(study: UserStudy, participant: int) -> list[str]:
    """The conditions' labels in the order participant ``participant`` does them."""
    labels = study.labels
    if study.order == "fixed":
        return labels
    rng = np.random.default_rng(np.random.SeedSequence([study.seed, participant, 0x0D3E]))
    return [labels[i] for i in rng.permutation(len(labels))]


def participant_of(study: UserStudy, index: int) -> Participant:
    """Simulated participant ``index`` of ``study``."""
    return study.population.draw(index, study.seed)


def session_plan(study: UserStudy, index: int) -> list[Job]:
    """Participant ``index``'s runs in the order they do them, each with its teacher."""
    from envs import study_info

    person = participant_of(study, index)
    default_wait = study_info(study.env).step_wait_ms / 1000.0
    jobs, done = [], 0
    for label in session_order(study, index):
        condition = study.condition(label)
        spec = condition.algorithms[0]
        runs = condition.runs_of(spec)
        for r in range(runs):
            human = person.human(condition.step_wait or default_wait, session_episode=done)
            # The page shows the interactions left (5.3.5): the participant stops at the limit.
            human["budget"] = condition.interaction_limit
            teacher = dataclasses.replace(condition.teacher, probability=None, human=human)
            jobs.append(
                Job(dataclasses.replace(condition, teacher=teacher), label, index * runs + r)
            )
            done += condition.episodes_of(spec)
    return jobs


@dataclass(frozen=True)
class ParticipantJob:
    """Everything one simulated participant does in a study, one run after the other."""

    study: UserStudy
    participant: int
    skip: frozenset[tuple[str, int]] = frozenset()
    """Runs (label, run) already done: a resumed study leaves them out."""

    @property
    def jobs(self) -> list[Job]:
        """The participant's runs in order."""
        return session_plan(self.study, self.participant)


@dataclass
class SessionResult:
    """What one participant's session produced: a result per run, in the session's order."""

    participant: int
    runs: list[RunResult]


def run_session(job: ParticipantJob, progress: Any = None) -> Any:
    """Run a participant's session, but for the runs in ``job.skip``."""
    results = [run_job(j, progress) for j in job.jobs if (j.label, j.run) not in job.skip]
    return SessionResult(job.participant, results)


# -- reading and checking ---------------------------------------------------------------------


def _test(source: str, index: int, table: Any, labels: list[str]) -> StudyTest:
    where = f"tests[{index}]"
    _typed(source, where, table, dict, "a table")
    _check_keys(source, f"{where}.", table, _TEST)
    for key in ("name", "measure"):
        if key not in table:
            raise ExperimentError(f"{source}: {where}.{key}: missing")
    if table["measure"] not in MEASURES:
        raise ExperimentError(
            f"{source}: {where}.measure: expected one of {', '.join(MEASURES)}, "
            f"got {table['measure']!r}"
        )
    paired = "a" in table or "b" in table
    if paired == ("condition" in table) or (paired and not ("a" in table and "b" in table)):
        raise ExperimentError(
            f"{source}: {where}: expected either a and b (two conditions, paired) or condition "
            "(its first against its last episodes)"
        )
    for key in ("a", "b", "condition"):
        if key in table and table[key] not in labels:
            raise ExperimentError(
                f"{source}: {where}.{key}: no condition labelled {table[key]!r}; "
                f"labels: {', '.join(labels)}"
            )
    first = _check_positive(source, f"{where}.first", table.get("first", 2))
    return StudyTest(
        name=_typed(source, f"{where}.name", table["name"], str, "a text"),
        measure=table["measure"],
        a=table.get("a"),
        b=table.get("b"),
        condition=table.get("condition"),
        first=first,
        thesis_p=table.get("thesis_p"),
        thesis_statistic=table.get("thesis_statistic"),
    )


def study_from_dict(data: dict[str, Any], source: str = "<user study>") -> UserStudy:
    """A user study from a parsed TOML table; ExperimentError names the bad key."""
    _check_keys(source, "", data, _STUDY)
    for key in ("participants", "conditions"):
        if key not in data:
            raise ExperimentError(f"{source}: {key}: missing")
    participants = _check_positive(source, "participants", data["participants"])
    order = data.get("order", "fixed")
    if order not in ORDERS:
        raise ExperimentError(
            f"{source}: order: expected one of {', '.join(ORDERS)}, got {order!r}"
        )
    population_table = _typed(source, "population", data.get("population", {}), dict, "a table")
    try:
        population = Population.from_settings(population_table)
    except (TypeError, ValueError) as err:
        raise ExperimentError(f"{source}: population: {err}") from None
    tables = _typed(source, "conditions", data["conditions"], list, "[[conditions]] tables")
    shared = {
        k: v
        for k, v in data.items()
        if k in ("title", "env", "runs", "episodes", "eval_episodes", "seed", "plots")
        or k in ("step_wait", "interaction_limit")
    }
    conditions, thesis = [], {}
    for i, table in enumerate(tables):
        table = copy.deepcopy(_typed(source, f"conditions[{i}]", table, dict, "a table"))
        own = {k: table.pop(k) for k in list(table) if k in _CONDITION_ONLY}
        reported = own.pop("thesis", {})
        where = f"{source} conditions[{i}]"
        # The human-like teacher's settings come from the participant; this is a placeholder
        # the session plan replaces, which lets the check build the teacher.
        content = {**shared, **own, "algorithms": [table], "teacher": {"human": {}}}
        experiment = experiment_from_dict(content, source=where)
        label = experiment.algorithms[0].label
        _typed(source, f"conditions[{i}].thesis", reported, dict, "a table measure = number")
        for key in reported:
            if key not in MEASURES:
                raise ExperimentError(
                    f"{source}: conditions[{i}].thesis.{key}: expected one of {', '.join(MEASURES)}"
                )
        thesis[label] = dict(reported)
        conditions.append(experiment)
    labels = [c.algorithms[0].label for c in conditions]
    if len(set(labels)) != len(labels):
        raise ExperimentError(f"{source}: conditions: labels must be unique, got {labels}")
    tests_table = _typed(source, "tests", data.get("tests", []), list, "[[tests]] tables")
    tests = tuple(_test(source, i, t, labels) for i, t in enumerate(tests_table))
    return UserStudy(
        conditions=tuple(conditions),
        participants=participants,
        order=order,
        population=population,
        tests=tests,
        thesis=thesis,
        title=str(data.get("title", "")),
        reference=str(data.get("thesis", "")),
        description=str(data.get("description", "")),
        seed=conditions[0].seed,
        source=source,
    )


def load_study(path: str | Path) -> UserStudy:
    """Read and check the user-study file at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no user-study file {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ExperimentError(f"{path}: not valid TOML: {err}") from None
    return study_from_dict(data, source=str(path))


__all__ = [
    "ParticipantJob",
    "SessionResult",
    "StudyTest",
    "UserStudy",
    "load_study",
    "run_session",
    "session_plan",
]
