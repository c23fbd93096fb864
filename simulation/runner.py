"""One simulation job: one algorithm, one training run, then the evaluation of what it learned.

A job builds the environment, the agent and the teacher from the experiment, trains for the
algorithm's episodes with :func:`agents.episode.run_episode` (the loop the live server drives) on
a virtual clock at the environment's pace, and evaluates the trained model greedily without a
teacher (thesis 5.2). Its result is plain data, the same whichever process or machine ran it:
every seed derives from the experiment's seed, the algorithm's label and the run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
import zlib
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from simulation.experiment import AlgorithmSpec, Experiment
from simulation.preference_queries import effort, judged_teacher, preference_run

# Streams of one run's seeds, so that training starts, evaluation starts, the agent and the
# teacher never draw the same numbers.
_TRAIN, _EVAL, _AGENT, _TEACHER = 0, 1, 2, 3


@dataclass(frozen=True)
class Job:
    """Run ``run`` of the algorithm labelled ``label`` in ``experiment``."""

    experiment: Experiment
    label: str
    run: int

    @property
    def spec(self) -> AlgorithmSpec:
        """The algorithm of this job."""
        return self.experiment.algorithm(self.label)


@dataclass
class RunResult:
    """What one job produced: a row per training episode, a row per evaluation episode."""

    algorithm: str
    run: int
    episodes: list[dict[str, Any]] = field(default_factory=list)
    evaluation: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = 0.0
    fingerprint: str = ""

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (the resume file)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunResult:
        """The result stored by :meth:`to_json`."""
        return cls(**data)


def _seed(*words: int) -> int:
    return int(np.random.SeedSequence(list(words)).generate_state(1)[0])


def label_key(label: str) -> int:
    """A stable number for an algorithm's label (Python's hash() differs between processes)."""
    return zlib.crc32(label.encode("utf-8"))


def run_seeds(experiment_seed: int, label: str, run: int) -> dict[str, int]:
    """The seeds of one run.

    Training and evaluation start states depend on (seed, run) only, so every algorithm meets the
    same start states in the same run; agent and teacher seeds depend on the algorithm as well.
    """
    key = label_key(label)
    return {
        "train": _seed(experiment_seed, run, _TRAIN),
        "eval": _seed(experiment_seed, run, _EVAL),
        "agent": _seed(experiment_seed, key, run, _AGENT),
        "teacher": _seed(experiment_seed, key, run, _TEACHER),
    }


def interaction_columns(env_name: Any) -> list[str]:
    """The interaction count columns of ``env_name``'s episode rows (a name or an EnvSpec)."""
    from envs import study_info

    study = study_info(env_name)
    columns = ["feedback_good", "feedback_bad"] + [f"advice_{a.name}" for a in study.actions]
    if study.veto:
        columns.append("veto")
    return columns + ["refused"]


def interaction_counts(episode: Any, action_names: list[str], veto: bool) -> dict[str, int]:
    """Accepted interactions by kind (feedback good/bad, advice per action), and refused ones."""
    counts = {"feedback_good": 0, "feedback_bad": 0}
    counts.update({f"advice_{name}": 0 for name in action_names})
    if veto:
        counts["veto"] = 0
    counts["refused"] = 0
    for record in episode.interactions:
        ev = record.interaction
        if not record.accepted:
            counts["refused"] += 1
        elif ev.kind == "feedback":
            counts["feedback_good" if ev.value > 0 else "feedback_bad"] += 1
        elif ev.kind == "advice":
            counts[f"advice_{action_names[ev.action]}"] += 1
        else:
            counts["veto"] += 1
    return counts


def action_changes(actions: list[int]) -> int:
    """How often the executed action differs from the one before (flicker, thesis 5.2.3)."""
    return sum(1 for before, after in zip(actions, actions[1:], strict=False) if before != after)


def resolved_config(experiment: Experiment, spec: AlgorithmSpec) -> dict[str, Any]:
    """The algorithm's complete configuration on the experiment's environment."""
    from agents.registry import resolve_config

    return resolve_config(spec.algorithm, experiment.env_spec, spec.config)


def job_fingerprint(job: Job) -> str:
    """A digest of everything the job's numbers depend on: a resumed run must match it."""
    experiment, spec = job.experiment, job.spec
    teacher = experiment.teacher_of(spec)
    content = {
        # A built-in env without settings keeps its name, so earlier runs' digests still hold.
        "env": experiment.env_spec.to_json()
        if experiment.env_kwargs or experiment.env_study
        else experiment.env,
        "algorithm": spec.algorithm,
        "config": resolved_config(experiment, spec),
        "eval_model": spec.eval_model,
        "teacher": dataclasses.asdict(teacher),
        "episodes": experiment.episodes_of(spec),
        "eval_episodes": experiment.eval_episodes,
        "seed": experiment.seed,
        "seed_label": spec.seed_label or spec.label,
        "step_wait": experiment.step_wait,
        "interaction_limit": experiment.interaction_limit,
        "run": job.run,
    }
    text = json.dumps(content, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def build_teacher(experiment: Experiment, spec: AlgorithmSpec, kinds: tuple[str, ...]) -> Any:
    """The teacher of ``spec``, or None when the algorithm learns from no interaction."""
    from envs.teachers import make_oracle
    from envs.teachers.oracle_teacher import make_teacher

    teacher = experiment.teacher_of(spec)
    if teacher.kinds is not None:
        kinds = tuple(k for k in kinds if k in teacher.kinds)
    if not kinds:
        return None
    oracle = make_oracle(teacher.oracle or experiment.env, teacher.oracle_actions)
    return make_teacher(oracle, kinds, teacher.probability, human=teacher.human, draw=teacher.draw)


def _limit_threads() -> None:
    # One job per core: torch's own threads would only compete, and a fixed thread count keeps
    # the floating-point sums, and so the results, identical on every backend.
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


class Progress(Protocol):
    """Where a job reports each finished training episode (a queue another process reads)."""

    def put(self, item: Any) -> None:
        """Take one report."""
        ...


def run_job(job: Job, progress: Progress | None = None) -> RunResult:
    """Train one run of one algorithm and evaluate it; the same job gives the same numbers.

    ``progress`` gets the number of training episodes finished since its last report, about 20
    times per run (for progress bars; a report may cross processes); it changes nothing.
    """
    from agents.episode import Episode, run_episode
    from agents.evaluation import evaluate
    from agents.registry import ALGORITHMS, make_agent
    from envs import make_env

    _limit_threads()
    started = time.perf_counter()  # for the report only: nothing depends on it
    experiment, spec = job.experiment, job.spec
    seeds = run_seeds(experiment.seed, spec.seed_label or spec.label, job.run)
    env = make_env(experiment.env_spec)
    study = env.unwrapped.study
    names = [a.name for a in study.actions]
    step_wait = experiment.step_wait or study.step_wait_ms / 1000.0
    episodes = experiment.episodes_of(spec)
    agent = make_agent(spec.algorithm, env, spec.config, seed=seeds["agent"], episodes=episodes)
    kinds = ALGORITHMS[spec.algorithm].kinds
    teacher = build_teacher(experiment, spec, kinds)
    teacher = judged_teacher(teacher, experiment.teacher_of(spec), experiment.env, agent)
    queries = preference_run(
        agent, experiment.env, experiment.teacher_of(spec), env, step_wait, seeds["teacher"]
    )
    if teacher is not None:
        teacher.begin_run(seeds["teacher"])
        kinds = teacher.kinds
    result = RunResult(spec.label, job.run, fingerprint=job_fingerprint(job))
    t = 0.0
    report_every, reported = max(1, episodes // 20), 0
    for i in range(episodes):
        if teacher is not None:
            teacher.begin_episode(i)
        if queries is not None:
            queries.begin_episode(i)
        episode = Episode(env, agent, kinds=kinds, interaction_limit=experiment.interaction_limit)
        t = run_episode(episode, teacher, step_wait, t0=t, seed=seeds["train"] + i)
        row: dict[str, Any] = {
            "algorithm": spec.label,
            "run": job.run,
            "episode": i,
            "return": episode.ret,
            "steps": len(episode.steps),
        }
        row.update(interaction_counts(episode, names, study.veto))
        row["action_changes"] = action_changes([r.executed for r in episode.steps])
        row["success"] = episode.success
        row.update(effort(row, None if queries is None else queries.after_episode(i, episode, t)))
        result.episodes.append(row)
        if progress is not None and ((i + 1) % report_every == 0 or i + 1 == episodes):
            progress.put(i + 1 - reported)
            reported = i + 1
    if experiment.eval_episodes:
        ev = evaluate(
            agent, env, experiment.eval_episodes, seed=seeds["eval"], model=spec.eval_model
        )
        for i, (ret, steps, success, truncated) in enumerate(
            zip(ev.returns, ev.steps, ev.success, ev.truncated, strict=True)
        ):
            result.evaluation.append(
                {
                    "algorithm": spec.label,
                    "run": job.run,
                    "eval_episode": i,
                    "return": float(ret),
                    "steps": int(steps),
                    "success": success,
                    "truncated": bool(truncated),
                }
            )
    env.close()
    result.wall_time_s = time.perf_counter() - started
    return result


def jobs_of(experiment: Experiment) -> list[Job]:
    """Every job of the experiment: each algorithm times each of its runs."""
    return [
        Job(experiment, spec.label, run)
        for spec in experiment.algorithms
        for run in range(experiment.runs_of(spec))
    ]
