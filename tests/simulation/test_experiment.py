"""Experiment files: defaults, the shipped files, and errors that name the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from simulation.experiment import ExperimentError, load_experiment

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "experiments").glob("*.toml"))

MINIMAL = """
env = "gridworld"
[[algorithms]]
algorithm = "tamer"
"""


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_are_the_thesis_protocol(tmp_path):
    experiment = load_experiment(write(tmp_path, MINIMAL))
    # 5.2: 20 training runs, 25 evaluation episodes per learned model.
    assert experiment.runs == 20
    assert experiment.eval_episodes == 25
    assert experiment.teacher.human is None
    (spec,) = experiment.algorithms
    assert spec.label == "TAMER"  # the registry's title when no label is given
    assert experiment.runs_of(spec) == 20
    assert experiment.name == "exp"


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_files_load_and_build(path):
    experiment = load_experiment(path)
    assert experiment.algorithms
    assert experiment.thesis or experiment.description


def test_one_file_per_thesis_result():
    stems = {p.stem for p in SHIPPED}
    expected = {"gridworld", "taxi", "mountain_car", "mountain_car_reward", "lunar_lander"}
    assert expected <= stems


def test_mountain_car_reward_file_has_the_thesis_settings():
    experiment = load_experiment(ROOT / "experiments" / "mountain_car_reward.toml")
    labels = [s.label for s in experiment.algorithms]
    for label in ("Sim", "Sim TAMER", "Sim Advice", "SRL", "SARSA"):
        assert label in labels
    from simulation.runner import resolved_config

    for spec in experiment.algorithms:
        cfg = resolved_config(experiment, spec)
        assert cfg["q"]["init"] in (-120.0, 0.0)
        if spec.algorithm.startswith("sim") and cfg["fusion"] == "ab":
            assert cfg["weights"]["lambda_sim"] == 0.9 and cfg["weights"]["a"] == 0.7
            assert all(c == 50.0 for c in cfg["weights"]["c"].values())
        if "f" in cfg:
            assert cfg["credit"]["rule"] == "last_k" and cfg["credit"]["k"] == 5


def test_lunar_lander_file_has_the_settings_of_5_3_3():
    experiment = load_experiment(ROOT / "experiments" / "lunar_lander.toml")
    from simulation.runner import resolved_config

    dqn = experiment.algorithm("DQN")
    cfg = resolved_config(experiment, dqn)
    assert cfg["q"]["kind"] == "dqn"
    assert (cfg["q"]["lr"], cfg["q"]["batch_size"], cfg["q"]["target_update"]) == (1e-3, 64, 25)
    assert cfg["q"]["gamma"] == 0.99
    assert tuple(cfg["q"].get("hidden", (150, 120))) == (150, 120)
    assert experiment.runs_of(dqn) == 20 and experiment.episodes_of(dqn) == 200


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        (MINIMAL + "episods = 5\n", "episods", "did you mean 'episodes'"),
        (
            MINIMAL.replace('algorithm = "tamer"', 'algorithm = "tamr"'),
            "algorithms[0].algorithm",
            "expected one of",
        ),
        (MINIMAL + "alpah = 0.1\n", "algorithms[0].alpah", "unknown key"),
        (MINIMAL.replace('env = "gridworld"', 'env = "gridwrld"'), "env", "expected one of"),
        ('runs = "20"\n' + MINIMAL, "runs", "expected an integer >= 1"),
        ("runs = 0\n" + MINIMAL, "runs", "expected an integer >= 1"),
        (MINIMAL + "f = { alpah = 0.1 }\n", "algorithms[0] (TAMER)", "alpah"),
        (MINIMAL + 'fusion = "cs"\n', "algorithms[0] (TAMER)", "fusion"),
        (MINIMAL + "[teacher]\nprobabilty = 0.5\n", "teacher.probabilty", "did you mean"),
        (MINIMAL + "[teacher]\nprobability = 2\n", "teacher.probability", "[0, 1]"),
        (MINIMAL + "[teacher.human]\ndelai = 0.3\n", "teacher.human", "delay"),
        (MINIMAL + '[plots]\nevaluation = "violin"\n', "plots.evaluation", "boxplot, histogram"),
        (
            MINIMAL + '[teacher]\nkinds = ["advice"]\n',
            "algorithms[0] (TAMER).teacher.kinds",
            "learns from feedback",
        ),
        (MINIMAL + 'eval_model = "q"\n', "algorithms[0] (TAMER).eval_model", "no reward model"),
        ('env = "gridworld"\n', "algorithms", "at least one"),
    ],
)
def test_errors_name_the_file_the_key_and_what_was_expected(tmp_path, text, key, expected):
    path = write(tmp_path, text)
    with pytest.raises(ExperimentError) as info:
        load_experiment(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert key in message
    assert expected in message


def test_labels_are_unique(tmp_path):
    path = write(tmp_path, MINIMAL + MINIMAL.split("\n", 2)[2])
    with pytest.raises(ExperimentError, match="'TAMER' is used twice"):
        load_experiment(path)


def test_invalid_toml_names_the_file(tmp_path):
    path = write(tmp_path, "env = \n")
    with pytest.raises(ExperimentError, match=r"exp\.toml: not valid TOML"):
        load_experiment(path)


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="no experiment file"):
        load_experiment("does/not/exist.toml")


def test_command_line_budget_overrides_every_algorithm(tmp_path):
    text = MINIMAL + "runs = 5\nepisodes = 7\n"
    experiment = load_experiment(write(tmp_path, text)).with_budget(runs=2, episodes=3)
    (spec,) = experiment.algorithms
    assert experiment.runs_of(spec) == 2
    assert experiment.episodes_of(spec) == 3
    with pytest.raises(ExperimentError, match="runs"):
        experiment.with_budget(runs=0)
