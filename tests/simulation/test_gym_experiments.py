"""The experiments on gymnasium envs: the same numbers on every backend, and CartPole's TAMER
learns from the policy oracle."""

from __future__ import annotations

import dataclasses
import pickle
import random

import numpy as np
import pytest

from simulation.backends import run_jobs
from simulation.experiment import load_experiment
from simulation.runner import jobs_of, run_job

FILES = ("experiments/cartpole.toml", "experiments/mountain_car_continuous.toml")


def tiny(path):
    return load_experiment(path).with_budget(runs=1, episodes=2, eval_episodes=1)


def numbers(results):
    return sorted((r.algorithm, r.run, repr(r.episodes), repr(r.evaluation)) for r in results)


@pytest.fixture(scope="module")
def jobs():
    return [job for path in FILES for job in jobs_of(tiny(path))]


@pytest.fixture(scope="module")
def sequential(jobs):
    return numbers(run_job(job) for job in jobs)


def test_the_files_run_with_their_env_study(sequential):
    rows = {algorithm: eval(episodes) for algorithm, _, episodes, _ in sequential}
    # Advice on the discretised throttle counts advice per throttle value.
    assert {"advice_throttle-1", "advice_throttle+0", "advice_throttle+1"} <= set(rows["Advice"][0])
    assert sum(r["feedback_good"] + r["feedback_bad"] for r in rows["TAMER"]) > 0


def test_a_job_crosses_a_process_boundary_unchanged(jobs, sequential):
    # What the pool and Ray do to a job: pickle it, run it elsewhere, send the result back.
    results = [pickle.loads(pickle.dumps(run_job(pickle.loads(pickle.dumps(j))))) for j in jobs]
    assert numbers(results) == sequential


@pytest.mark.slow  # worker processes import torch and Ray starts: over a minute on a busy box
def test_local_pool_and_ray_give_the_same_numbers(jobs, sequential):
    assert numbers(run_jobs(jobs, "local", workers=2)) == sequential
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert numbers(run_jobs(jobs, "ray")) == sequential
    finally:
        ray.shutdown()


def test_cartpole_tamer_learns_from_the_policy_oracle():
    # Over 40 seeds (runs of 10 episodes, evaluated on 3 episodes of at most 200 steps) a run's
    # evaluation mean was 200 in 29 runs and below 100 in 2 (the lowest 48), while TAMER before
    # any feedback, and a random policy, stay near 10 to 25. The mean of four runs falls below
    # 100 only when three or more of them fail, which at about 5 % per run is some 1 in 2000.
    seed = random.SystemRandom().randrange(2**31)
    print(f"seed {seed}")
    experiment = load_experiment("experiments/cartpole.toml")
    experiment = dataclasses.replace(
        experiment, seed=seed, env_study={**experiment.env_study, "max_steps": 200}
    ).with_budget(runs=4, episodes=10, eval_episodes=3)
    tamer = [job for job in jobs_of(experiment) if job.label == "TAMER"]
    means = [np.mean([row["return"] for row in run_job(job).evaluation]) for job in tamer]
    print(f"evaluation means per run: {means}")
    assert np.mean(means) >= 100


def test_experiment_files_name_what_is_wrong_with_their_env():
    from simulation.experiment import ExperimentError, experiment_from_dict

    base = {"env": "CartPole-v1", "algorithms": [{"algorithm": "tamer"}]}
    cases = [
        ({"env_study": {"keys": ["a", "a"]}}, r"^f\.toml: env_study\.keys: key 'a' is used"),
        ({"env": "CartPol-v1"}, r"^f\.toml: env: no environment 'CartPol-v1'"),
        ({}, r"teacher\.oracle: CartPole-v1 has no oracle of its own; name one of"),
        ({"teacher": {"oracle": "envs.teachers.cartpole_policy:nope"}}, r"has no 'nope'"),
        (
            {"teacher": {"oracle": "mountain_car", "oracle_actions": [[-1.0]]}},
            r"teacher: .*names continuous actions, but the env's actions are discrete",
        ),
    ]
    for change, message in cases:
        with pytest.raises(ExperimentError, match=message):
            experiment_from_dict({**base, **change}, source="f.toml")
