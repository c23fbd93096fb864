"""The gridworld (thesis 5.1.1): rewards, episode ends, start area, frames and study metadata."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs.frames import LIT_COLOR, draw_overlay
from envs.grid import PALETTE_INDEX
from envs.gridworld import Gridworld

UP, RIGHT, DOWN, LEFT = range(4)
CELL = 48
START_AREA = {(4, 7), (4, 8), (4, 9)}


@pytest.fixture
def env():
    return Gridworld(render_mode="rgb_array")


def start(env, cell):
    obs, _ = env.reset(options={"cell": cell})
    return obs


@pytest.mark.filterwarnings("ignore:.*not having a spec")
def test_passes_gymnasiums_env_checker(env):
    check_env(env)


def test_study_metadata_names_the_four_moves():
    study = Gridworld.study
    assert study.env_id == "coachable/Gridworld-v0"
    assert [a.name for a in study.actions] == ["up", "right", "down", "left"]
    assert [a.label["de"] for a in study.actions] == ["Hoch", "Rechts", "Runter", "Links"]
    assert [a.glyph for a in study.actions] == ["↑", "→", "↓", "←"]
    assert [a.icon for a in study.actions] == [
        "arrow-up",
        "arrow-right",
        "arrow-down",
        "arrow-left",
    ]
    assert [a.keys for a in study.actions] == [
        ("ArrowUp",),
        ("ArrowRight",),
        ("ArrowDown",),
        ("ArrowLeft",),
    ]
    assert (study.step_wait_ms, study.max_steps, study.interaction_limit) == (500, 200, None)
    assert not study.has_success and not study.veto and study.noop_action is None


def test_observation_is_row_and_column(env):
    obs = start(env, (6, 5))
    assert obs.dtype == np.int64 and obs.tolist() == [6, 5]
    assert env.observation_space.nvec.tolist() == [11, 12]
    obs, *_ = env.step(DOWN)
    assert obs.tolist() == [7, 5]


@pytest.mark.parametrize(
    ("cell", "action", "reward", "goal"),
    [
        ((6, 1), DOWN, 50.0, "chest"),
        ((1, 0), UP, 10.0, "coins"),
        ((0, 1), LEFT, 10.0, "coins"),
        ((10, 2), LEFT, 1.0, "coin"),
        ((9, 1), DOWN, 1.0, "coin"),
    ],
)
def test_reaching_a_goal_pays_its_reward_and_ends_the_episode(env, cell, action, reward, goal):
    start(env, cell)
    _, r, terminated, truncated, info = env.step(action)
    assert (r, terminated, truncated, info["goal"]) == (reward, True, False, goal)


def test_other_steps_cost_one_and_walls_stop_the_agent(env):
    start(env, (4, 7))
    obs, r, terminated, _, info = env.step(DOWN)  # (5, 7) is a wall
    assert obs.tolist() == [4, 7] and r == -1.0 and not terminated and info["goal"] is None
    obs, r, *_ = env.step(LEFT)
    assert obs.tolist() == [4, 6] and r == -1.0
    start(env, (3, 11))
    obs, r, *_ = env.step(RIGHT)  # off the map
    assert obs.tolist() == [3, 11] and r == -1.0


def test_the_passage_to_the_chest_takes_nine_steps_from_the_start_area(env):
    start(env, (4, 7))
    path = [LEFT] * 4 + [DOWN, DOWN, LEFT, LEFT, DOWN]
    rewards = [env.step(a)[1] for a in path]
    assert rewards == [-1.0] * 8 + [50.0]


def test_truncated_after_200_steps_without_a_goal(env):
    start(env, (4, 7))
    total = 0.0
    for step in range(1, 201):
        _, r, terminated, truncated, _ = env.step(DOWN)
        total += r
        assert not terminated
        assert truncated == (step == 200)
    assert total == -200.0


def test_start_cells_are_exactly_the_start_area():
    env = Gridworld()
    seen = {tuple(env.reset(seed=seed)[0].tolist()) for seed in range(200)}
    assert seen == START_AREA


def test_same_seed_same_start():
    a, b = Gridworld(), Gridworld()
    for seed in range(20):
        assert a.reset(seed=seed)[0].tolist() == b.reset(seed=seed)[0].tolist()


@pytest.mark.parametrize("cell", [(5, 0), (0, 0), (11, 0)])
def test_reset_refuses_walls_goals_and_cells_off_the_map(env, cell):
    with pytest.raises(ValueError):
        env.reset(options={"cell": cell})


def cells_with(index, colour):
    """The (row, col) of every cell holding at least one pixel of ``colour``."""
    rows, cols = np.nonzero(index == PALETTE_INDEX[colour])
    return set(zip((rows // CELL).tolist(), (cols // CELL).tolist(), strict=True))


def test_frame_shows_the_smiley_where_the_agent_is(env):
    start(env, (4, 8))
    index, palette = env.render_indexed()
    assert index.shape == (11 * CELL, 12 * CELL) and index.dtype == np.uint8
    assert len(palette) % 3 == 0 and int(index.max()) < len(palette) // 3
    assert cells_with(index, "yellow") == {(4, 8)}
    env.step(LEFT)
    assert cells_with(env.render_indexed()[0], "yellow") == {(4, 7)}
    assert cells_with(index, "start") == START_AREA


def test_background_shows_walls_and_goals(env):
    start(env, (4, 8))
    index, _ = env.render_indexed()
    centre = CELL // 2
    assert index[5 * CELL + centre, 0 + centre] == PALETTE_INDEX["wall"]
    assert index[2 * CELL + centre, 5 * CELL + centre] == PALETTE_INDEX["floor"]
    assert cells_with(index, "wood") == {(7, 1)}  # the chest
    assert cells_with(index, "gold") == {(0, 0), (10, 1), (7, 1)}  # coins, coin, chest's lock


def test_rgb_frame_is_the_palette_lookup_of_the_index_frame(env):
    start(env, (4, 8))
    rgb = env.render()
    index, palette = env.render_indexed()
    assert rgb.shape == (11 * CELL, 12 * CELL, 3) and rgb.dtype == np.uint8
    colours = np.frombuffer(palette, dtype=np.uint8).reshape(-1, 3)
    assert np.array_equal(rgb, colours[index])


def test_overlay_points_from_the_agents_cell_centre(env):
    start(env, (4, 8))
    overlay = env.planned_overlay(RIGHT)
    assert (overlay.kind, overlay.x, overlay.y) == ("arrows", 8 * CELL + 24, 4 * CELL + 24)
    assert overlay.size == 19 and overlay.slots == ("up", "right", "down", "left")
    assert overlay.lit == RIGHT
    assert env.planned_overlay(None).lit is None


def test_drawn_overlay_changes_pixels_around_the_agent_only(env):
    start(env, (2, 5))
    rgb = env.render()
    overlay = env.planned_overlay(RIGHT)
    drawn = draw_overlay(rgb, overlay)
    rows, cols = np.nonzero(np.any(drawn != rgb, axis=2))
    assert rows.size > 0
    assert abs(rows - overlay.y).max() <= CELL and abs(cols - overlay.x).max() <= CELL
    assert tuple(drawn[overlay.y, overlay.x + overlay.size]) == LIT_COLOR
