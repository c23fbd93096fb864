"""The taxi like gridworld with holes (thesis 5.1.2): passengers, fires, goal, starts and frames."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs.frames import LIT_COLOR, draw_overlay
from envs.grid import PALETTE_INDEX
from envs.taxi import Taxi

UP, RIGHT, DOWN, LEFT = range(4)
CELL = 48
PASSENGERS = [(0, 0), (6, 0), (6, 8)]
GOAL = (0, 8)
FIRES = [(2, 5), (3, 1)]
WALLS = [(0, 3), (1, 3), (4, 6), (5, 0), (5, 1), (5, 3), (5, 6), (6, 3), (6, 6)]
NEXT_TO_FIRE_OR_GOAL = [
    (0, 7),
    (1, 8),
    (1, 5),
    (3, 5),
    (2, 4),
    (2, 6),
    (2, 1),
    (4, 1),
    (3, 0),
    (3, 2),
]


@pytest.fixture
def env():
    return Taxi(render_mode="rgb_array")


def start(env, cell, picked=(0, 0, 0)):
    obs, _ = env.reset(options={"cell": cell, "picked": picked})
    return obs


@pytest.mark.filterwarnings("ignore:.*not having a spec")
def test_passes_gymnasiums_env_checker(env):
    check_env(env)


def test_study_metadata_for_the_taxi_user_study():
    study = Taxi.study
    assert study.env_id == "coachable/Taxi-v0"
    assert [a.name for a in study.actions] == ["up", "right", "down", "left"]
    assert [a.label["en"] for a in study.actions] == ["Up", "Right", "Down", "Left"]
    assert (study.step_wait_ms, study.step_wait_variants_ms) == (1200, (800,))
    assert (study.max_steps, study.interaction_limit) == (200, 20)
    assert study.veto and study.has_success


def test_layout_places_passengers_goal_fires_and_walls(env):
    assert list(env.passengers) == PASSENGERS
    assert env.goal == GOAL and sorted(env.fires) == sorted(FIRES)
    assert sorted(zip(*np.nonzero(env.layout.walls), strict=True)) == sorted(WALLS)
    assert env.observation_space.nvec.tolist() == [7, 9, 2, 2, 2]


@pytest.mark.parametrize(
    ("picked", "reward"),
    [((0, 0, 0), 0.0), ((0, 1, 0), 1.0), ((1, 0, 1), 3.0), ((1, 1, 1), 15.0)],
)
def test_goal_pays_by_passengers_delivered(env, picked, reward):
    start(env, (1, 8), picked)
    _, r, terminated, truncated, info = env.step(UP)
    assert (r, terminated, truncated) == (reward, True, False)
    assert info["delivered"] == sum(picked) and not info["fire"]
    assert info["success"] == (sum(picked) == 3)


def test_fire_ends_the_episode_with_minus_15(env):
    start(env, (3, 0), (1, 1, 1))
    _, r, terminated, _, info = env.step(RIGHT)
    assert (r, terminated, info["fire"], info["success"]) == (-15.0, True, True, False)


def test_stepping_on_a_passenger_picks_them_up_once(env):
    obs = start(env, (0, 1))
    assert obs.tolist() == [0, 1, 0, 0, 0]
    obs, r, terminated, _, info = env.step(LEFT)
    assert obs.tolist() == [0, 0, 1, 0, 0] and r == 0.0 and not terminated
    assert info["picked"] == 1 and "success" not in info
    env.step(RIGHT)
    obs, *_ = env.step(LEFT)
    assert obs.tolist() == [0, 0, 1, 0, 0] and env.step(DOWN)[4]["picked"] == 1


def test_walls_stop_the_taxi_in_front_of_the_passenger_behind_them(env):
    start(env, (4, 0))
    obs, r, *_ = env.step(DOWN)  # (5, 0) is a wall; the passenger at (6, 0) is behind it
    assert obs.tolist() == [4, 0, 0, 0, 0] and r == 0.0
    start(env, (6, 2))
    obs, *_ = env.step(RIGHT)  # (6, 3) is a wall
    assert obs.tolist() == [6, 2, 0, 0, 0]
    obs, *_ = env.step(LEFT)
    obs, *_ = env.step(LEFT)
    assert obs.tolist() == [6, 0, 0, 1, 0]


def test_truncated_after_200_steps(env):
    start(env, (4, 0))
    for step in range(1, 201):
        _, r, terminated, truncated, info = env.step(DOWN)
        assert r == 0.0 and not terminated and truncated == (step == 200)
    assert info["success"] is False


def test_start_cells_are_free_cells_away_from_fires_and_goal():
    env = Taxi()
    taken = set(PASSENGERS) | {GOAL} | set(FIRES) | set(WALLS) | set(NEXT_TO_FIRE_OR_GOAL)
    allowed = {(r, c) for r in range(7) for c in range(9)} - taken
    assert len(allowed) == 38
    seen = set()
    for seed in range(2000):
        obs, info = env.reset(seed=seed)
        seen.add((int(obs[0]), int(obs[1])))
        assert obs[2:].tolist() == [0, 0, 0] and info["picked"] == 0
    assert seen == allowed


def test_same_seed_same_start():
    a, b = Taxi(), Taxi()
    for seed in range(20):
        assert a.reset(seed=seed)[0].tolist() == b.reset(seed=seed)[0].tolist()


@pytest.mark.parametrize("cell", [(0, 3), GOAL, (2, 5), (6, 0), (7, 0)])
def test_reset_refuses_walls_goal_fires_waiting_passengers_and_cells_off_the_map(env, cell):
    with pytest.raises(ValueError):
        env.reset(options={"cell": cell})


def test_reset_on_a_passenger_cell_once_they_are_picked(env):
    assert start(env, (6, 0), (0, 1, 0)).tolist() == [6, 0, 0, 1, 0]


def cells_with(index, colour):
    """The (row, col) of every cell holding at least one pixel of ``colour``."""
    rows, cols = np.nonzero(index == PALETTE_INDEX[colour])
    return set(zip((rows // CELL).tolist(), (cols // CELL).tolist(), strict=True))


def test_frame_shows_taxi_and_the_passengers_still_waiting(env):
    start(env, (0, 1))
    index, palette = env.render_indexed()
    assert index.shape == (7 * CELL, 9 * CELL) and index.dtype == np.uint8
    assert int(index.max()) < len(palette) // 3
    assert cells_with(index, "yellow") == {(0, 1)}
    assert cells_with(index, "green") == set(PASSENGERS) | {GOAL}  # smileys and the flag
    assert cells_with(index, "red") == set(FIRES)
    env.step(LEFT)
    index, _ = env.render_indexed()
    assert cells_with(index, "yellow") == {(0, 0)}
    assert cells_with(index, "green") == {(6, 0), (6, 8), GOAL}


def test_rgb_frame_and_drawn_overlay(env):
    start(env, (4, 4))
    rgb = env.render()
    assert rgb.shape == (7 * CELL, 9 * CELL, 3) and rgb.dtype == np.uint8
    overlay = env.planned_overlay(UP)
    assert (overlay.kind, overlay.x, overlay.y, overlay.lit) == (
        "arrows",
        4 * CELL + 24,
        4 * CELL + 24,
        UP,
    )
    drawn = draw_overlay(rgb, overlay)
    rows, cols = np.nonzero(np.any(drawn != rgb, axis=2))
    assert rows.size > 0
    assert abs(rows - overlay.y).max() <= CELL and abs(cols - overlay.x).max() <= CELL
    assert tuple(drawn[overlay.y - overlay.size, overlay.x]) == LIT_COLOR
