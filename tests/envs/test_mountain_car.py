"""Mountain Car: MountainCar-v0's dynamics, the 200-step limit, success, frames and the oracle."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs.frames import rgb_from_indexed
from envs.mountain_car import BLACK, HEIGHT, WIDTH, MountainCar
from envs.teachers.mountain_car_oracle import VALLEY_BOTTOM, MountainCarOracle

LEFT, NONE, RIGHT = 0, 1, 2


@pytest.fixture
def env():
    env = MountainCar(render_mode="rgb_array")
    yield env
    env.close()


@pytest.mark.filterwarnings("ignore:.*not having a spec")
def test_passes_gymnasiums_env_checker(env):
    check_env(env)


def run_both(actions, seed):
    ours, theirs = MountainCar(), gym.make("MountainCar-v0")
    a, _ = ours.reset(seed=seed)
    b, _ = theirs.reset(seed=seed)
    np.testing.assert_array_equal(a, b)
    for t, action in enumerate(actions):
        a, ra, term_a, trunc_a, info = ours.step(action)
        b, rb, term_b, trunc_b, _ = theirs.step(action)
        np.testing.assert_array_equal(a, b, err_msg=f"step {t}")
        assert (ra, term_a, trunc_a) == (rb, term_b, trunc_b), f"step {t}"
        if term_a or trunc_a:
            return t + 1, term_a, info
    raise AssertionError("episode did not end")


def test_random_actions_match_mountain_car_v0_until_truncation():
    actions = np.random.default_rng(7).integers(0, 3, size=200)
    steps, terminated, info = run_both([int(a) for a in actions], seed=7)
    assert (steps, terminated, info["success"]) == (200, False, False)


def test_swinging_actions_match_mountain_car_v0_until_the_flag():
    # The oracle's swing, recorded on gymnasium's own env, then replayed on both.
    oracle, recorder = MountainCarOracle(), gym.make("MountainCar-v0")
    obs, _ = recorder.reset(seed=11)
    actions = []
    for _ in range(200):
        actions.append(oracle.advice(None, obs))
        obs, _, terminated, _, _ = recorder.step(actions[-1])
        if terminated:
            break
    steps, terminated, info = run_both(actions, seed=11)
    assert terminated and info["success"]
    assert steps == len(actions) < 200


def test_episode_is_truncated_after_200_steps(env):
    env.reset(seed=0)
    for _ in range(199):
        _, reward, terminated, truncated, info = env.step(NONE)
        assert reward == -1.0 and not terminated and not truncated
    _, _, terminated, truncated, info = env.step(NONE)
    assert truncated and not terminated and not info["success"]
    assert env.study.max_steps == 200


def test_reaching_the_flag_is_a_success(env):
    env.reset(seed=0)
    env.state = np.array([0.49, 0.02])
    # v' = 0.02 + 0.001 - 0.0025 cos(1.47) = 0.021 - 0.0002516 = 0.0207484; x' = 0.5107484.
    obs, reward, terminated, truncated, info = env.step(RIGHT)
    assert obs[0] == pytest.approx(0.5107484, abs=1e-6)
    assert obs[1] == pytest.approx(0.0207484, abs=1e-6)
    assert terminated and info["success"] and reward == -1.0


def test_reset_restarts_the_step_count(env):
    env.reset(seed=0)
    for _ in range(150):
        env.step(NONE)
    _, info = env.reset(seed=1)
    assert info["success"] is False
    for _ in range(199):
        assert not env.step(NONE)[3]


def test_study_metadata():
    study = MountainCar.study
    assert [a.name for a in study.actions] == ["left", "none", "right"]
    labels = [a.label["de"].replace("\u00ad", "") for a in study.actions]  # without soft hyphens
    assert labels == ["Links", "Nicht beschleunigen", "Rechts"]
    assert [a.glyph for a in study.actions] == ["←", "•", "→"]
    assert [a.keys for a in study.actions] == [("ArrowLeft",), ("ArrowDown",), ("ArrowRight",)]
    assert study.noop_action == NONE
    assert study.step_wait_ms == 68 and study.has_success
    assert study.env_id == "coachable/MountainCar-v0"


def test_render_is_the_palette_lookup_of_render_indexed(env):
    env.reset(seed=2)
    index, palette = env.render_indexed()
    assert index.shape == (HEIGHT, WIDTH) and index.dtype == np.uint8
    rgb = env.render()
    assert rgb.shape == (400, 600, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, rgb_from_indexed(index, palette))


@pytest.mark.parametrize("position", [-1.1, -0.52, 0.0, 0.45])
def test_frame_matches_gymnasiums_picture(position):
    ours = MountainCar(render_mode="rgb_array")
    theirs = gym.make("MountainCar-v0", render_mode="rgb_array")
    ours.reset(seed=0)
    theirs.reset(seed=0)
    ours.state = theirs.unwrapped.state = np.array([position, 0.0])
    a, b = ours.render(), theirs.render()
    theirs.close()
    # Same scale, track, car, wheels and flag: only edges differ (about 470 pixels here; the
    # car drawn 0.05 further right would differ in more than 1400).
    differing = np.abs(a.astype(int) - b).max(axis=2) > 60
    assert differing.sum() < 800


def test_car_is_drawn_at_its_position(env):
    env.reset(seed=0)
    env.state = np.array([-0.9, 0.0])
    x, y = env.car_pixel()
    assert x == pytest.approx((-0.9 + 1.2) * 600 / 1.8)
    index, _ = env.render_indexed()
    rows, cols = np.nonzero(index[:, :] == BLACK)
    near = (abs(cols - x) < 30) & (rows < y) & (rows > y - 45)
    assert near.sum() > 300


def test_planned_overlay_is_a_segment_box_under_the_car(env):
    env.reset(seed=0)
    x, y = env.car_pixel()
    overlay = env.planned_overlay(RIGHT)
    assert overlay.kind == "segments"
    assert overlay.slots == ("left", "none", "right") and overlay.lit == RIGHT
    assert abs(overlay.x - x) <= 1 and overlay.y > y
    assert overlay.size == 60 and overlay.y < HEIGHT
    assert env.planned_overlay(None).lit is None


def test_oracle_moving_left_advises_left():
    oracle = MountainCarOracle()
    state = np.array([-0.5, -0.01], dtype=np.float32)
    assert oracle.advice(None, state) == LEFT
    assert oracle.feedback(None, state, LEFT) == 1
    assert oracle.feedback(None, state, NONE) == -1
    assert oracle.feedback(None, state, RIGHT) == -1


def test_oracle_moving_right_advises_right():
    oracle = MountainCarOracle()
    state = np.array([-0.9, 0.03])
    assert oracle.advice(None, state) == RIGHT
    assert [oracle.feedback(None, state, a) for a in (LEFT, NONE, RIGHT)] == [-1, -1, 1]


def test_oracle_at_rest_follows_the_slope_towards_the_valley_bottom():
    oracle = MountainCarOracle()
    # The bottom of sin(3x) is at x = -pi/6 = -0.5236: just left of it the car rolls right.
    assert abs(VALLEY_BOTTOM + math.pi / 6) < 1e-12
    assert oracle.advice(None, np.array([-0.53, 0.0])) == RIGHT
    assert oracle.advice(None, np.array([-0.52, 0.0])) == LEFT
    assert oracle.advice(None, np.array([-0.8, 0.0])) == RIGHT
    assert oracle.advice(None, np.array([-0.3, 0.0])) == LEFT
    assert oracle.advice(None, np.array([VALLEY_BOTTOM, 0.0])) == RIGHT
    assert MountainCarOracle.default_probability == 0.05


def test_following_the_oracle_reaches_the_flag(env):
    oracle = MountainCarOracle()
    obs, _ = env.reset(seed=5)
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(oracle.advice(env, obs))
        if terminated or truncated:
            break
    assert terminated and info["success"]
