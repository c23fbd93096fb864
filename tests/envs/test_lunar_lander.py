"""Lunar Lander: LunarLander-v3's dynamics, success, the extended view, frames and the oracle."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import SCALE, heuristic
from gymnasium.utils.env_checker import check_env
from PIL import Image

from envs.frames import encode_png, rgb_from_indexed
from envs.lunar_lander import BODY, FLAG, PARTICLE_COLORS, VIEW_H, VIEW_W, LunarLander
from envs.teachers.lunar_lander_oracle import LunarLanderOracle, good_actions

NONE, LEFT_ENGINE, MAIN_ENGINE, RIGHT_ENGINE = 0, 1, 2, 3


@pytest.fixture
def env():
    env = LunarLander(render_mode="rgb_array")
    yield env
    env.close()


@pytest.mark.filterwarnings("ignore:.*not having a spec")
def test_passes_gymnasiums_env_checker(env):
    check_env(env)


def fly_both(policy, seed, render_mode="rgb_array"):
    """Fly ours (with engine particles) and LunarLander-v3 (without) side by side."""
    ours, theirs = LunarLander(render_mode=render_mode), gym.make("LunarLander-v3")
    a, _ = ours.reset(seed=seed)
    b, _ = theirs.reset(seed=seed)
    np.testing.assert_array_equal(a, b)
    for t in range(1000):
        action = policy(t, a)
        a, ra, term_a, trunc_a, info = ours.step(action)
        b, rb, term_b, trunc_b, _ = theirs.step(action)
        np.testing.assert_array_equal(a, b, err_msg=f"step {t}")
        assert ra == rb and term_a == term_b and trunc_a == trunc_b, f"step {t}"
        if term_a or trunc_a:
            return t + 1, term_a, trunc_a, info, ours
    raise AssertionError("episode did not end in 1000 steps")


def test_random_actions_match_lunar_lander_v3():
    actions = np.random.default_rng(4).integers(0, 4, size=1000)
    steps, terminated, _, info, _ = fly_both(lambda t, s: int(actions[t]), seed=4)
    assert terminated and not info["success"]


def test_heuristic_landing_matches_lunar_lander_v3_and_succeeds():
    pilot = LunarLander()  # heuristic() only asks its env for the action type
    steps, terminated, truncated, info, ours = fly_both(
        lambda t, s: int(heuristic(pilot, s)), seed=0
    )
    assert terminated and not truncated and info["success"]
    assert not ours.lander.awake and not ours.game_over


def test_crash_is_no_success(env):
    env.reset(seed=0)
    for _ in range(1000):
        _, reward, terminated, _, info = env.step(NONE)
        if terminated:
            break
    assert terminated and env.game_over
    assert reward == -100 and not info["success"]


def test_episode_is_truncated_after_max_steps():
    env = LunarLander(max_steps=30)
    env.reset(seed=1)
    for _ in range(29):
        assert not env.step(MAIN_ENGINE)[3]
    _, _, terminated, truncated, info = env.step(MAIN_ENGINE)
    assert truncated and not terminated and not info["success"]
    assert LunarLander.study.max_steps == 1000


def test_heuristic_lands_on_the_extended_env_mostly():
    env = LunarLander()
    oracle = LunarLanderOracle()
    successes = 0
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        while True:
            action = oracle.advice(env, obs)
            assert action == heuristic(env, obs)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        successes += info["success"]
    # 93 % over 200 seeds; 20 seeds must give at least 16.
    assert successes >= 16


def test_left_key_pushes_the_lander_left():
    study = LunarLander.study
    assert study.actions[LEFT_ENGINE].keys == ("ArrowLeft",)
    assert study.actions[RIGHT_ENGINE].keys == ("ArrowRight",)
    assert study.actions[MAIN_ENGINE].keys == ("ArrowUp",)
    assert study.noop_action == NONE
    assert [a.name for a in study.actions] == ["none", "left_engine", "main_engine", "right_engine"]
    assert study.step_wait_ms == 63 and study.has_success
    drift = {}
    for action in (NONE, LEFT_ENGINE, RIGHT_ENGINE):
        env = LunarLander()
        env.reset(seed=0)
        for _ in range(10):
            obs, *_ = env.step(action)
        drift[action] = obs
    # Same seed and engine dispersion: only the side engine differs.
    assert drift[LEFT_ENGINE][2] < drift[NONE][2] < drift[RIGHT_ENGINE][2]
    # The left engine tips the lander anticlockwise (its top to the left).
    assert drift[LEFT_ENGINE][4] > drift[NONE][4] > drift[RIGHT_ENGINE][4]


def test_render_is_the_palette_lookup_of_render_indexed(env):
    env.reset(seed=2)
    for _ in range(5):
        env.step(MAIN_ENGINE)
    index, palette = env.render_indexed()
    assert index.shape == (VIEW_H, VIEW_W) == (600, 600) and index.dtype == np.uint8
    rgb = env.render()
    assert rgb.shape == (600, 600, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, rgb_from_indexed(index, palette))
    # Drawing does not age the engine particles: the same state gives the same frame.
    np.testing.assert_array_equal(env.render(), rgb)
    png = Image.open(io.BytesIO(encode_png(env)))
    np.testing.assert_array_equal(np.asarray(png.convert("RGB")), rgb)


def test_bottom_of_the_frame_matches_gymnasiums_picture():
    ours = LunarLander(render_mode="rgb_array")
    theirs = gym.make("LunarLander-v3", render_mode="rgb_array")
    s, _ = ours.reset(seed=3)
    theirs.reset(seed=3)
    for _ in range(40):
        action = int(heuristic(ours, s))
        s, *_ = ours.step(action)
        theirs.step(action)
    a, b = ours.render()[VIEW_H - 400 :], theirs.render()
    theirs.close()
    for color in ((128, 102, 230), (204, 204, 0)):  # the lander's body, the flags
        ours_px, theirs_px = (a == color).all(axis=2), (b == color).all(axis=2)
        overlap = (ours_px & theirs_px).sum() / (ours_px | theirs_px).sum()
        assert overlap > 0.7, color
        shift = np.argwhere(ours_px).mean(axis=0) - np.argwhere(theirs_px).mean(axis=0)
        assert np.abs(shift).max() < 1.0, color
    # Elsewhere only edges differ by a pixel (about 1250 pixels, mostly the terrain's).
    assert (np.abs(a.astype(int) - b).max(axis=2) > 60).sum() < 2000
    # The 200 px added on top are sky.
    assert (ours.render()[: VIEW_H - 400] == 0).all(axis=2).mean() > 0.95


def test_lander_stays_visible_above_gymnasiums_top(env):
    env.reset(seed=1)
    for _ in range(200):
        env.step(MAIN_ENGINE)
        x, y = env.lander_pixel()
        if y < 150:
            break
    assert env.lander.position.y * SCALE > 400 + 50  # above gymnasium's 400 px view
    index, _ = env.render_indexed()
    extended = index[: VIEW_H - 400]
    rows, cols = np.nonzero(extended == BODY)
    assert len(rows) > 200
    assert abs(cols.mean() - x) < 5 and abs(rows.mean() - y) < 10
    # Flames trail below the lander.
    assert (index > FLAG).sum() > 0 and index.max() <= FLAG + PARTICLE_COLORS


def test_planned_overlay_shows_arrows_where_the_action_drives(env):
    env.reset(seed=0)
    x, y = env.lander_pixel()
    overlay = env.planned_overlay(LEFT_ENGINE)
    assert overlay.kind == "arrows"
    assert overlay.slots[LEFT_ENGINE] == "left" and overlay.slots[MAIN_ENGINE] == "up"
    assert overlay.slots[RIGHT_ENGINE] == "right" and overlay.slots[NONE] == "down"
    assert overlay.lit == LEFT_ENGINE and overlay.size == 45
    assert (overlay.x, overlay.y) == (round(x), round(y))


def test_planned_overlay_stays_in_the_frame_when_the_lander_is_above_it(env):
    env.reset(seed=1)
    for _ in range(200):
        env.step(MAIN_ENGINE)
        if env.lander_pixel()[1] < 0:
            break
    assert env.lander_pixel()[1] < 0
    overlay = env.planned_overlay(MAIN_ENGINE)
    assert overlay.y - overlay.size - overlay.size // 3 >= 0


def state(x=0.0, y=0.5, vx=0.0, vy=0.0, angle=0.0, spin=0.0, left=0.0, right=0.0):
    return np.array([x, y, vx, vy, angle, spin, left, right], dtype=np.float32)


def test_oracle_fires_the_main_engine_when_falling_fast():
    oracle = LunarLanderOracle()
    # hover_todo = (0 - 0.5) * 0.5 - (-1.0) * 0.5 = 0.25 > 0.05; angle_todo = 0.
    s = state(vy=-1.0)
    assert oracle.advice(None, s) == MAIN_ENGINE
    assert [oracle.feedback(None, s, a) for a in range(4)] == [-1, -1, 1, -1]


def test_oracle_turns_back_a_lander_leaning_right():
    oracle = LunarLanderOracle()
    # angle_todo = (0 - (-0.3)) * 0.5 = 0.15 > 0.05: turn anticlockwise, the left engine.
    s = state(angle=-0.3)
    assert oracle.advice(None, s) == LEFT_ENGINE
    assert [oracle.feedback(None, s, a) for a in range(4)] == [-1, 1, -1, -1]


def test_oracle_approves_both_corrections_when_both_are_due():
    oracle = LunarLanderOracle()
    # hover_todo 0.25 beats angle_todo 0.15: the heuristic fires the main engine, but turning
    # back with the left engine is a correction it asks for too.
    s = state(vy=-1.0, angle=-0.3)
    assert oracle.advice(None, s) == MAIN_ENGINE
    assert good_actions(s) == {MAIN_ENGINE, LEFT_ENGINE}
    assert [oracle.feedback(None, s, a) for a in range(4)] == [-1, 1, 1, -1]


def test_oracle_wants_nothing_when_hovering_calmly_over_the_pad():
    oracle = LunarLanderOracle()
    s = state(y=0.0)
    assert oracle.advice(None, s) == NONE
    assert [oracle.feedback(None, s, a) for a in range(4)] == [1, -1, -1, -1]


def test_oracle_only_damps_the_fall_after_touchdown():
    oracle = LunarLanderOracle()
    # Legs down: the angle is ignored; hover_todo = 0.2 * 0.5 = 0.1 > 0.05.
    s = state(y=0.0, vy=-0.2, angle=-0.3, left=1.0)
    assert oracle.advice(None, s) == MAIN_ENGINE
    assert good_actions(s) == {MAIN_ENGINE}
    assert LunarLanderOracle.default_probability == 0.1
