"""The scripted DoorKey policy reaches the goal from fresh start states of the small grids."""

from __future__ import annotations

import random

import pytest

from envs import resolve_env
from envs.teachers import make_oracle
from envs.teachers.minigrid_policy import PICKUP, TOGGLE, door_key


@pytest.mark.parametrize("size", [5, 6])
def test_the_door_key_policy_reaches_the_goal_from_fresh_start_states(size):
    env = resolve_env(f"minigrid:MiniGrid-DoorKey-{size}x{size}-v0").make(render_mode=None)
    seeds = random.Random().sample(range(10**6), 30)
    print("seeds", seeds)
    try:
        for seed in seeds:
            observation, _ = env.reset(seed=seed)
            actions = []
            for _ in range(env.unwrapped.study.max_steps):
                actions.append(door_key(observation))
                observation, reward, terminated, truncated, _ = env.step(actions[-1])
                if terminated or truncated:
                    break
            assert terminated and reward > 0, (seed, actions)
            # It picked up the key and opened the door on its way (nothing else lets it pass).
            assert PICKUP in actions and TOGGLE in actions, (seed, actions)
    finally:
        env.close()


def test_the_door_key_policy_teaches_as_a_named_oracle():
    env = resolve_env("minigrid:MiniGrid-DoorKey-5x5-v0").make(render_mode=None)
    oracle = make_oracle("envs.teachers.minigrid_policy:door_key")
    observation, _ = env.reset(seed=3)
    advised = oracle.advice(env, observation)
    assert advised == door_key(observation)
    assert oracle.feedback(env, observation, advised) == 1
    assert oracle.feedback(env, observation, (advised + 1) % 7) == -1
    env.close()
