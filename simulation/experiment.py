"""Experiment files: which algorithms a simulated teacher trains on which environment, how often.

An experiment is a TOML file (see ``experiments/``)::

    title = "Gridworld"
    env = "gridworld"
    runs = 20
    episodes = 100

    [teacher]
    probability = 0.5

    [[algorithms]]
    label = "SARSA"
    algorithm = "sarsa"
    q = { alpha = 0.1 }

Each table below is a dataclass whose field docstrings say what a key means. Loading checks every
key and value, and builds each algorithm once, so a typo fails at once with the file, the key and
what was expected, not an hour into a run.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from envs.typos import did_you_mean

EVALUATION_PLOTS = ("boxplot", "histogram")
EVAL_MODELS = ("fused", "q")
SCORES = ("eval", "train")
CONFIG_KEYS = ("q", "f", "a", "a_s", "weights", "credit", "policy", "fusion", "preferences")
"""Keys of an algorithm table that override the algorithm's configuration (agents.registry)."""


class ExperimentError(ValueError):
    """A problem in an experiment file, naming the file and the key."""


@dataclass(frozen=True)
class TeacherSpec:
    """The simulated teacher: an oracle, how often it speaks, and optionally how humanly."""

    oracle: str | None = None
    """Whose oracle teaches: an environment name; None is the experiment's environment."""
    probability: float | None = None
    """Chance per step and interaction kind that the teacher speaks; None: the oracle's default
    (0.5 on the grids, 0.05 on Mountain Car, thesis 5.1)."""
    kinds: tuple[str, ...] | None = None
    """Interaction kinds given, a subset of what the algorithm learns from; None: all of them."""
    human: dict[str, Any] | None = None
    """Settings of the human-like teacher model (envs.teachers.human_like.HumanModel: delay,
    error, fatigue, drift, ...); None: the thesis's oracle teacher, immediate and never wrong."""
    preference: dict[str, Any] | None = None
    """The preference teacher of algorithms that ask queries (envs.teachers.preference_teachers:
    rule = oracle, stoch, mistake, skip, equal or myopic, and beta, epsilon, ...); None: oracle."""
    judge: str = "oracle"
    """How feedback is judged: "oracle" (the thesis's rule) or "advantage" (better than what the
    agent usually does, for COACH: envs.teachers.policy_dependent)."""
    oracle_actions: tuple[tuple[float, ...], ...] | None = None
    """The continuous action each of the oracle's actions stands for, when they are not the
    env's own (the discrete Mountain Car oracle teaching MountainCarContinuous: [[-1.0], [0.0],
    [1.0]]); the advice is then the env's discretised action nearest to it."""
    draw: str | None = None
    """How a teacher of feedback and advice decides at a step (envs.teachers.base.Draw): "step",
    one draw with the probability and then one kind at random, or "kind", a draw per kind (about
    twice the interactions); None: the teacher's default ("step" for the oracle teacher)."""


@dataclass(frozen=True)
class AlgorithmSpec:
    """One algorithm of the experiment, with its hyperparameters."""

    label: str
    """The name in tables, figures and files, e.g. "Sim TAMER"; unique in the experiment."""
    algorithm: str
    """The registry's name, e.g. "sim_tamer" (``agents.registry.ALGORITHMS``)."""
    config: dict[str, Any] = field(default_factory=dict)
    """Overrides of the configuration: q, f, a, a_s, weights, credit, policy, fusion."""
    episodes: int | None = None
    """Training episodes of this algorithm; None: the experiment's."""
    runs: int | None = None
    """Training runs of this algorithm; None: the experiment's."""
    eval_model: str = "fused"
    """What acts in evaluation: "fused" (every model) or "q" (the reward model alone, 5.3.3)."""
    teacher: TeacherSpec | None = None
    """This algorithm's teacher; None: the experiment's."""
    seed_label: str | None = None
    """Seeds derive from this label (None: ``label``); a sweep's variants share their base's."""


@dataclass(frozen=True)
class PlotSpec:
    """How the figures look."""

    evaluation: str = "boxplot"
    """The evaluation figure: "boxplot", or "histogram" when returns take few values (taxi)."""
    smooth: int = 1
    """Learning curves show the running mean over this many episodes (1: raw per episode)."""


@dataclass(frozen=True)
class SweepSpec:
    """A hyperparameter grid for ``coachable sweep`` (the command line's --grid adds to it)."""

    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    """Key -> values; a key is ``[LABEL:]path`` such as "q.alpha", "Advice:a.alpha" or
    "teacher.human.error"."""
    score: str = "eval"
    """What the best setting maximises: "eval" (mean evaluation return) or "train" (mean
    training return over all episodes, the area under the learning curve)."""


@dataclass(frozen=True)
class Experiment:
    """A simulation experiment: an environment, algorithms, a teacher, runs and seeds."""

    env: str
    """The environment: gridworld, taxi, mountain_car, lunar_lander, or a gymnasium id
    ("CartPole-v1", "minigrid:MiniGrid-DoorKey-5x5-v0"; envs.spec)."""
    algorithms: tuple[AlgorithmSpec, ...]
    """The algorithms compared, in the order of tables and legends."""
    title: str = ""
    """A heading for figures and reports."""
    thesis: str = ""
    """Which thesis result this reproduces, e.g. "5.2.1, figure 5.5, table 5.1"."""
    description: str = ""
    """What the experiment shows, in a sentence or two."""
    runs: int = 20
    """Training runs per algorithm (thesis 5.2: 20)."""
    episodes: int = 100
    """Training episodes per run."""
    eval_episodes: int = 25
    """Evaluation episodes per trained model, greedy and without teacher (thesis 5.2: 25)."""
    seed: int = 0
    """The experiment's seed; every other seed derives from it, the algorithm and the run."""
    step_wait: float | None = None
    """Seconds per step on the virtual clock; None: the environment's study pace."""
    interaction_limit: int | None = None
    """Interactions accepted per episode; None: unlimited (the thesis's simulations)."""
    teacher: TeacherSpec = field(default_factory=TeacherSpec)
    """The teacher of every algorithm that learns from interaction."""
    plots: PlotSpec = field(default_factory=PlotSpec)
    """How the figures look."""
    sweep: SweepSpec = field(default_factory=SweepSpec)
    """A grid for ``coachable sweep``."""
    source: str = "<experiment>"
    """The file this was read from (for messages)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gymnasium.make`` for the env."""
    env_study: dict[str, Any] = field(default_factory=dict)
    """The ``[env_study]`` table: labels, pace, success rule, discretisation (envs.study_fields)."""

    @property
    def env_spec(self) -> Any:
        """The checked reference of the experiment's env (an ``envs.EnvSpec``)."""
        from envs import resolve_env

        return resolve_env(self.env, self.env_kwargs, self.env_study)

    @property
    def name(self) -> str:
        """The file's stem, or the environment when not read from a file."""
        stem = Path(self.source).stem
        return self.env if stem.startswith("<") else stem

    def algorithm(self, label: str) -> AlgorithmSpec:
        """The algorithm called ``label``."""
        for spec in self.algorithms:
            if spec.label == label:
                return spec
        raise KeyError(label)

    def episodes_of(self, spec: AlgorithmSpec) -> int:
        """Training episodes of ``spec``."""
        return self.episodes if spec.episodes is None else spec.episodes

    def runs_of(self, spec: AlgorithmSpec) -> int:
        """Training runs of ``spec``."""
        return self.runs if spec.runs is None else spec.runs

    def teacher_of(self, spec: AlgorithmSpec) -> TeacherSpec:
        """The teacher of ``spec``."""
        return self.teacher if spec.teacher is None else spec.teacher

    def with_budget(
        self,
        runs: int | None = None,
        episodes: int | None = None,
        eval_episodes: int | None = None,
    ) -> Experiment:
        """The same experiment with runs or episodes set for every algorithm (command line)."""
        changes: dict[str, Any] = {}
        spec_changes: dict[str, Any] = {}
        for key, value in (("runs", runs), ("episodes", episodes)):
            if value is not None:
                _check_positive(self.source, key, value)
                changes[key] = value
                spec_changes[key] = None
        if eval_episodes is not None:
            _check_positive(self.source, "eval_episodes", eval_episodes, zero=True)
            changes["eval_episodes"] = eval_episodes
        specs = tuple(dataclasses.replace(s, **spec_changes) for s in self.algorithms)
        return dataclasses.replace(self, algorithms=specs, **changes)


# -- reading and checking ---------------------------------------------------------------------

_TOP = {f.name for f in dataclasses.fields(Experiment)} - {"source"}
_TEACHER = {f.name for f in dataclasses.fields(TeacherSpec)}
_ALGORITHM = {"label", "algorithm", "episodes", "runs", "eval_model", "teacher"} | set(CONFIG_KEYS)
_PLOTS = {f.name for f in dataclasses.fields(PlotSpec)}
_SWEEP = {f.name for f in dataclasses.fields(SweepSpec)}


def _fail(source: str, key: str, message: str) -> ExperimentError:
    return ExperimentError(f"{source}: {key}: {message}")


def _check_keys(source: str, where: str, table: dict[str, Any], allowed: set[str]) -> None:
    for key in table:
        if key not in allowed:
            hint = did_you_mean(key, sorted(allowed))
            raise _fail(
                source,
                f"{where}{key}",
                f"unknown key{hint}; expected one of {', '.join(sorted(allowed))}",
            )


def _check_positive(source: str, key: str, value: Any, zero: bool = False) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < (0 if zero else 1):
        least = "0" if zero else "1"
        raise _fail(source, key, f"expected an integer >= {least}, got {value!r}")
    return value


def _typed(source: str, key: str, value: Any, kind: type | tuple[type, ...], what: str) -> Any:
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        raise _fail(source, key, f"expected {what}, got {value!r}")
    if not isinstance(value, kind):
        raise _fail(source, key, f"expected {what}, got {value!r}")
    return value


def _choice(source: str, key: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise _fail(source, key, f"expected one of {', '.join(choices)}, got {value!r}")
    return value


def _teacher(source: str, where: str, table: Any) -> TeacherSpec:
    _typed(source, where.rstrip("."), table, dict, "a table")
    _check_keys(source, where, table, _TEACHER)
    oracle = table.get("oracle")
    if oracle is not None:
        _typed(source, f"{where}oracle", oracle, str, "an env name, 'module:callable' or a .zip")
    oracle_actions = table.get("oracle_actions")
    if oracle_actions is not None:
        what = "a list of points, one per oracle action, e.g. [[-1.0], [0.0], [1.0]]"
        _typed(source, f"{where}oracle_actions", oracle_actions, list, what)
        for point in oracle_actions:
            _typed(source, f"{where}oracle_actions", point, list, what)
        oracle_actions = tuple(tuple(float(v) for v in p) for p in oracle_actions)
    probability = table.get("probability")
    if probability is not None:
        _typed(source, f"{where}probability", probability, (int, float), "a number in [0, 1]")
        if not 0.0 <= probability <= 1.0:
            raise _fail(source, f"{where}probability", f"expected [0, 1], got {probability}")
        probability = float(probability)
    kinds = table.get("kinds")
    if kinds is not None:
        _typed(source, f"{where}kinds", kinds, list, 'a list such as ["feedback", "advice"]')
        for kind in kinds:
            _choice(source, f"{where}kinds", kind, ("feedback", "advice"))
        kinds = tuple(kinds)
    human = table.get("human")
    if human is not None:
        _typed(source, f"{where}human", human, dict, "a table of human-like teacher settings")
        from envs.teachers.human_like import HumanModel

        try:
            HumanModel.from_settings(human)
        except (TypeError, ValueError) as err:
            raise _fail(source, f"{where}human", str(err)) from None
        human = dict(human)
    preference = table.get("preference")
    if preference is not None:
        _typed(source, f"{where}preference", preference, dict, "a table of B-Pref settings")
        from envs.teachers.preference_teachers import make_preference_teacher

        try:
            make_preference_teacher("", preference)
        except (TypeError, ValueError) as err:
            raise _fail(source, f"{where}preference", str(err)) from None
        preference = dict(preference)
    judge = _choice(source, f"{where}judge", table.get("judge", "oracle"), ("oracle", "advantage"))
    draw = table.get("draw")
    if draw is not None:
        from envs.teachers.base import DRAWS

        _choice(source, f"{where}draw", draw, DRAWS)
    return TeacherSpec(
        oracle,
        probability,
        kinds,
        human,
        preference,
        judge,
        oracle_actions=oracle_actions,
        draw=draw,
    )


def _algorithm(source: str, index: int, table: Any) -> AlgorithmSpec:
    where = f"algorithms[{index}]"
    _typed(source, where, table, dict, "a table")
    _check_keys(source, f"{where}.", table, _ALGORITHM)
    if "algorithm" not in table:
        raise _fail(source, f"{where}.algorithm", "missing; expected a name such as 'tamer'")
    from agents.registry import ALGORITHMS

    name = table["algorithm"]
    _choice(source, f"{where}.algorithm", name, tuple(ALGORITHMS))
    label = table.get("label", ALGORITHMS[name].title)
    _typed(source, f"{where}.label", label, str, "a text")
    spec = AlgorithmSpec(
        label=label,
        algorithm=name,
        config={k: copy.deepcopy(v) for k, v in table.items() if k in CONFIG_KEYS},
        episodes=_optional_count(source, f"{where}.episodes", table.get("episodes")),
        runs=_optional_count(source, f"{where}.runs", table.get("runs")),
        eval_model=_choice(
            source, f"{where}.eval_model", table.get("eval_model", "fused"), EVAL_MODELS
        ),
        teacher=_teacher(source, f"{where}.teacher.", table["teacher"])
        if "teacher" in table
        else None,
    )
    return spec


def _optional_count(source: str, key: str, value: Any) -> int | None:
    return None if value is None else _check_positive(source, key, value)


def experiment_from_dict(data: dict[str, Any], source: str = "<experiment>") -> Experiment:
    """An experiment from a parsed TOML table; ExperimentError names the bad key."""
    from envs import ENVS, resolve_env

    _check_keys(source, "", data, _TOP)
    if "env" not in data:
        raise _fail(source, "env", f"missing; expected one of {', '.join(ENVS)} or a gymnasium id")
    try:
        reference = resolve_env(data["env"], data.get("env_kwargs"), data.get("env_study"))
    except ValueError as err:
        raise ExperimentError(f"{source}: {err}") from None
    env = reference.env
    tables = data.get("algorithms")
    if not tables:
        raise _fail(source, "algorithms", "missing; expected at least one [[algorithms]] table")
    _typed(source, "algorithms", tables, list, "an array of [[algorithms]] tables")
    specs = tuple(_algorithm(source, i, t) for i, t in enumerate(tables))
    labels = [s.label for s in specs]
    for label in labels:
        if labels.count(label) > 1:
            raise _fail(source, "algorithms", f"label {label!r} is used twice; labels are unique")
    kwargs: dict[str, Any] = {
        "env": env,
        "algorithms": specs,
        "source": source,
        "env_kwargs": reference.kwargs,
        "env_study": reference.study_fields,
    }
    for key in ("title", "thesis", "description"):
        if key in data:
            kwargs[key] = _typed(source, key, data[key], str, "a text")
    for key in ("runs", "episodes"):
        if key in data:
            kwargs[key] = _check_positive(source, key, data[key])
    if "eval_episodes" in data:
        kwargs["eval_episodes"] = _check_positive(
            source, "eval_episodes", data["eval_episodes"], zero=True
        )
    if "seed" in data:
        seed = _typed(source, "seed", data["seed"], int, "an integer >= 0")
        if seed < 0:
            raise _fail(source, "seed", f"expected an integer >= 0, got {seed}")
        kwargs["seed"] = seed
    if "step_wait" in data:
        wait = _typed(source, "step_wait", data["step_wait"], (int, float), "seconds > 0")
        if wait <= 0:
            raise _fail(source, "step_wait", f"expected seconds > 0, got {wait}")
        kwargs["step_wait"] = float(wait)
    if "interaction_limit" in data:
        kwargs["interaction_limit"] = _check_positive(
            source, "interaction_limit", data["interaction_limit"], zero=True
        )
    if "teacher" in data:
        kwargs["teacher"] = _teacher(source, "teacher.", data["teacher"])
    if "plots" in data:
        plots = _typed(source, "plots", data["plots"], dict, "a table")
        _check_keys(source, "plots.", plots, _PLOTS)
        kwargs["plots"] = PlotSpec(
            evaluation=_choice(
                source, "plots.evaluation", plots.get("evaluation", "boxplot"), EVALUATION_PLOTS
            ),
            smooth=_check_positive(source, "plots.smooth", plots.get("smooth", 1)),
        )
    if "sweep" in data:
        sweep = _typed(source, "sweep", data["sweep"], dict, "a table")
        _check_keys(source, "sweep.", sweep, _SWEEP)
        grid = _typed(source, "sweep.grid", sweep.get("grid", {}), dict, "a table key = [values]")
        for key, values in grid.items():
            _typed(source, f"sweep.grid.{key}", values, list, "a list of values")
            if not values:
                raise _fail(source, f"sweep.grid.{key}", "expected at least one value")
        kwargs["sweep"] = SweepSpec(
            grid={k: tuple(v) for k, v in grid.items()},
            score=_choice(source, "sweep.score", sweep.get("score", "eval"), SCORES),
        )
    experiment = Experiment(**kwargs)
    check_experiment(experiment)
    return experiment


def load_experiment(path: str | Path) -> Experiment:
    """Read and check the experiment file at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no experiment file {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ExperimentError(f"{path}: not valid TOML: {err}") from None
    return experiment_from_dict(data, source=str(path))


def check_experiment(experiment: Experiment) -> None:
    """Build every algorithm and teacher once; errors name the file and the algorithm."""
    from agents.registry import ALGORITHMS, make_agent
    from envs import ENVS, make_env
    from envs.teachers import ORACLES

    env = make_env(experiment.env_spec)
    try:
        for i, spec in enumerate(experiment.algorithms):
            where = f"algorithms[{i}] ({spec.label})"
            try:
                agent = make_agent(spec.algorithm, env, spec.config, seed=0, episodes=1)
            except (TypeError, ValueError) as err:
                raise _fail(experiment.source, where, str(err)) from None
            if spec.eval_model == "q" and not agent.uses_reward:
                raise _fail(
                    experiment.source,
                    f"{where}.eval_model",
                    f"{spec.algorithm} has no reward model; expected 'fused'",
                )
            teacher = experiment.teacher_of(spec)
            kinds = ALGORITHMS[spec.algorithm].kinds
            oracle = teacher.oracle or experiment.env
            if kinds and teacher.oracle is None and oracle not in ORACLES:
                raise _fail(
                    experiment.source,
                    f"{where}.teacher.oracle",
                    f"{oracle} has no oracle of its own; name one of "
                    f"{', '.join(o for o in ORACLES if o in ENVS)}, a policy as "
                    "'module:callable' or a model file (.zip)",
                )
            if kinds:
                _check_teacher(experiment.source, f"{where}.teacher", teacher, oracle, kinds, env)
            if teacher.kinds is not None and kinds:
                extra = set(teacher.kinds) - set(kinds)
                if extra:
                    raise _fail(
                        experiment.source,
                        f"{where}.teacher.kinds",
                        f"{spec.label} learns from {', '.join(kinds)}, not {', '.join(extra)}",
                    )
    finally:
        env.close()


def _check_teacher(
    source: str,
    where: str,
    teacher: TeacherSpec,
    oracle: str,
    kinds: tuple[str, ...],
    env: Any = None,
) -> None:
    from envs.teachers import make_oracle
    from envs.teachers.oracle_teacher import make_teacher

    try:
        built = make_oracle(oracle, teacher.oracle_actions)
        if env is not None:
            # One answer on a start state: an oracle whose actions do not fit fails here.
            built.advice(env, env.reset(seed=0)[0])
        make_teacher(built, kinds, teacher.probability, human=teacher.human, draw=teacher.draw)
    except (TypeError, ValueError) as err:
        raise _fail(source, where, str(err)) from None
