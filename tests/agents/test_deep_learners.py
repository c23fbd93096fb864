"""Double DQN, DeepTAMER and DeepAdvice (thesis 3.2): targets, losses, replay, seeds, pickling."""

from __future__ import annotations

import pickle
from collections.abc import Callable

import numpy as np
import pytest
import torch

from agents.learners.deep_advice import DeepAdvice
from agents.learners.deep_tamer import DeepTamer, weighted_feedback_loss
from agents.learners.dqn import DoubleDQN
from agents.networks import MLP, build_mlp
from agents.replay import ReplayMemory

GAMMA = 0.99


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """One intra-op thread: fastest for networks this small, and immune to a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def set_parameters(network: MLP, layers: list[tuple[list, list]]) -> None:
    """Overwrite the (weight, bias) of each Linear layer, weight given as (out, in)."""
    linears = [m for m in network.layers if isinstance(m, torch.nn.Linear)]
    assert len(linears) == len(layers)
    with torch.no_grad():
        for linear, (weight, bias) in zip(linears, layers, strict=True):
            linear.weight.copy_(torch.tensor(weight, dtype=torch.float32))
            linear.bias.copy_(torch.tensor(bias, dtype=torch.float32))


# A 2-2-2 ReLU network computing relu(phi): Q(phi) = (relu(phi_0), relu(phi_1)).
RELU_IDENTITY = [([[1, 0], [0, 1]], [0, 0]), ([[1, 0], [0, 1]], [0, 0])]
# Q'(phi) = (2 relu(phi_0), -relu(phi_1) + 0.5): it disagrees with RELU_IDENTITY on the best action.
TARGET = [([[1, 0], [0, 1]], [0, 0]), ([[2, 0], [0, -1]], [0, 0.5])]

# (phi, action, reward, phi_next, done)
BATCH = {
    "phi": np.array([[0.5, 2.0], [3.0, 1.0], [1.0, 1.0]], dtype=np.float32),
    "action": np.array([1, 0, 1]),
    "reward": np.array([1.0, -0.5, 2.0], dtype=np.float32),
    "phi_next": np.array([[1.0, 3.0], [2.0, -1.0], [1.0, 3.0]], dtype=np.float32),
    "done": np.array([0.0, 0.0, 1.0], dtype=np.float32),
}
# 1: Q(s') = (1, 3) picks action 1, Q'(s', 1) = -3 + 0.5 = -2.5, t = 1 + 0.99 * -2.5 = -1.475
#    (a plain max over Q' would bootstrap from 2 instead).
# 2: Q(s') = (2, 0) picks action 0, Q'(s', 0) = 4, t = -0.5 + 0.99 * 4 = 3.46.
# 3: terminal, nothing is bootstrapped: t = r = 2.
BATCH_TARGETS = [-1.475, 3.46, 2.0]


def tiny_dqn(**kwargs) -> DoubleDQN:
    dqn = DoubleDQN(2, 2, gamma=GAMMA, hidden=(2,), batch_size=3, **kwargs)
    set_parameters(dqn.net, RELU_IDENTITY)
    set_parameters(dqn.target_net, TARGET)
    return dqn


def parameters(network: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in network.parameters()]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_double_dqn_targets_by_hand():
    targets = tiny_dqn().td_targets(BATCH)
    np.testing.assert_allclose(targets.numpy(), BATCH_TARGETS, rtol=1e-6)


def test_double_dqn_error_is_mean_squared_over_the_batch():
    # Q(s_i, a_i) = relu(phi_i)[a_i] = 2, 3, 1.
    expected = ((2 + 1.475) ** 2 + (3 - 3.46) ** 2 + (1 - 2) ** 2) / 3
    assert tiny_dqn().train_on(BATCH) == pytest.approx(expected, rel=1e-6)


def test_huber_loss_is_quadratic_only_near_zero():
    # Huber with delta 1: 0.5 e^2 for |e| <= 1, |e| - 0.5 beyond.
    expected = ((3.475 - 0.5) + 0.5 * 0.46**2 + 0.5 * 1.0**2) / 3
    assert tiny_dqn(loss="huber").train_on(BATCH) == pytest.approx(expected, rel=1e-6)


# The MSE's gradient on BATCH, by hand: Q(s_i, a_i) - t_i = 3.475, -0.46, -1 (a = 1, 0, 1),
# dL/dQ_i = 2 (Q_i - t_i) / 3 = 2.31667, -0.30667, -0.66667, and every hidden unit is active with
# h_i = phi_i. Output layer: dL/dW2[a] = sum over i with a_i = a of dL/dQ_i h_i, dL/db2[a] the
# same without h_i. With W1 = W2 = I the first layer's gradient is the same numbers.
GRADIENT_W = [[-0.92, -0.30667], [1.15833 - 0.66667, 4.63333 - 0.66667]]
GRADIENT_B = [-0.30667, 2.31667 - 0.66667]
GRADIENT_NORM = np.sqrt(2 * (np.sum(np.square(GRADIENT_W)) + np.sum(np.square(GRADIENT_B))))


def gradients(network: MLP) -> list[np.ndarray]:
    """The gradient the last step left in each parameter (W1, b1, W2, b2)."""
    return [p.grad.numpy().copy() for p in network.parameters()]


@pytest.mark.parametrize(
    ("max_grad_norm", "scale"),
    [(None, 1.0), (10.0, 1.0), (1.0, 1.0 / GRADIENT_NORM)],
    ids=["no clipping", "norm below the limit", "clipped to norm 1"],
)
def test_gradient_step_clips_the_gradient_norm(max_grad_norm: float | None, scale: float):
    assert abs(GRADIENT_NORM - 6.2822) < 1e-4
    dqn = tiny_dqn(max_grad_norm=max_grad_norm)
    dqn.train_on(BATCH)
    expected = [GRADIENT_W, GRADIENT_B, GRADIENT_W, GRADIENT_B]
    for got, want in zip(gradients(dqn.net), expected, strict=True):
        np.testing.assert_allclose(got, np.asarray(want) * scale, rtol=1e-4, atol=1e-6)
    norm = np.sqrt(sum(np.sum(g**2) for g in gradients(dqn.net)))
    assert norm == pytest.approx(min(GRADIENT_NORM, max_grad_norm or np.inf), rel=1e-4)


def test_clipping_changes_the_second_adam_step():
    # Adam's first step is lr g / |g| (up to its eps) whatever the scale of g, so clipping shows
    # from the second step on: clipped, both gradients have norm 0.1; unclipped, the second is
    # several times the first, and Adam's moments weigh the two differently.
    clipped, free = tiny_dqn(max_grad_norm=0.1), tiny_dqn()

    def largest_difference() -> float:
        pairs = zip(parameters(clipped.net), parameters(free.net), strict=True)
        return max(float((a - b).abs().max()) for a, b in pairs)

    for dqn in (clipped, free):
        dqn.train_on(BATCH)
    assert largest_difference() < 1e-6
    for dqn in (clipped, free):
        dqn.train_on({**BATCH, "reward": BATCH["reward"] * 10})
    assert largest_difference() > 1e-4


def transitions(rng: np.random.Generator, n: int, n_inputs: int = 8, n_actions: int = 4):
    """Random transitions (phi, action, reward, phi_next, action_next, terminal)."""
    for _ in range(n):
        yield (
            rng.normal(size=n_inputs),
            int(rng.integers(n_actions)),
            float(rng.normal()),
            rng.normal(size=n_inputs),
            int(rng.integers(n_actions)),
            bool(rng.random() < 0.1),
        )


def test_no_gradient_step_before_learning_starts():
    dqn = DoubleDQN(8, 4, hidden=(16,), batch_size=4, learning_starts=6)
    before = parameters(dqn.net)
    for i, transition in enumerate(transitions(np.random.default_rng(0), 7), start=1):
        dqn.update(*transition)
        assert dqn.n_gradient_steps == max(0, i - 5)
    assert not same(parameters(dqn.net), before)


@pytest.mark.parametrize(("train_every", "gradient_steps"), [(1, 1), (2, 3)])
def test_target_network_is_copied_every_k_environment_steps(train_every, gradient_steps):
    # Q' = Q at env steps 5, 10, 15, ..., warm-up included, before that step's training; the
    # gradient steps in between (1 per step, or 3 per second step) do not move the schedule.
    k = 5
    dqn = DoubleDQN(
        8,
        4,
        hidden=(16,),
        batch_size=4,
        learning_starts=7,
        target_update=k,
        train_every=train_every,
        gradient_steps=gradient_steps,
    )
    initial = parameters(dqn.net)
    last_copy = initial
    for step, transition in enumerate(transitions(np.random.default_rng(1), 23), start=1):
        before = parameters(dqn.net)
        dqn.update(*transition)
        if step % k == 0:
            last_copy = before
        assert same(parameters(dqn.target_net), last_copy), step
    assert not same(last_copy, initial)  # the copy at step 20 took trained parameters
    trained = [s for s in range(7, 24) if s % train_every == 0]
    assert dqn.n_gradient_steps == gradient_steps * len(trained)
    assert not same(parameters(dqn.target_net), parameters(dqn.net))


def test_bad_schedules_are_refused():
    for kwargs in ({"train_every": 0}, {"gradient_steps": 0}, {"target_update": 0}):
        with pytest.raises(ValueError):
            DoubleDQN(8, 4, **kwargs)
    with pytest.raises(ValueError):
        DoubleDQN(8, 4, max_grad_norm=0.0)


def test_train_every_spaces_the_gradient_steps():
    dqn = DoubleDQN(8, 4, hidden=(16,), batch_size=4, train_every=3)
    for transition in transitions(np.random.default_rng(2), 12):
        dqn.update(*transition)
    assert dqn.n_gradient_steps == 3  # after transitions 6, 9 and 12


def test_double_dqn_learns_the_rewards_of_a_terminal_bandit():
    rewards = [-1.0, 0.5, 2.0]
    dqn = DoubleDQN(2, 3, hidden=(32,), batch_size=16, lr=1e-2, seed=3)
    phi = np.array([1.0, -1.0])
    rng = np.random.default_rng(3)
    for _ in range(300):
        action = int(rng.integers(3))
        dqn.update(phi, action, rewards[action], phi, None, True)
    np.testing.assert_allclose(dqn.values(phi), rewards, atol=0.05)


def tiny_tamer(**kwargs) -> DeepTamer:
    tamer = DeepTamer(2, 2, hidden=(2,), **kwargs)
    set_parameters(tamer.net, RELU_IDENTITY)
    return tamer


def test_deep_tamer_weighted_loss_by_hand_for_two_credited_steps():
    tamer = tiny_tamer()
    credited = [
        (np.array([0.5, 2.0]), 0, 0.25),  # F(phi)[0] = 0.5
        (np.array([3.0, -1.0]), 1, 0.75),  # F(phi)[1] = relu(-1) = 0
        (np.array([9.0, 9.0]), 0, 0.0),  # outside the reaction window: not in I
    ]
    tamer.update(1.0, credited)
    # (1/|I|) sum w_i (F - F_i)^2 with |I| = 2, not divided by the sum of the weights.
    assert tamer.last_loss == pytest.approx((0.25 * 0.5**2 + 0.75 * 1.0**2) / 2, rel=1e-6)
    assert tamer.n_gradient_steps == 1
    assert len(tamer.memory) == 2
    stored = tamer.memory.sample(2, np.random.default_rng(0))
    order = np.argsort(stored["weight"])
    np.testing.assert_allclose(stored["weight"][order], [0.25, 0.75])
    np.testing.assert_allclose(stored["feedback"], [1.0, 1.0])
    np.testing.assert_array_equal(stored["action"][order], [0, 1])


def test_weighted_feedback_loss_function():
    loss = weighted_feedback_loss(
        torch.tensor([0.0, 2.0, 1.0]), torch.tensor([1.0, 1.0, -1.0]), torch.tensor([1.0, 0.5, 0.1])
    )
    assert loss.item() == pytest.approx((1.0 + 0.5 + 0.1 * 4.0) / 3)


def test_deep_tamer_ignores_feedback_that_credits_no_step():
    tamer = DeepTamer(8, 4, hidden=(16,))
    before = parameters(tamer.net)
    tamer.update(1.0, [(np.ones(8), 0, 0.0)])
    tamer.update(-1.0, [])
    assert same(parameters(tamer.net), before)
    assert len(tamer.memory) == 0


def tamer_teach(learner: DeepTamer, phi: np.ndarray, action: int) -> None:
    learner.update(1.0, [(phi, action, 0.5)])


def advice_teach(learner: DeepAdvice, phi: np.ndarray, action: int) -> None:
    learner.update(phi, action)


HUMAN_LEARNERS = [(DeepTamer, tamer_teach), (DeepAdvice, advice_teach)]


@pytest.mark.parametrize(("cls", "teach"), HUMAN_LEARNERS, ids=["DeepTamer", "DeepAdvice"])
def test_replay_on_idle_only_once_the_memory_holds_a_batch(cls: type, teach: Callable):
    learner = cls(8, 4, hidden=(16,), batch_size=3)
    rng = np.random.default_rng(4)
    learner.idle()  # empty memory: nothing to replay
    assert learner.n_gradient_steps == 0
    teach(learner, rng.normal(size=8), 1)
    teach(learner, rng.normal(size=8), 2)
    learner.idle()  # two records < batch of three
    assert learner.n_gradient_steps == 2
    teach(learner, rng.normal(size=8), 3)
    before = parameters(learner.net)
    learner.idle()
    assert learner.n_gradient_steps == 4
    assert not same(parameters(learner.net), before)


@pytest.mark.parametrize(("cls", "teach"), HUMAN_LEARNERS, ids=["DeepTamer", "DeepAdvice"])
def test_replay_every_skips_idle_steps(cls: type, teach: Callable):
    learner = cls(8, 4, hidden=(16,), batch_size=1, replay_every=2)
    teach(learner, np.ones(8), 0)
    for _ in range(5):
        learner.idle()
    assert learner.n_gradient_steps == 1 + 2  # idle steps 2 and 4


def test_deep_advice_values_move_to_the_one_hot_target():
    advice = DeepAdvice(8, 4, hidden=(32, 32), seed=5)
    phi = np.linspace(-1.0, 1.0, 8)
    target = np.array([0.0, 0.0, 1.0, 0.0])
    errors = [np.mean((advice.values(phi) - target) ** 2)]
    for _ in range(100):
        advice.update(phi, 2)
        errors.append(np.mean((advice.values(phi) - target) ** 2))
    assert errors[1] < errors[0]
    assert errors[-1] < 1e-3
    assert int(np.argmax(advice.values(phi))) == 2
    assert len(advice.memory) == 100
    np.testing.assert_array_equal(advice.memory.sample(1, advice.rng)["target"][0], target)


def feed(learner, rng: np.random.Generator, n: int) -> None:
    """Drive any of the three learners with ``n`` steps of random data from ``rng``."""
    for phi, action, reward, phi_next, action_next, terminal in transitions(rng, n):
        if isinstance(learner, DoubleDQN):
            learner.update(phi, action, reward, phi_next, action_next, terminal)
        elif rng.random() < 0.5:
            learner.idle()
        elif isinstance(learner, DeepTamer):
            learner.update(np.sign(reward), [(phi, action, 0.4), (phi_next, action_next, 0.6)])
        else:
            learner.update(phi, action)


def make(cls: type, seed: int):
    return cls(8, 4, hidden=(32, 24), batch_size=8, memory_size=40, seed=seed)


ALL_LEARNERS = [DoubleDQN, DeepTamer, DeepAdvice]


@pytest.mark.parametrize("cls", ALL_LEARNERS)
def test_same_seed_and_data_give_identical_parameters(cls: type):
    a, b = make(cls, seed=7), make(cls, seed=7)
    feed(a, np.random.default_rng(8), 60)
    feed(b, np.random.default_rng(8), 60)
    assert a.n_gradient_steps > 20
    assert same(parameters(a.net), parameters(b.net))
    assert not same(parameters(make(cls, seed=9).net), parameters(make(cls, seed=7).net))


def test_building_a_network_leaves_the_global_torch_rng_alone():
    state = torch.get_rng_state()
    first = build_mlp(8, 4, seed=11)
    assert torch.equal(torch.get_rng_state(), state)
    assert same(parameters(first), parameters(build_mlp(8, 4, seed=11)))
    assert first.layers[0].weight.abs().max() <= 1 / np.sqrt(8)


@pytest.mark.parametrize("cls", ALL_LEARNERS)
def test_pickled_learner_continues_bit_identically(cls: type):
    original = make(cls, seed=12)
    feed(original, np.random.default_rng(13), 50)  # past the memory's capacity of 40 for DQN
    restored = pickle.loads(pickle.dumps(original))
    feed(original, np.random.default_rng(14), 30)
    feed(restored, np.random.default_rng(14), 30)
    assert restored.n_gradient_steps == original.n_gradient_steps > 40
    for name in original._networks:
        assert same(parameters(getattr(restored, name)), parameters(getattr(original, name)))
    phi = np.arange(8.0)
    np.testing.assert_array_equal(restored.values(phi), original.values(phi))


def test_replay_memory_overwrites_the_oldest_and_samples_distinct_records():
    memory = ReplayMemory(3, {"x": ((), np.int64), "v": ((2,), np.float32)})
    for i in range(5):
        memory.push(x=i, v=[i, -i])
    assert len(memory) == 3
    batch = memory.sample(3, np.random.default_rng(0))
    assert sorted(batch["x"]) == [2, 3, 4]
    np.testing.assert_array_equal(batch["v"][:, 1], -batch["x"])
    with pytest.raises(ValueError):
        memory.sample(4, np.random.default_rng(0))


def test_replay_memory_pickles_its_filled_part_and_keeps_its_capacity():
    memory = ReplayMemory(1000, {"x": ((), np.int64)})
    memory.push(x=7)
    restored = pickle.loads(pickle.dumps(memory))
    assert len(pickle.dumps(memory)) < 1000
    for i in range(1000):
        restored.push(x=i)
    assert len(restored) == 1000
