"""Features chosen from an env's observation space, hashed tiles, frames and their network."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.checkpoint import load_agent, save_agent
from agents.features import TileCoding
from agents.hashed_tiles import HashedTiles
from agents.networks import ConvNet, conv_layers
from agents.registry import make_agent, resolve_config
from coachable.cli import main
from envs import resolve_env


def test_hashed_tiles_stay_small_in_six_dimensions_and_generalise():
    low, high = -np.ones(6), np.ones(6)
    dense = TileCoding(low, high, 8, 8)
    hashed = HashedTiles(low, high, 8, 8, size=4096)
    assert dense.n_features == 8 * 9**6  # 4.25 million: what hashing avoids
    assert hashed.n_features == 4096
    rng = np.random.default_rng(0)
    for state in rng.uniform(-1, 1, (50, 6)):
        phi = hashed(state)
        assert phi.sum() == 8  # n_tilings entries per state, collisions included
        # the hashed tiles are the dense ones renamed: equal dense tiles, equal hashed tiles
        near = state + 1e-9
        assert np.array_equal(hashed.active(near), hashed.active(state))
    a, b = np.full(6, 0.10), np.full(6, 0.12)
    far = np.full(6, -0.9)
    shared = len(set(hashed.active(a)) & set(hashed.active(b)))
    assert shared >= 4 and len(set(hashed.active(a)) & set(hashed.active(far))) <= 1


FIXED_INDICES = [462, 243, 370, 96]
"""The tiles of one state, as the hash gave them when it was written."""


def test_hashed_tiles_are_the_same_in_every_process():
    # A fixed hash, not Python's salted hash(): another interpreter computes the same indices,
    # so a checkpoint or a Ray worker sees the same features.
    code = (
        "import numpy as np; from agents.hashed_tiles import HashedTiles; "
        "h = HashedTiles(-np.ones(6), np.ones(6), 4, 4, size=1000); "
        "print(h.active(np.linspace(-0.5, 0.5, 6)).tolist())"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2]), "PYTHONHASHSEED": "7"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    hashed = HashedTiles(-np.ones(6), np.ones(6), 4, 4, size=1000)
    indices = hashed.active(np.linspace(-0.5, 0.5, 6)).tolist()
    assert json.loads(out.stdout) == indices
    assert indices == FIXED_INDICES  # and a later Coachable too: a checkpoint's features hold


@pytest.mark.parametrize(
    ("env", "kind", "n_features"),
    [
        ("FrozenLake-v1", "onehot", 16),
        ("CartPole-v1", "tiles", 8 * 5**4),
        ("MountainCarContinuous-v0", "tiles", 8 * 9**2),
        ("Acrobot-v1", "hashed", 8192),
        ("minigrid:MiniGrid-DoorKey-5x5-v0", "hashed", 65536),
    ],
)
def test_linear_features_follow_the_observation_space(env, kind, n_features):
    cfg = resolve_config("tamer", env)
    assert cfg["f"]["features"]["kind"] == kind
    agent = make_agent("tamer", env)
    assert agent.channels["f"].features.n_features == n_features
    spec = resolve_env(env)
    state, _ = spec.make().reset(seed=0)
    phi = agent.channels["f"].features(state)
    assert phi.shape == (n_features,) and phi.sum() >= 1


def test_unbounded_dimensions_get_finite_ranges_from_a_rollout():
    features = resolve_config("sarsa", "CartPole-v1")["q"]["features"]
    low, high = np.array(features["low"]), np.array(features["high"])
    assert low[0] == pytest.approx(-4.8) and high[2] == pytest.approx(
        0.41887903
    )  # the space's own bounds
    assert np.all(np.isfinite(low)) and 0.5 < high[1] < 10 and 0.5 < high[3] < 10
    given = resolve_config(
        "sarsa",
        resolve_env(
            "CartPole-v1",
            None,
            {"observation_low": [-3, -2, -1, -4], "observation_high": [3, 2, 1, 4]},
        ),
    )["q"]["features"]
    assert given["low"] == [-3, -2, -1, -4] and given["high"] == [3, 2, 1, 4]


def test_features_from_the_file_win():
    table = {
        "features": {"kind": "rbf", "centres": [3, 3], "low": [-1.2, -0.07], "high": [0.6, 0.07]}
    }
    agent = make_agent("advice", resolve_env("MountainCarContinuous-v0", None, table))
    assert agent.channels["a"].features.n_features == 9


def test_frames_go_to_a_convolutional_network_and_never_to_a_linear_learner():
    with pytest.raises(ValueError, match=r"f \(tamer\): env: .*frames .*deep learner"):
        make_agent("tamer", "ale_py:ALE/Pong-v5")
    # A small replay memory keeps the checkpoint small (the default holds 5000 frames).
    agent = make_agent("deep_tamer", "ale_py:ALE/Pong-v5", {"f": {"memory_size": 64}})
    learner = agent.channels["f"].learner
    assert isinstance(learner.net, ConvNet) and learner.net.image_shape == (1, 64, 64)
    env = resolve_env("ale_py:ALE/Pong-v5").make()
    state, _ = env.reset(seed=0)
    phi = agent.channels["f"].features(state)
    assert phi.shape == (64 * 64,) and phi.min() >= 0 and phi.max() <= 1
    assert learner.values(phi).shape == (6,)
    # a checkpoint restores the same network
    twin = load_agent(save_agent(agent))
    assert np.allclose(twin.channels["f"].learner.values(phi), learner.values(phi))


def test_the_convolutions_are_scaled_to_the_frame():
    assert conv_layers(84, 84) == ((32, 8, 4), (64, 4, 2), (64, 3, 1))  # Mnih et al. 2015
    small = ConvNet((3, 12, 12), 4, hidden=(32,), generator=torch.Generator().manual_seed(0))
    out = small(torch.zeros(5, 3 * 12 * 12))
    assert out.shape == (5, 4)


def test_describe_prints_each_choice(capsys):
    assert main(["envs", "--describe", "Acrobot-v1"]) == 0
    out = capsys.readouterr().out
    assert "Torque +1" in out and "keys: ArrowRight" in out
    assert "6 dimensions: hashed tile coding, 8 tilings of 4 tiles per dimension in 8192" in out
    assert "6 dimensions scaled to [-1, 1] into an MLP" in out
    assert (
        main(["envs", "--describe", "MountainCarContinuous-v0", "--env-study", '{"discretize": 5}'])
        == 0
    )
    out = capsys.readouterr().out
    assert "throttle \u22120.5" in out and "executes [0.5]" in out
    assert main(["envs", "--describe", "CartPol-v1"]) == 2
    assert "error: env: no environment 'CartPol-v1'" in capsys.readouterr().out
