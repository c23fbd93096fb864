"""The local process pool and Ray give the same numbers as running the jobs one by one."""

from __future__ import annotations

import pytest

from simulation.backends import run_jobs
from simulation.experiment import experiment_from_dict
from simulation.runner import jobs_of, run_job


def experiment():
    return experiment_from_dict(
        {
            "env": "mountain_car",
            "runs": 2,
            "episodes": 2,
            "eval_episodes": 1,
            "algorithms": [
                {"label": "SARSA", "algorithm": "sarsa"},
                {"label": "Sim TAMER", "algorithm": "sim_tamer"},
            ],
        }
    )


def deep_experiment():
    return experiment_from_dict(
        {
            "env": "lunar_lander",
            "runs": 1,
            "episodes": 2,
            "eval_episodes": 1,
            "algorithms": [{"label": "DQN", "algorithm": "dqn"}],
        }
    )


def all_jobs():
    # Linear learners on Mountain Car and a torch network on Lunar Lander.
    return jobs_of(experiment()) + jobs_of(deep_experiment())


def numbers(results):
    return sorted((r.algorithm, r.run, repr(r.episodes), repr(r.evaluation)) for r in results)


@pytest.fixture(scope="module")
def sequential():
    return numbers(run_job(job) for job in all_jobs())


def test_local_pool_matches_one_by_one(sequential):
    reports: list[int] = []
    results = list(run_jobs(all_jobs(), "local", workers=2, on_episode=reports.append))
    assert numbers(results) == sequential
    # Every training episode is reported to the progress bar: 2 x 2 runs x 2, and 2 of DQN.
    assert sum(reports) == 10


def test_in_process_reports_every_episode():
    reports: list[int] = []
    list(run_jobs(jobs_of(experiment()), "local", workers=1, on_episode=reports.append))
    assert reports == [1] * 8


def test_ray_matches_local(sequential):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    reports: list[int] = []
    try:
        results = list(run_jobs(all_jobs(), "ray", on_episode=reports.append))
    finally:
        ray.shutdown()
    assert numbers(results) == sequential
    assert sum(reports) == 10


def test_backend_errors():
    with pytest.raises(ValueError, match="unknown backend 'slurm'"):
        run_jobs([], "slurm")
    with pytest.raises(ValueError, match="--address needs --backend ray"):
        run_jobs([], "local", address="10.0.0.1:6379")


def test_without_ray_the_hint_says_how_to_install_it_from_the_checkout(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as if not installed
    with pytest.raises(ValueError) as raised:
        list(run_jobs([], "ray"))
    assert str(raised.value) == (
        "the ray backend needs Ray; install the ray extra from the checkout: "
        ".venv/bin/pip install -e '.[ray]'"
    )
