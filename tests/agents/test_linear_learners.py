"""The linear learners of the three channels (thesis 3.2): updates computed by hand."""

import pickle

import numpy as np
import pytest

from agents.features import TileCoding
from agents.learners.advice import Advice, SRLTable
from agents.learners.sarsa import SarsaLambda
from agents.learners.tamer import Tamer

PHI_1 = np.array([1.0, 0.0, 1.0])
PHI_2 = np.array([0.0, 1.0, 1.0])
PHI_3 = np.array([1.0, 1.0, 0.0])


def test_sarsa_two_steps_with_replacing_traces():
    sarsa = SarsaLambda(3, 2, alpha=0.5, gamma=0.9, lam=0.8, traces="replacing")
    # Step 1: eps = 1 + 0.9 * Q(s2, 1) - Q(s1, 0) = 1; e[0] = phi_1; theta[0] = 0.5 * phi_1.
    sarsa.update(PHI_1, 0, 1.0, PHI_2, 1, False)
    assert sarsa.e == pytest.approx(np.array([[1, 0, 1], [0, 0, 0]]))
    assert sarsa.model.theta == pytest.approx(np.array([[0.5, 0, 0.5], [0, 0, 0]]))
    # Step 2: Q(s2, 1) = 0, Q(s3, 0) = 0.5, so eps = 0 + 0.9 * 0.5 - 0 = 0.45. The traces decay by
    # gamma * lam = 0.72 and row 1 takes phi_2; theta += 0.5 * 0.45 * e.
    sarsa.update(PHI_2, 1, 0.0, PHI_3, 0, False)
    assert sarsa.e == pytest.approx(np.array([[0.72, 0, 0.72], [0, 1, 1]]))
    assert sarsa.model.theta == pytest.approx(
        np.array([[0.5 + 0.225 * 0.72, 0, 0.5 + 0.225 * 0.72], [0, 0.225, 0.225]])
    )
    assert sarsa.values(PHI_3) == pytest.approx([0.662, 0.225])


@pytest.mark.parametrize(
    ("traces", "row"), [("replacing", [1.0, 1.0, 0.72]), ("accumulating", [1.72, 1.0, 0.72])]
)
def test_sarsa_trace_kinds_on_a_revisited_feature(traces, row):
    sarsa = SarsaLambda(3, 2, alpha=0.5, gamma=0.9, lam=0.8, traces=traces)
    sarsa.update(PHI_1, 0, 1.0, PHI_3, 0, False)
    # Decayed row 0 is (0.72, 0, 0.72); phi_3 = (1, 1, 0) replaces or adds.
    sarsa.update(PHI_3, 0, 0.0, PHI_2, 1, False)
    assert sarsa.e[0] == pytest.approx(row)


def test_sarsa_accumulates_its_traces_by_default_as_the_thesis_writes():
    # 3.2.1: xi = gamma lambda xi + grad Q; every environment's SARSA says so in its config.
    from agents.registry import resolve_config

    assert SarsaLambda(3, 2).traces == "accumulating"
    for env in ("gridworld", "taxi", "mountain_car"):
        assert resolve_config("sarsa", env)["q"]["traces"] == "accumulating"


def test_sarsa_terminal_and_truncated_bootstraps():
    sarsa = SarsaLambda(3, 2, alpha=0.5, gamma=0.9, lam=0.8)
    sarsa.model.theta[:] = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]
    # Terminal: eps = -1 - Q(s1, 0) = -1 - 1 = -2; theta[0] += 0.5 * -2 * phi_1.
    sarsa.update(PHI_1, 0, -1.0, PHI_3, 0, True)
    assert sarsa.model.theta[0] == pytest.approx([0.0, 0.0, -1.0])
    sarsa.begin_episode()
    assert not sarsa.e.any()
    # Truncated without a next action: bootstrap max_a Q(s3, a) = max(0, 2) = 2;
    # eps = 0 + 0.9 * 2 - Q(s2, 1) = 1.8 - 2 = -0.2.
    sarsa.update(PHI_2, 1, 0.0, PHI_3, None, False)
    assert sarsa.model.theta[1] == pytest.approx([0.0, 1.9, -0.1])


def test_sarsa_init_sets_the_initial_q_of_tile_coding():
    tiles = TileCoding([0, 0], [1, 1], n_tilings=8, tiles_per_dim=4)
    phi = tiles([0.3, 0.6])
    explicit = SarsaLambda(tiles.n_features, 3, init=-120.0, feature_sum=tiles.constant_sum)
    assert explicit.model.theta[0, 0] == pytest.approx(-15.0)
    assert explicit.values(phi) == pytest.approx([-120.0] * 3)
    # Without feature_sum, the first feature vector's sum (8) sets the weights.
    implicit = SarsaLambda(tiles.n_features, 3, init=-120.0)
    assert implicit.values(phi) == pytest.approx([-120.0] * 3)
    assert implicit.values(tiles([0.9, 0.1])) == pytest.approx([-120.0] * 3)


def test_tamer_update_on_credited_features():
    tamer = Tamer(3, 2, alpha=0.5)
    credited = [(PHI_1, 0, 0.25), (PHI_2, 0, 0.5), (PHI_3, 1, 0.25)]
    # x_0 = 0.25 phi_1 + 0.5 phi_2 = (0.25, 0.5, 0.75), x_1 = 0.25 phi_3; eps = 1 - 0 = 1.
    tamer.update(1.0, credited)
    assert tamer.model.theta == pytest.approx(np.array([[0.125, 0.25, 0.375], [0.125, 0.125, 0.0]]))
    # F(phi_1, 0) = 0.125 + 0.375 = 0.5, eps = -1 - 0.5 = -1.5, theta[0] -= 0.75 phi_1.
    tamer.update(-1.0, [(PHI_1, 0, 1.0)])
    assert tamer.model.theta[0] == pytest.approx([-0.625, 0.25, -0.375])
    assert tamer.values(PHI_3) == pytest.approx([-0.375, 0.25])


def test_tamer_ignores_empty_credit_and_idle_steps():
    tamer = Tamer(3, 2, alpha=0.5)
    tamer.update(1.0, [])
    tamer.idle()
    tamer.begin_episode()
    assert not tamer.model.theta.any()


def test_advice_update_on_the_squared_error_over_actions():
    advice = Advice(2, 3, alpha=0.5)
    phi = np.array([1.0, 0.5])
    # Targets (0, 0, 1), values 0: only row 2 moves, by 0.5 * 1 * phi.
    advice.update(phi, 2)
    assert advice.model.theta == pytest.approx(np.array([[0, 0], [0, 0], [0.5, 0.25]]))
    # Now A(phi) = (0, 0, 0.625); targets (1, 0, 0), errors (1, 0, -0.625).
    advice.update(phi, 0)
    assert advice.model.theta == pytest.approx(
        np.array([[0.5, 0.25], [0, 0], [0.5 - 0.3125, 0.25 - 0.15625]])
    )
    assert advice.values(phi) == pytest.approx([0.625, 0.0, 0.234375])


def test_srl_table_advice_is_used_once():
    table = SRLTable(3)
    phi = np.ones(4)
    assert table.values(phi).tolist() == [0.0, 0.0, 0.0]
    table.update(phi, 1)
    assert table.advised == 1
    assert table.values(phi).tolist() == [0.0, 1.0, 0.0]
    table.consume()
    assert table.advised is None
    assert table.values(phi).tolist() == [0.0, 0.0, 0.0]
    table.update(phi, 2)
    table.idle()
    assert table.values(phi).tolist() == [0.0, 0.0, 0.0]
    table.update(phi, 0)
    table.begin_episode()
    assert table.advised is None
    with pytest.raises(ValueError, match="outside"):
        table.update(phi, 3)


def _trained(kind: str):
    phi = [PHI_1, PHI_2, PHI_3]
    if kind == "sarsa":
        learner = SarsaLambda(3, 2, alpha=0.3, gamma=0.9, lam=0.8, init=-1.0)
        learner.update(phi[0], 0, 1.0, phi[1], 1, False)
        return learner, lambda lr: lr.update(phi[1], 1, -1.0, phi[2], 0, False)
    if kind == "tamer":
        learner = Tamer(3, 2, alpha=0.3)
        learner.update(1.0, [(phi[0], 0, 0.5), (phi[1], 1, 0.5)])
        return learner, lambda lr: lr.update(-1.0, [(phi[2], 1, 1.0)])
    if kind == "advice":
        learner = Advice(3, 2, alpha=0.3)
        learner.update(phi[0], 1)
        return learner, lambda lr: lr.update(phi[2], 0)
    learner = SRLTable(2)
    learner.update(phi[0], 1)
    return learner, lambda lr: lr.consume()


@pytest.mark.parametrize("kind", ["sarsa", "tamer", "advice", "srl_table"])
def test_pickle_round_trip_keeps_values_and_learning(kind):
    learner, more = _trained(kind)
    again = pickle.loads(pickle.dumps(learner))
    for phi in (PHI_1, PHI_2, PHI_3):
        assert np.array_equal(again.values(phi), learner.values(phi))
    more(learner)
    more(again)
    for phi in (PHI_1, PHI_2, PHI_3):
        assert np.array_equal(again.values(phi), learner.values(phi))
