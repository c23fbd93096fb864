"""A small gridworld experiment for the tests: two runs of three episodes, two evaluations."""

from __future__ import annotations

from simulation.experiment import Experiment, experiment_from_dict

LABELS = {"sarsa": "SARSA", "tamer": "TAMER", "advice": "Advice"}


def small_experiment(*algorithms: str, **changes) -> Experiment:
    """The experiment with one algorithm per name in ``algorithms`` (SARSA and TAMER if none),
    each labelled as the thesis names it; ``changes`` replace top-level keys."""
    data = {
        "env": "gridworld",
        "runs": 2,
        "episodes": 3,
        "eval_episodes": 2,
        "algorithms": [
            {"label": LABELS[name], "algorithm": name} for name in algorithms or ("sarsa", "tamer")
        ],
    }
    data.update(changes)
    return experiment_from_dict(data)
