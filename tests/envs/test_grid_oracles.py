"""The grid oracles (thesis 5.1.1, 5.1.2) on hand-picked states, and the planning under them."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.wrappers import RecordEpisodeStatistics

from envs.grid import Layout, bfs_distances, value_iteration
from envs.gridworld import Gridworld
from envs.taxi import Taxi
from envs.teachers.grid_oracles import GridworldOracle, TaxiOracle

UP, RIGHT, DOWN, LEFT = range(4)


def feedback_all(oracle, env, state):
    return [oracle.feedback(env, np.array(state), a) for a in range(4)]


def run(env, policy, cell, picked=None, steps=200):
    """Follow ``policy(obs)`` from ``cell``; the return, step count and last info."""
    options = {"cell": cell} if picked is None else {"cell": cell, "picked": picked}
    obs, _ = env.reset(options=options)
    total = 0.0
    for n in range(1, steps + 1):
        obs, r, terminated, truncated, info = env.step(policy(obs))
        total += r
        if terminated or truncated:
            return total, n, info
    return total, steps, info


# -- planning machinery --------------------------------------------------------------------------


def test_bfs_goes_around_walls():
    layout = Layout.parse(
        """
        ...
        .#.
        .#.
        """
    )
    d = bfs_distances(layout.walls, [(2, 0)])
    assert d[2, 2] == 6.0 and d[0, 1] == 3.0 and d[1, 1] == np.inf


def test_value_iteration_on_a_chain_by_hand():
    # States 0 - 1 - 2; action 0 goes left, action 1 right; leaving 2 rightwards pays 10 and ends.
    next_state = np.array([[0, 1], [0, 2], [1, 2]])
    reward = np.array([[-1.0, -1.0], [-1.0, -1.0], [-1.0, 10.0]])
    terminal = np.array([[False, False], [False, False], [False, True]])
    values, policy = value_iteration(next_state, reward, terminal, gamma=1.0)
    assert values == pytest.approx([8.0, 9.0, 10.0])
    assert policy.tolist() == [1, 1, 1]
    values, _ = value_iteration(next_state, reward, terminal, gamma=0.5)
    assert values == pytest.approx([-1 + 0.5 * (-1 + 0.5 * 10), -1 + 0.5 * 10, 10.0])


def test_value_iteration_breaks_ties_by_action_order():
    next_state = np.array([[1, 1, 1], [1, 1, 1]])
    reward = np.array([[0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    terminal = np.ones((2, 3), dtype=bool)
    assert value_iteration(next_state, reward, terminal, gamma=1.0)[1].tolist() == [1, 0]


# -- gridworld -----------------------------------------------------------------------------------


@pytest.fixture
def gridworld():
    return Gridworld()


def test_grid_oracles_interact_at_half_the_steps():
    assert GridworldOracle.default_probability == 0.5
    assert TaxiOracle.default_probability == 0.5


def test_one_step_from_the_chest(gridworld):
    oracle = GridworldOracle()
    state = (6, 1)  # the chest is right below
    assert oracle.advice(gridworld, np.array(state)) == DOWN
    # Up and left run into walls; right leads away from the chest.
    assert feedback_all(oracle, gridworld, state) == [-1, -1, 1, -1]


def test_advice_leads_from_every_start_cell_to_the_chest_by_the_shortest_way(gridworld):
    oracle = GridworldOracle()
    for cell, steps in [((4, 7), 9), ((4, 8), 10), ((4, 9), 11)]:
        total, n, info = run(gridworld, lambda s: oracle.advice(gridworld, s), cell)
        assert (info["goal"], n, total) == ("chest", steps, 50.0 - (steps - 1))


def test_feedback_leads_from_the_start_area_to_the_chest(gridworld):
    oracle = GridworldOracle()

    def first_good(state):
        return next(a for a in range(4) if oracle.feedback(gridworld, state, a) == 1)

    for cell in gridworld.start_cells:
        _, _, info = run(gridworld, first_good, cell)
        assert info["goal"] == "chest"


def test_following_good_feedback_reaches_a_goal_from_every_cell(gridworld):
    oracle = GridworldOracle()
    free = [(int(r), int(c)) for r, c in np.argwhere(~gridworld.layout.walls)]
    for cell in (c for c in free if c not in gridworld.goals):
        for choice in (min, max):  # the first and the last of the actions judged good

            def good(state, choice=choice):
                return choice(a for a in range(4) if oracle.feedback(gridworld, state, a) == 1)

            _, n, info = run(gridworld, good, cell)
            assert info["goal"] is not None, cell
            assert n == oracle.plan(gridworld).distances[cell]


def test_feedback_wants_the_nearest_goal_while_advice_wants_the_best(gridworld):
    oracle = GridworldOracle()
    state = (10, 2)  # the coin is one step left; the chest is 12 steps away, worth 50 - 11
    assert feedback_all(oracle, gridworld, state) == [-1, -1, -1, 1]
    assert oracle.advice(gridworld, np.array(state)) == RIGHT


def test_oracle_unwraps_and_plans_once_per_layout(gridworld):
    oracle = GridworldOracle()
    wrapped = RecordEpisodeStatistics(gridworld)
    assert oracle.advice(wrapped, np.array([6, 1])) == DOWN
    assert oracle.feedback(wrapped, [6, 1], DOWN) == 1
    assert oracle.plan(Gridworld()) is oracle.plan(wrapped)


# -- taxi ----------------------------------------------------------------------------------------


@pytest.fixture
def taxi():
    return Taxi()


def test_passenger_behind_a_wall_is_reached_around_it(taxi):
    oracle = TaxiOracle()
    state = (4, 0, 1, 0, 1)  # only the passenger at (6, 0) waits, behind the wall at (5, 0)
    assert oracle.advice(taxi, np.array(state)) == RIGHT
    # Down runs into the wall, up and left lead away: (4, 0) is 6 steps from the passenger.
    assert feedback_all(oracle, taxi, state) == [-1, 1, -1, -1]
    total, n, info = run(taxi, lambda s: oracle.advice(taxi, s), (4, 0), (1, 0, 1), steps=6)
    assert n == 6 and info["picked"] == 3 and total == 0.0


def test_feedback_treats_fires_as_walls(taxi):
    oracle = TaxiOracle()
    state = (
        3,
        2,
        1,
        0,
        1,
    )  # the straight way left to the passenger at (6, 0) is the fire at (3, 1)
    assert feedback_all(oracle, taxi, state) == [-1, -1, 1, -1]
    assert oracle.advice(taxi, np.array(state)) == DOWN


def test_feedback_keeps_off_the_goal_while_passengers_wait(taxi):
    oracle = TaxiOracle()
    assert oracle.feedback(taxi, np.array([1, 8, 0, 0, 0]), UP) == -1
    assert oracle.feedback(taxi, np.array([1, 8, 1, 1, 1]), UP) == 1


def test_with_everyone_aboard_the_oracle_heads_straight_to_the_goal(taxi):
    oracle = TaxiOracle()
    assert oracle.advice(taxi, np.array([1, 8, 1, 1, 1])) == UP
    distances = oracle.plan(taxi).distances[0b111]
    free = [(int(r), int(c)) for r, c in np.argwhere(taxi.layout.chars == ".")]
    for cell in free:
        total, n, info = run(taxi, lambda s: oracle.advice(taxi, s), cell, (1, 1, 1))
        assert (total, info["success"], n) == (15.0, True, distances[cell]), cell


def test_advice_delivers_all_three_from_every_start_cell(taxi):
    oracle = TaxiOracle()
    for cell in taxi.start_cells:
        total, _, info = run(taxi, lambda s: oracle.advice(taxi, s), cell)
        assert total == 15.0 and info["success"], cell


def test_advice_never_drives_into_a_fire(taxi):
    policy = TaxiOracle().plan(taxi).policy
    free = [(int(r), int(c)) for r, c in np.argwhere(~taxi.layout.walls)]
    for cell in free:
        for flags in range(8):
            assert taxi.layout.move(cell, int(policy[(*cell, flags)])) not in taxi.fires
