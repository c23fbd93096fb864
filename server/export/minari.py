"""A study's trajectories as Minari datasets for offline RL, one dataset per condition.

Each training-run episode that executed a step becomes a Minari episode: the observations the
agent planned in and the one it ended in, the executed actions (after advice and vetoes), the
rewards and the env's terminations and truncations, all from the stored steps. An episode the
participant reset, or that ended because the training was finished early or the server
stopped, has no terminal state of the env: its last step is marked truncated, and its
``outcome`` says why. The steps hold the state before each action, so the final observation is
recovered by replaying the episode's seed and actions in a fresh env (the envs are
deterministic); if the replay does not retrace the stored states, the last stored state is
repeated and the episode's metadata says ``final_observation = "repeated"``. An env whose
observations are pictures (an Atari screen) has its steps stored without them: all its
observations are recovered by the replay (``observations = "re-executed"``).

Any gymnasium env's dataset has the spaces the learners saw (``Dict`` observations flattened,
a discretised ``Box`` as ``Discrete`` actions) and no env of Minari's to recover: its
description names the env reference (``env``, ``env_kwargs``, ``env_study``) and, for a
discretised ``Box``, the continuous value each action index stands for.

Episode metadata: the participant's code, run and episode ids and numbers, seed, outcome, return,
success. Dataset ids are ``coachable/<study>-<condition>-v0``; the datasets are written under
``MINARI_DATASETS_PATH=<out>``, so ``minari.load_dataset(id)`` finds them with that variable
set. Minari (and with it jax) is imported only when a dataset is written.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import multiprocessing
import os
import re
import shutil
import tempfile
import threading
import warnings
import zipfile
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from sqlalchemy import select
from sqlalchemy.orm import Session

from envs import ENVS, EnvSpec, make_env
from server.db.models import Condition, Episode, Participant, Step, Study, TrainingRun
from server.studies.service import condition_env

NAMESPACE = "coachable"
INSTALL = "pip install 'coachable[minari]'"
STORAGE_FORMATS = {"hdf5": "h5py", "arrow": "pyarrow"}
"""Minari's storage formats by preference, with the package each needs."""

_environment = threading.Lock()
"""Minari reads its folder from the process's environment: one export at a time sets it."""


class MinariUnavailable(RuntimeError):
    """Minari, or a storage format for it, is not installed."""


@dataclass
class Trajectory:
    """One stored episode in Minari's terms."""

    observations: np.ndarray
    """``steps + 1`` observations: the state before each action, then the final one."""
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    seed: int
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.rewards)


@dataclass
class ConditionTrajectories:
    """The trajectories of one condition and what its dataset is called and described as."""

    dataset_id: str
    env_id: str
    env: str
    algorithm: str
    description: str
    episodes: list[Trajectory]
    spaces: tuple[Any, Any] | None = None
    """(observation space, action space) of an env Minari cannot make itself (any gymnasium env
    but the four: Minari is given no env, only these)."""

    @property
    def steps(self) -> int:
        """Steps in all episodes."""
        return sum(len(e) for e in self.episodes)


def minari_format() -> str:
    """The storage format Minari can write here; MinariUnavailable with the fix otherwise."""
    if importlib.util.find_spec("minari") is None:
        raise MinariUnavailable(f"the Minari export needs minari; install it with {INSTALL}")
    for data_format, package in STORAGE_FORMATS.items():
        if importlib.util.find_spec(package) is not None:
            return data_format
    needs = " or ".join(STORAGE_FORMATS.values())
    raise MinariUnavailable(
        f"Minari needs a storage package ({needs}) to write a dataset; install it with {INSTALL}"
    )


def name_part(text: str) -> str:
    """Text as a part of a Minari dataset name: lower case, words joined by hyphens."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def dataset_ids(study: Study) -> dict[int, str]:
    """Condition id → ``coachable/<study>-<condition>-v0`` (the position added when two
    conditions' names read the same)."""
    names = {c.id: name_part(c.name) or f"condition-{c.position + 1}" for c in study.conditions}
    taken = list(names.values())
    ids = {}
    for c in study.conditions:
        name = names[c.id]
        if taken.count(name) > 1:
            name = f"{c.position + 1}-{name}"
        ids[c.id] = f"{NAMESPACE}/{study.slug}-{name}-v0"
    return ids


def final_observation(env: Any, seed: int, actions: list[int], states: np.ndarray) -> Any:
    """The state after the last action, by replaying the episode; None if it does not retrace."""
    state, _ = env.reset(seed=seed)
    for action, stored in zip(actions, states, strict=True):
        if not np.allclose(np.asarray(state, dtype=np.float64), stored, rtol=0, atol=1e-6):
            return None
        state, *_ = env.step(int(action))
    return state


def re_executed_observations(env: Any, seed: int, actions: list[int]) -> np.ndarray:
    """Every observation of an episode, the final one included, by replaying its actions."""
    state, _ = env.reset(seed=seed)
    observations = [np.asarray(state)]
    for action in actions:
        state, *_ = env.step(int(action))
        observations.append(np.asarray(state))
    return np.stack(observations)


def trajectory(
    env: Any, episode: Episode, steps: list[Step], code: str, run: TrainingRun
) -> Trajectory | None:
    """One stored episode as a Minari episode; None without a stored step."""
    # Steps are written in order: an episode the server lost keeps the steps up to the loss.
    kept = next((i for i, s in enumerate(steps) if s.index != i), len(steps))
    contiguous = steps[:kept]
    if not contiguous:
        return None
    space = env.observation_space
    actions = [s.executed for s in contiguous]
    pictures = any(not s.observation for s in contiguous)
    if pictures:  # stored without their observations: all of them from the replay
        observations = re_executed_observations(env, episode.seed, actions).astype(space.dtype)
        replayed = True
    else:
        states = np.asarray([s.observation for s in contiguous], dtype=np.float64)
        final = final_observation(env, episode.seed, actions, states)
        replayed = final is not None
        last = np.asarray(final if replayed else states[-1], dtype=np.float64).reshape(-1)
        observations = np.vstack([states, last[None]]).astype(space.dtype)
        if isinstance(space, spaces.Box):
            observations = observations.reshape((len(observations), *space.shape))
    terminations = np.asarray([s.terminated for s in contiguous], dtype=bool)
    truncations = np.asarray([s.truncated for s in contiguous], dtype=bool)
    if not (terminations[-1] or truncations[-1]):
        truncations[-1] = True  # reset, finished early or interrupted: cut short, not terminal
    metadata = {
        "participant": code,
        "run_id": run.id,
        "run": run.number,
        "episode_id": episode.id,
        "episode": episode.number,
        "episode_index": episode.index,
        "outcome": episode.outcome or "",
        "counted": bool(episode.counted),
        "return": float(episode.ret),
        "final_observation": "replayed" if replayed else "repeated",
    }
    if pictures:
        metadata["observations"] = "re-executed"
    if episode.success is not None:
        metadata["success"] = bool(episode.success)
    return Trajectory(
        observations=observations,
        actions=np.asarray(actions, dtype=env.action_space.dtype),
        rewards=np.asarray([s.reward for s in contiguous], dtype=np.float64),
        terminations=terminations,
        truncations=truncations,
        seed=int(episode.seed),
        metadata=metadata,
    )


def condition_trajectories(
    session: Session, study: Study, condition: Condition, dataset_id: str
) -> ConditionTrajectories:
    """Every finished training-run episode of ``condition`` with a step, in run and play order."""
    reference = condition_env(condition)
    env = make_env(reference)
    query = (
        select(Episode, TrainingRun, Participant.code)
        .join(TrainingRun, TrainingRun.id == Episode.run_id)
        .join(Participant, Participant.id == TrainingRun.participant_id)
        .where(
            TrainingRun.condition_id == condition.id,
            TrainingRun.kind == "training",
            Episode.outcome.is_not(None),
        )
        .order_by(TrainingRun.id, Episode.index)
    )
    episodes = []
    for episode, run, code in session.execute(query):
        steps = list(
            session.scalars(select(Step).where(Step.episode_id == episode.id).order_by(Step.index))
        )
        found = trajectory(env, episode, steps, code, run)
        if found is not None:
            episodes.append(found)
    spaces_of = None if reference.builtin else (env.observation_space, env.action_space)
    env.close()
    env_id = ENVS[reference.env][0] if reference.builtin else reference.env
    description = (
        f"{study.name}: condition {condition.name!r} (algorithm {condition.algorithm}, "
        f"{condition.interaction} from the participant) on {env_id}; the "
        "participants' training episodes, with the actions executed after advice and vetoes."
        + ("" if reference.builtin else env_description(reference))
    )
    return ConditionTrajectories(
        dataset_id=dataset_id,
        env_id=env_id,
        env=reference.name,
        algorithm=condition.algorithm,
        description=description,
        episodes=episodes,
        spaces=spaces_of,
    )


def env_description(reference: EnvSpec) -> str:
    """What a dataset of any gymnasium env says of it: the env reference, and what each action
    index executes when the env's actions were continuous."""
    text = f" Env reference (Coachable): {json.dumps(reference.to_json(), sort_keys=True)}."
    values = reference.study.action_values
    if values is not None:
        mapping = "; ".join(f"{i} = {list(v)}" for i, v in enumerate(values))
        text += f" Actions are indices of a discretised Box; each executes: {mapping}."
    return text


def study_trajectories(session: Session, slug: str) -> list[ConditionTrajectories] | None:
    """The trajectories of every condition of the study ``slug``; None if there is none."""
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        return None
    ids = dataset_ids(study)
    return [condition_trajectories(session, study, c, ids[c.id]) for c in study.conditions]


@contextlib.contextmanager
def datasets_path(out: Path) -> Iterator[None]:
    """``MINARI_DATASETS_PATH`` set to ``out`` for the block, restored after it."""
    with _environment:
        before = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(out)
        try:
            yield
        finally:
            if before is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = before


def write_dataset(data: ConditionTrajectories, data_format: str) -> None:
    """Write one condition's dataset under the current ``MINARI_DATASETS_PATH``."""
    import minari  # here: minari brings jax, which the server does not need to start
    from minari.data_collector import EpisodeBuffer

    buffers = [
        EpisodeBuffer(
            id=i,
            seed=e.seed,
            observations=e.observations,
            actions=e.actions,
            rewards=list(e.rewards),
            terminations=list(e.terminations),
            truncations=list(e.truncations),
            infos={},
        )
        for i, e in enumerate(data.episodes)
    ]
    with warnings.catch_warnings():
        # Minari asks for an author, e-mail and code link, which a study export cannot know.
        warnings.filterwarnings("ignore", message=r"`(author|author_email|code_permalink)`")
        own = data.spaces is None  # one of the four: Minari makes it from its registered id
        dataset = minari.create_dataset_from_buffers(
            dataset_id=data.dataset_id,
            buffer=buffers,
            env=data.env_id if own else None,
            eval_env=data.env_id if own else None,
            observation_space=None if own else data.spaces[0],
            action_space=None if own else data.spaces[1],
            algorithm_name=data.algorithm,
            description=data.description,
            data_format=data_format,
        )
    if data.episodes:
        dataset.storage.update_episode_metadata(
            [e.metadata for e in data.episodes], range(len(data.episodes))
        )


def write_minari(out: Path, datasets: list[ConditionTrajectories]) -> list[dict[str, Any]]:
    """Write every condition's dataset into ``out``; one summary per dataset.

    A dataset of the same id already in ``out`` is replaced. Raises MinariUnavailable when
    Minari or its storage package is missing.
    """
    data_format = minari_format()
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    summaries = []
    with datasets_path(out):
        for data in datasets:
            if not data.episodes:
                continue  # Minari cannot hold an empty dataset
            shutil.rmtree(out / data.dataset_id, ignore_errors=True)
            write_dataset(data, data_format)
            summaries.append(
                {
                    "dataset_id": data.dataset_id,
                    "env_id": data.env_id,
                    "episodes": len(data.episodes),
                    "steps": data.steps,
                }
            )
    return summaries


def export_minari(url: str, slug: str, out: Path) -> list[dict[str, Any]]:
    """Read the study ``slug`` from the database at ``url`` and write its datasets into ``out``.

    LookupError if there is no such study. Runs in any process (the dashboard runs it in one of
    its own, so that neither the replays nor minari's imports slow the live sessions).
    """
    from server.db.engine import Database

    minari_format()  # fail before reading anything
    db = Database(url)
    try:
        datasets = db.call(study_trajectories, slug)
    finally:
        db.close()
    if datasets is None:
        raise LookupError(f"no study called {slug!r}")
    return write_minari(out, datasets)


NICE = 10
"""How much lower than the server the dashboard's export process runs."""

README = """Minari datasets of the study {slug}, one per condition:

{listing}

Load one with the folder holding this file as Minari's datasets folder:

    export MINARI_DATASETS_PATH=<this folder>
    python -c "import minari; print(minari.load_dataset('{first}'))"

Each episode's metadata (dataset.storage.get_episode_metadata) names the participant's code, the
run and episode, the seed and how the episode ended.
"""


def _export_quietly(url: str, slug: str, out: Path) -> list[dict[str, Any]]:
    with contextlib.suppress(OSError):
        os.nice(NICE)
    return export_minari(url, slug, out)


def zip_datasets(folder: Path, slug: str, summaries: list[dict[str, Any]]) -> bytes:
    """The datasets under ``folder`` and a README in one zip, under ``<slug>-minari/``."""
    listing = "\n".join(
        f"  {s['dataset_id']}: {s['episodes']} episodes, {s['steps']} steps of {s['env_id']}"
        for s in summaries
    )
    readme = README.format(
        slug=slug,
        listing=listing or "  (no condition has a finished episode yet)",
        first=summaries[0]["dataset_id"] if summaries else f"{NAMESPACE}/{slug}-<condition>-v0",
    )
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(f"{slug}-minari/README.txt", readme)
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, f"{slug}-minari/{path.relative_to(folder).as_posix()}")
    return buffer.getvalue()


def minari_zip(url: str, slug: str) -> bytes:
    """The study's datasets as a zip, written by a low-priority process of its own.

    The replays and minari's imports stay out of the server process, whose event loop drives
    the live sessions. LookupError for an unknown study, MinariUnavailable without Minari.
    """
    minari_format()
    context = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="coachable-minari-") as tmp:
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            summaries = pool.submit(_export_quietly, url, slug, Path(tmp)).result()
        return zip_datasets(Path(tmp), slug, summaries)
