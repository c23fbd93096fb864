"""MiniGrid's frames drawn again only where a tile changed are MiniGrid's own, pixel for pixel."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("minigrid")

from minigrid.core.grid import Grid  # noqa: E402
from minigrid.core.world_object import Door  # noqa: E402
from minigrid.envs import EmptyEnv  # noqa: E402

from envs import make_env, resolve_env  # noqa: E402
from envs.adapter import StudyEnv  # noqa: E402
from envs.minigrid_frames import minigrid_frames  # noqa: E402


def assert_frames_are_minigrids(env: StudyEnv, rng: np.random.Generator, episodes: int) -> int:
    """Play ``episodes`` episodes of random actions, each frame compared with MiniGrid's own
    ``render()`` of the same state; the frames compared."""
    frames = 0
    for _ in range(episodes):
        env.reset(seed=int(rng.integers(1 << 31)))
        done = False
        while not done:
            np.testing.assert_array_equal(env.render(), env.inner.render())
            frames += 1
            _, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            done = terminated or truncated
        np.testing.assert_array_equal(env.render(), env.inner.render())
    return frames


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("MiniGrid-DoorKey-5x5-v0", {}),
        ("MiniGrid-Empty-8x8-v0", {"agent_view_size": 5}),
        ("MiniGrid-LavaGapS5-v0", {}),
        ("MiniGrid-KeyCorridorS3R1-v0", {"max_steps": 80}),
    ],
)
def test_every_frame_of_random_episodes_is_minigrids_render(env_id, kwargs):
    seed = int(np.random.SeedSequence().entropy % (1 << 32))
    print("seed", seed)
    env = make_env(f"minigrid:{env_id}", **kwargs)
    assert env._frames is not None  # the incremental path, chosen for MiniGrid
    frames = assert_frames_are_minigrids(env, np.random.default_rng(seed), episodes=3)
    cells = env.inner.unwrapped.width * env.inner.unwrapped.height
    # Most tiles stay from one frame to the next.
    assert 0 < env._frames.drawn < frames * cells / 3


def test_a_door_opened_or_a_wall_removed_behind_the_envs_back_is_drawn():
    env = make_env("minigrid:MiniGrid-DoorKey-8x8-v0")
    env.reset(seed=3)
    grid = env.inner.unwrapped.grid
    for door in [cell for cell in grid.grid if isinstance(cell, Door)]:
        np.testing.assert_array_equal(env.render(), env.inner.render())
        door.is_locked, door.is_open = False, True  # the agent now sees into the next room
        np.testing.assert_array_equal(env.render(), env.inner.render())
    grid.set(1, 0, None)
    np.testing.assert_array_equal(env.render(), env.inner.render())


class DimGrid(Grid):
    """A grid that draws itself darker than MiniGrid does."""

    def render(self, *args, **kwargs):
        return super().render(*args, **kwargs) // 2


class FramedEmpty(EmptyEnv):
    """A MiniGrid env with a frame of its own."""

    def get_frame(self, *args, **kwargs):
        frame = super().get_frame(*args, **kwargs)
        frame[:4] = 255
        return frame


class Flipped(gym.Wrapper):
    """A wrapper that turns the frames upside down."""

    def render(self):
        return self.env.render()[::-1]


def test_what_it_does_not_recognise_renders_as_the_env_does():
    assert minigrid_frames(gym.make("CartPole-v1", render_mode="rgb_array")) is None
    assert minigrid_frames(FramedEmpty(render_mode="rgb_array")) is None
    assert minigrid_frames(Flipped(EmptyEnv(render_mode="rgb_array"))) is None
    assert minigrid_frames(EmptyEnv(render_mode="human")) is None
    own = StudyEnv(resolve_env("minigrid:MiniGrid-Empty-5x5-v0"), FramedEmpty(size=5))
    own.inner.render_mode = own.render_mode = "rgb_array"
    own.reset(seed=0)
    assert own._frames is None and (own.render()[:4] == 255).all()

    env = make_env("minigrid:MiniGrid-DoorKey-5x5-v0")
    env.reset(seed=1)
    minigrid = env.inner.unwrapped
    env.render()
    minigrid.agent_pov = True  # the agent's view: 7 × 7 tiles
    assert env.render().shape == (7 * 32, 7 * 32, 3)
    np.testing.assert_array_equal(env.render(), env.inner.render())
    minigrid.agent_pov, minigrid.tile_size = False, 12
    env.step(2)
    np.testing.assert_array_equal(env.render(), env.inner.render())
    assert env.render().shape == (5 * 12, 5 * 12, 3)
    minigrid.grid.__class__ = DimGrid
    np.testing.assert_array_equal(env.render(), env.inner.render())
    assert env.render().max() < 128
