"""Weight rules and fusion, pinned with numbers computed by hand (thesis 3.1)."""

import numpy as np
import pytest

from agents.fusion import (
    action_biasing,
    argmax_random,
    control_sharing,
    control_sharing_probabilities,
)
from agents.weights import (
    AdviceGate,
    FixedWeights,
    SimultaneousTraces,
    weight_rule_from_config,
)

ALL = np.ones(3, dtype=bool)


def test_sim_tamer_trace_update_and_weight_by_hand():
    rule = SimultaneousTraces(channels=("f",), lambda_sim=0.9, a=0.7, c={"f": 50.0})
    phi = np.array([1.0, 0.5, 0.0])
    phis = {"f": phi, "q": phi}
    assert rule.weights(phis, False) == {"q": 1.0, "f": 0.0}
    rule.step(phis, feedback=True, advice=False)
    # xi = min(0 + 0.7 * [1, .5, 0], 1) = [.7, .35, 0]
    np.testing.assert_allclose(rule.xi["f"], [0.7, 0.35, 0.0])
    # w_F = 50 * (.7 * 1 + .35 * .5) / 1.5 = 50 * .875 / 1.5
    assert rule.weights(phis, False)["f"] == pytest.approx(50 * 0.875 / 1.5)
    rule.step(phis, feedback=True, advice=False)
    # xi = min([1.4, .7, 0], 1) = [1, .7, 0]
    np.testing.assert_allclose(rule.xi["f"], [1.0, 0.7, 0.0])
    rule.step(phis, feedback=False, advice=False)
    np.testing.assert_allclose(rule.xi["f"], [0.9, 0.63, 0.0])
    assert rule.weights(phis, False) == {
        "q": 1.0,
        "f": pytest.approx(50 * (0.9 + 0.63 * 0.5) / 1.5),
    }


def test_sim_advice_traces_rise_only_on_advice():
    rule = SimultaneousTraces(channels=("a",), lambda_sim=0.5, a=0.7, c={"a": 10.0})
    phi = np.array([0.0, 1.0])
    phis = {"a": phi}
    rule.step(phis, feedback=True, advice=False)
    np.testing.assert_allclose(rule.xi["a"], [0.0, 0.0])
    rule.step(phis, feedback=False, advice=True)
    assert rule.weights(phis, False)["a"] == pytest.approx(10 * 0.7)


def test_advised_tamer_traces_never_decay_and_weights_sum_to_one():
    rule = weight_rule_from_config(
        {
            "kind": "traces",
            "channels": ["f", "a"],
            "decay": False,
            "use_q": False,
            "a": 0.7,
            "c": {"f": 50.0, "a": 50.0},
        }
    )
    phi_f = np.array([1.0, 1.0])
    phi_a = np.array([1.0, 0.0])
    phis = {"f": phi_f, "a": phi_a}
    # Before any interaction: equal shares, no Q.
    assert rule.weights(phis, False) == {"q": 0.0, "f": 0.5, "a": 0.5}
    rule.step(phis, feedback=True, advice=False)
    for _ in range(10):
        rule.step(phis, feedback=False, advice=False)
    np.testing.assert_allclose(rule.xi["f"], [0.7, 0.7])  # no decay
    # raw w_F = 50 * 1.4 / 2 = 35, raw w_A = 0 -> normalised 1, 0
    assert rule.weights(phis, False) == {"q": 0.0, "f": 1.0, "a": 0.0}
    rule.step(phis, feedback=False, advice=True)
    # raw w_A = 50 * .7 / 1 = 35 -> 0.5 / 0.5
    w = rule.weights(phis, False)
    assert w["f"] == pytest.approx(0.5) and w["a"] == pytest.approx(0.5)
    assert w["f"] + w["a"] == pytest.approx(1.0)


def test_srl_and_supervised_advice_gates():
    srl = AdviceGate(default="q", advised="a")
    assert srl.weights({}, advised_now=True) == {"a": 1.0, "q": 0.0}
    assert srl.weights({}, advised_now=False) == {"a": 0.0, "q": 1.0}
    sup = AdviceGate(default="a", advised="a_s")
    assert sup.weights({}, advised_now=True) == {"a_s": 1.0, "a": 0.0}
    assert sup.weights({}, advised_now=False) == {"a_s": 0.0, "a": 1.0}


@pytest.mark.parametrize(
    ("w_f", "w_a", "p_q", "p_f", "p_a"),
    [
        (1.0, 0.0, 0.0, 1.0, 0.0),  # TAMER: always F
        (0.3, 0.0, 0.7, 0.3, 0.0),  # Sim TAMER with a small weight
        (5.0, 0.0, 0.0, 1.0, 0.0),  # a large weight saturates at 1
        (0.2, 0.2, 0.6, 0.2, 0.2),  # min(w, w / (w_F + w_A)) = w while w_F + w_A < 1
        (2.0, 6.0, 0.0, 0.25, 0.75),  # large weights: the ratio
        (0.5, 0.5, 0.0, 0.5, 0.5),
    ],
)
def test_control_sharing_probabilities(w_f, w_a, p_q, p_f, p_a):
    probs = control_sharing_probabilities({"q": 1.0, "f": w_f, "a": w_a})
    assert probs["q"] == pytest.approx(p_q)
    assert probs.get("f", 0.0) == pytest.approx(p_f)
    assert probs.get("a", 0.0) == pytest.approx(p_a)


def test_control_sharing_follows_models_with_those_frequencies():
    rng = np.random.default_rng(0)
    values = {
        "q": np.array([1.0, 0.0, 0.0]),
        "f": np.array([0.0, 1.0, 0.0]),
        "a": np.array([0.0, 0.0, 1.0]),
    }
    weights = {"q": 1.0, "f": 0.2, "a": 0.3}
    picks = np.bincount(
        [control_sharing(values, weights, rng, ALL) for _ in range(20_000)], minlength=3
    )
    np.testing.assert_allclose(picks / picks.sum(), [0.5, 0.2, 0.3], atol=0.015)


def test_action_biasing_adds_weighted_models():
    rng = np.random.default_rng(0)
    values = {"q": np.array([-120.0, -119.0, -121.0]), "f": np.array([0.0, -1.0, 1.0])}
    # -120, -119 - 0.5 * 2, -121 + 2 * 1: with w_F = 2 -> [-120, -121, -119] -> action 2
    assert action_biasing(values, {"q": 1.0, "f": 2.0}, rng, ALL) == 2
    assert action_biasing(values, {"q": 1.0, "f": 0.0}, rng, ALL) == 1


def test_argmax_breaks_ties_at_random_and_respects_mask():
    rng = np.random.default_rng(1)
    picks = {argmax_random(np.array([1.0, 1.0, 0.0]), rng, ALL) for _ in range(50)}
    assert picks == {0, 1}
    mask = np.array([False, True, True])
    assert argmax_random(np.array([5.0, 1.0, 0.0]), rng, mask) == 1


def test_fixed_weights_and_config_errors():
    assert FixedWeights(f=1.0).weights({}, False) == {"q": 0.0, "f": 1.0, "a": 0.0}
    with pytest.raises(ValueError, match="lamda_sim"):
        weight_rule_from_config({"kind": "traces", "lamda_sim": 0.9})
    with pytest.raises(ValueError, match="unknown kind"):
        weight_rule_from_config({"kind": "sometimes"})


def test_the_weight_c_comes_with_the_fusion_unless_set():
    from agents.registry import resolve_config

    # 5.3.3: C = 50 with Action Biasing, C = 2 with Control Sharing.
    assert resolve_config("sim_tamer", "lunar_lander")["weights"]["c"] == {"f": 50.0}
    assert resolve_config("sim_tamer", "lunar_lander", {"fusion": "cs"})["weights"]["c"] == {
        "f": 2.0
    }
    cs = resolve_config("sim", "mountain_car", {"fusion": "cs", "weights": {"c": {"f": 3.0}}})
    assert cs["weights"]["c"] == {"f": 3.0, "a": 2.0}
