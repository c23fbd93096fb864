"""Checkpoints: stored agents resume exactly, every algorithm round-trips, hostile data fails."""

import io
import json
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.agent import Channel, FusionAgent
from agents.checkpoint import load_agent
from agents.episode import Episode, run_episode
from agents.features import Identity
from agents.learners.sarsa import SarsaLambda
from agents.registry import ALGORITHMS, make_agent
from agents.weights import FixedWeights
from envs.teachers import make_oracle
from envs.teachers.oracle_teacher import make_teacher
from tests.agents.fixtures.checkpoints.make_checkpoints import FIXTURES, next_episode
from tests.agents.test_agent import APPLIES, train

FIXTURE_DIR = Path(__file__).parent / "fixtures" / "checkpoints"
STORED = sorted(FIXTURE_DIR.glob("*.ckpt"))


# -- stored checkpoints ------------------------------------------------------------------------


def test_every_fixture_is_stored_in_both_formats():
    names = {p.name for p in STORED}
    assert names == {f"{n}.v{v}.ckpt" for n in FIXTURES for v in (0, 1)}
    assert sum(p.stat().st_size for p in STORED) < 300_000


@pytest.mark.parametrize("path", STORED, ids=lambda p: p.stem)
def test_a_stored_checkpoint_resumes_as_recorded(path):
    recorded = json.loads(path.with_suffix(".json").read_text())
    data = path.read_bytes()
    assert data[:2] == (b"\x80\x05" if recorded["format"] == 0 else b"PK")
    agent = FusionAgent.load(data)
    assert agent.name == recorded["algorithm"]
    assert agent.episodes == recorded["episodes"]
    # The episode after the checkpoint: the same actions, and the same models afterwards.
    done = next_episode(agent, recorded["env"])
    assert done["actions"] == recorded["actions"]
    assert done["values_before"] == recorded["values_before"]
    assert done["values_after"] == recorded["values_after"]
    assert done["values_after"] != done["values_before"]  # it learned in that episode
    assert agent.episodes == recorded["episodes"] + 1


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_a_format_0_checkpoint_is_saved_again_as_format_1(name):
    agent = FusionAgent.load((FIXTURE_DIR / f"{name}.v0.ckpt").read_bytes())
    assert agent.blueprint.config["env"] == FIXTURES[name]["env"]
    data = agent.save()
    assert data[:2] == b"PK"
    assert FusionAgent.load(data).save() == data
    # Both formats of one fixture were trained alike and recorded the same next episode.
    records = [json.loads((FIXTURE_DIR / f"{name}.v{v}.json").read_text()) for v in (0, 1)]
    assert records[0]["actions"] == records[1]["actions"]


# -- every algorithm on every env it applies to ---------------------------------------------


def interact(agent: FusionAgent, i: int, t: float) -> list:
    """A fixed teaching script for step ``i``: what the agent answered."""
    answers = []
    if "feedback" in agent.learns_from and i % 2 == 0:
        answers.append(agent.feedback(1.0 if agent.planned % 2 == 0 else -1.0, t + 0.5).steps)
    if "advice" in agent.learns_from and i % 3 == 0:
        answers.append(agent.advice(i % agent.n_actions, t + 0.3))
    return answers


def play(agent, steps, t0, env=None, outputs=None):
    """``steps`` steps of ``agent``: in ``env`` (recording its outputs) or replaying ``outputs``.

    An episode that ends is followed by the next one.
    """
    log, seen = [], []
    for i in range(steps):
        t = t0 + i
        if outputs is not None:
            out = outputs[i]
        elif agent.planned is None:
            out = ("reset", env.reset(seed=i)[0])
        if agent.planned is None:
            seen.append(out)
            log.append(agent.begin_episode(out[1]))
            continue
        agent.shown(t)
        log.append(interact(agent, i, t))
        log.append(agent.planned)
        if outputs is None:
            state, reward, terminated, truncated, _ = env.step(agent.planned)
            out = (state, reward, terminated, truncated)
        seen.append(out)
        planned = agent.step(out[1], out[0], out[2], out[3], t + 1)
        log.append(planned)
        if planned is None:
            agent.end_episode()
    return log, seen


def with_teacher(agent, env, env_name, seed):
    """The executed actions of one teacher-driven episode."""
    kinds = ALGORITHMS[agent.name].kinds
    teacher = make_teacher(make_oracle(env_name), kinds, seed=seed)
    teacher.begin_run(seed)
    teacher.begin_episode(0)
    episode = Episode(env, agent, kinds=kinds)
    run_episode(episode, teacher, env.study.step_wait_ms / 1000, seed=seed)
    return [s.executed for s in episode.steps]


@pytest.mark.parametrize(
    ("env_name", "algorithm"), [(e, a) for e, algos in APPLIES.items() for a in algos]
)
def test_a_round_trip_decides_and_learns_bit_identically(env_name, algorithm):
    agent, env, _ = train(env_name, algorithm, 1, seed=2)
    data = agent.save()
    twin = FusionAgent.load(data)
    assert twin.save() == data
    # Between episodes, as the live server saves: the next episode with a teacher.
    assert with_teacher(agent, env, env_name, 11) == with_teacher(twin, env, env_name, 11)
    assert agent.save() == twin.save()
    # In the middle of an episode: traces, the pending SARSA step, the credit window.
    state, _ = env.reset(seed=5)
    agent.begin_episode(state)
    play(agent, 12, 100.0, env=env)
    data = agent.save()
    twin = FusionAgent.load(data)
    assert twin.save() == data
    log, outputs = play(agent, 25, 200.0, env=env)
    assert play(twin, 25, 200.0, outputs=outputs)[0] == log
    assert agent.save() == twin.save()


def test_a_full_replay_memory_is_stored_uncompressed_and_restored_whole():
    agent = make_agent("dqn", "lunar_lander", {"q": {"hidden": [4], "memory_size": 10000}})
    memory = agent.channels["q"].learner.memory
    rng = np.random.default_rng(0)
    for i in range(10500):  # past the capacity: the ring has wrapped
        memory.push(
            phi=rng.random(8), action=i % 4, reward=rng.random(), phi_next=rng.random(8), done=0.0
        )
    data = agent.save()
    stored = [i for i in zipfile.ZipFile(io.BytesIO(data)).infolist() if i.file_size > 256 * 1024]
    assert stored and all(i.compress_type == zipfile.ZIP_STORED for i in stored)
    twin = FusionAgent.load(data)
    restored = twin.channels["q"].learner.memory
    assert (len(restored), restored._next) == (10000, 500)
    for name in memory.fields:
        np.testing.assert_array_equal(
            restored.sample(64, np.random.default_rng(1))[name],
            memory.sample(64, np.random.default_rng(1))[name],
        )
    assert twin.save() == data


def test_an_agent_assembled_by_hand_cannot_be_saved():
    agent = FusionAgent("sarsa", 2, {"q": Channel(Identity(1), SarsaLambda(1, 2))}, FixedWeights())
    with pytest.raises(ValueError, match="assembled by hand"):
        agent.save()


# -- data that is not a checkpoint ------------------------------------------------------------


class RunsCode:
    """Unpickling calls ``os.system`` to create a file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class SmugglesThroughTorch:
    """A storage whose bytes are a pickle that runs code, as torch's own storage pickles load."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (torch.storage._load_from_bytes, (pickle.dumps(RunsCode(self.marker), protocol=2),))


def rewritten(data: bytes, **members: bytes) -> bytes:
    """A checkpoint zip with some members replaced (``arrays__0_npy`` names arrays/0.npy)."""
    replace = {k.replace("__", "/").replace("_", "."): v for k, v in members.items()}
    source = zipfile.ZipFile(io.BytesIO(data))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as target:
        for name in source.namelist():
            target.writestr(name, replace.get(name, source.read(name)))
    return out.getvalue()


def a_checkpoint(algorithm="dqn", env="lunar_lander") -> bytes:
    overrides = {"q": {"hidden": [4]}} if algorithm == "dqn" else None
    return make_agent(algorithm, env, overrides, seed=0).save()


@pytest.mark.parametrize("payload", [RunsCode, SmugglesThroughTorch])
def test_a_pickle_that_runs_code_is_refused_and_runs_nothing(tmp_path, payload):
    marker = tmp_path / "ran"
    with pytest.raises(ValueError, match="format 0 checkpoint refused"):
        FusionAgent.load(pickle.dumps(payload(marker), protocol=pickle.HIGHEST_PROTOCOL))
    assert not marker.exists()


def test_a_pickle_of_something_else_is_refused():
    with pytest.raises(ValueError, match="builtins.getattr is not part of an agent"):
        FusionAgent.load(pickle.dumps(getattr, protocol=4))
    with pytest.raises(ValueError, match="holds a dict, not an agent"):
        FusionAgent.load(pickle.dumps({"q": 1}, protocol=2))


def test_an_array_of_pickled_objects_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    data = a_checkpoint()
    evil = np.array([RunsCode(marker)], dtype=object)
    buffer = io.BytesIO()
    np.save(buffer, evil, allow_pickle=True)
    names = [n for n in zipfile.ZipFile(io.BytesIO(data)).namelist() if n.startswith("arrays/")]
    member = names[0].replace("/", "__").replace(".", "_")
    with pytest.raises(ValueError, match=f"{names[0]}: Object arrays cannot be loaded"):
        FusionAgent.load(rewritten(data, **{member: buffer.getvalue()}))
    assert not marker.exists()


def test_a_torch_file_that_runs_code_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    buffer = io.BytesIO()
    torch.save({"weight": RunsCode(marker)}, buffer)
    with pytest.raises(ValueError, match="torch/0.pt is not a tensors-only torch file"):
        FusionAgent.load(rewritten(a_checkpoint(), torch__0_pt=buffer.getvalue()))
    assert not marker.exists()


def manifest_of(data: bytes) -> dict:
    return json.loads(zipfile.ZipFile(io.BytesIO(data)).read("manifest.json"))


def with_manifest(data: bytes, **changes) -> bytes:
    manifest = {**manifest_of(data), **changes}
    return rewritten(data, manifest_json=json.dumps(manifest).encode())


def test_an_unknown_version_is_refused_with_its_number():
    data = with_manifest(a_checkpoint("tamer", "gridworld"), version=2)
    with pytest.raises(ValueError, match="unknown checkpoint version 2: this Coachable reads"):
        FusionAgent.load(data)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"", "neither a zip"),
        (b"not a checkpoint", "neither a zip"),
        (b"PK\x03\x04 truncated", "not a readable checkpoint zip"),
        (b"\x80\x05 truncated pickle", "format 0 checkpoint refused"),
    ],
)
def test_bytes_that_are_no_checkpoint_are_refused(data, message):
    with pytest.raises(ValueError, match=message):
        FusionAgent.load(data)


def test_a_malformed_checkpoint_names_what_is_wrong():
    data = a_checkpoint("sarsa", "gridworld")
    cases = [
        (with_manifest(data, format="something-else"), "format 'something-else' is not"),
        (
            with_manifest(data, n_actions=7),
            r"model 'q': theta has shape \(4, 132\), expected \(7, 132\)",
        ),
        (with_manifest(data, algorithm="tamer"), "not one of algorithm 'tamer'"),
        (rewritten(data, manifest_json=b"{"), "manifest.json is not readable JSON"),
        (rewritten(data, state_json=b'{"episodes": 0}'), "missing 'channels'"),
    ]
    manifest = manifest_of(data)
    del manifest["config"]
    cases.append((rewritten(data, manifest_json=json.dumps(manifest).encode()), "lacks config"))
    without = io.BytesIO()
    with zipfile.ZipFile(without, "w") as archive:
        archive.writestr("state.json", b"{}")
    cases.append((without.getvalue(), "has no manifest.json"))
    for bad, message in cases:
        with pytest.raises(ValueError, match=message):
            load_agent(bad)
