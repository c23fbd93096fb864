"""Simulation experiments: a simulated teacher trains algorithms; data and figures come out.

``load_experiment("experiments/gridworld.toml")`` reads an experiment file,
``run_experiment(experiment, "out/gridworld")`` runs it (resumably, on local cores or Ray) and
writes episodes.csv, evaluation.csv, summary.json and figures; ``run_sweep`` does the same over
a grid of hyperparameters and reports the best setting per algorithm (thesis 5.2).
"""

from simulation.experiment import (
    AlgorithmSpec,
    Experiment,
    ExperimentError,
    PlotSpec,
    SweepSpec,
    TeacherSpec,
    experiment_from_dict,
    load_experiment,
)
from simulation.runner import Job, RunResult, jobs_of, run_job, run_seeds
from simulation.simulate import Outcome, run_experiment

__all__ = [
    "AlgorithmSpec",
    "Experiment",
    "ExperimentError",
    "Job",
    "Outcome",
    "PlotSpec",
    "RunResult",
    "SweepSpec",
    "TeacherSpec",
    "experiment_from_dict",
    "jobs_of",
    "load_experiment",
    "run_experiment",
    "run_job",
    "run_seeds",
]
