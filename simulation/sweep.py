"""Grid search over hyperparameters: the thesis chose its learning rates this way (5.2.1, 5.2.3).

A grid maps keys to values. A key is a dotted path into an algorithm's configuration ("q.alpha",
"f.alpha", "weights.c.f", "fusion") or into its teacher ("teacher.probability",
"teacher.human.error"), optionally prefixed with an algorithm's label and a colon
("Advice:a.alpha") to touch that algorithm only. Every algorithm gets one variant per
combination of the values of the keys that apply to it (a configuration key applies when the
algorithm has that model, a teacher key when it learns from interaction); an algorithm no key
applies to runs once, as a reference. Variants keep their base algorithm's seeds, so settings are
compared on the same start states and teacher draws.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simulation.experiment import (
    CONFIG_KEYS,
    SCORES,
    AlgorithmSpec,
    Experiment,
    ExperimentError,
    TeacherSpec,
    check_experiment,
)
from simulation.results import Z95, by_algorithm, write_rows
from simulation.runner import RunResult, resolved_config

TEACHER_FIELDS = tuple(f.name for f in dataclasses.fields(TeacherSpec))


@dataclass(frozen=True)
class GridKey:
    """One key of a grid: an optional algorithm label and a path."""

    text: str
    label: str | None
    path: tuple[str, ...]

    @property
    def setting(self) -> str:
        """The key without the label, as shown in variant names."""
        return ".".join(self.path)

    @property
    def teacher(self) -> bool:
        """True for a key into the teacher's settings."""
        return self.path[0] == "teacher"


@dataclass(frozen=True)
class Variant:
    """One setting of one algorithm: its label, base label and the values it was given."""

    label: str
    base: str
    settings: dict[str, Any]


def parse_value(text: str) -> Any:
    """A grid value from the command line: a TOML value (0.1, 5, true, "ab") or a bare word."""
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_grid(args: Sequence[str]) -> dict[str, tuple[Any, ...]]:
    """``["q.alpha=0.01,0.1", ...]`` as {key: values}; ValueError explains a malformed one."""
    grid: dict[str, tuple[Any, ...]] = {}
    for arg in args:
        key, sep, values = arg.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise ValueError(f"--grid {arg!r}: expected key=v1,v2,... such as q.alpha=0.01,0.1")
        grid[key] = tuple(parse_value(v) for v in values.split(","))
    return grid


def parse_key(text: str, experiment: Experiment) -> GridKey:
    """The grid key ``text``; ValueError names what a key may be."""
    label, sep, path_text = text.rpartition(":")
    label_or_none = label if sep else None
    if label_or_none is not None and label_or_none not in [s.label for s in experiment.algorithms]:
        labels = ", ".join(s.label for s in experiment.algorithms)
        raise ValueError(f"grid key {text!r}: no algorithm labelled {label!r}; labels: {labels}")
    path = tuple(p for p in path_text.split("."))
    if not all(path):
        raise ValueError(f"grid key {text!r}: empty part in {path_text!r}")
    if path[0] == "teacher":
        if len(path) < 2 or path[1] not in TEACHER_FIELDS:
            raise ValueError(
                f"grid key {text!r}: expected teacher.<{'|'.join(TEACHER_FIELDS)}>[.setting]"
            )
        if path[1] == "human" and len(path) != 3:
            raise ValueError(f"grid key {text!r}: expected teacher.human.<setting>")
    elif path[0] not in CONFIG_KEYS:
        raise ValueError(
            f"grid key {text!r}: expected a path starting with one of "
            f"{', '.join(CONFIG_KEYS)} or teacher"
        )
    return GridKey(text, label_or_none, path)


def applies(key: GridKey, experiment: Experiment, spec: AlgorithmSpec) -> bool:
    """Whether ``key`` changes ``spec``."""
    from agents.registry import ALGORITHMS

    if key.label is not None and key.label != spec.label:
        return False
    if key.teacher:
        return bool(ALGORITHMS[spec.algorithm].kinds)
    return key.path[0] in resolved_config(experiment, spec)


def set_path(table: Mapping[str, Any], path: Sequence[str], value: Any) -> dict[str, Any]:
    """A deep copy of ``table`` with ``value`` at ``path``, creating tables on the way."""
    out = copy.deepcopy(dict(table))
    node = out
    for part in path[:-1]:
        child = node.get(part)
        node[part] = dict(child) if isinstance(child, dict) else {}
        node = node[part]
    node[path[-1]] = copy.deepcopy(value)
    return out


def _with_setting(
    experiment: Experiment, spec: AlgorithmSpec, key: GridKey, value: Any
) -> AlgorithmSpec:
    if not key.teacher:
        return dataclasses.replace(spec, config=set_path(spec.config, key.path, value))
    teacher = dataclasses.asdict(experiment.teacher_of(spec))
    field_name = key.path[1]
    if field_name == "human":
        teacher["human"] = set_path(teacher["human"] or {}, key.path[2:], value)
    elif field_name == "kinds":
        teacher["kinds"] = tuple(value) if isinstance(value, list) else (value,)
    else:
        teacher[field_name] = value
    return dataclasses.replace(spec, teacher=TeacherSpec(**teacher))


def _format(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def expand(
    experiment: Experiment, grid: Mapping[str, Sequence[Any]]
) -> tuple[Experiment, list[Variant]]:
    """The experiment with each algorithm replaced by its variants over ``grid``."""
    if not grid:
        raise ValueError("a sweep needs a grid: --grid key=v1,v2 or [sweep] grid in the file")
    keys = [parse_key(k, experiment) for k in grid]
    for key in keys:
        if not any(applies(key, experiment, s) for s in experiment.algorithms):
            raise ValueError(f"grid key {key.text!r} applies to none of the algorithms")
    specs: list[AlgorithmSpec] = []
    variants: list[Variant] = []
    for spec in experiment.algorithms:
        mine = [k for k in keys if applies(k, experiment, spec)]
        for combo in itertools.product(*(grid[k.text] for k in mine)):
            changed = spec
            for key, value in zip(mine, combo, strict=True):
                changed = _with_setting(experiment, changed, key, value)
            settings = {k.text: v for k, v in zip(mine, combo, strict=True)}
            suffix = ", ".join(
                f"{k.setting}={_format(v)}" for k, v in zip(mine, combo, strict=True)
            )
            label = f"{spec.label} {suffix}" if suffix else spec.label
            specs.append(
                dataclasses.replace(changed, label=label, seed_label=spec.seed_label or spec.label)
            )
            variants.append(Variant(label, spec.label, settings))
    swept = dataclasses.replace(experiment, algorithms=tuple(specs))
    try:
        check_experiment(swept)
    except ExperimentError as err:
        raise ValueError(f"the grid makes an invalid setting: {err}") from None
    return swept, variants


def run_scores(results: Sequence[RunResult], score: str) -> np.ndarray:
    """One score per run: its mean evaluation return, or its mean training return."""
    if score not in SCORES:
        raise ValueError(f"unknown score {score!r}; expected one of {', '.join(SCORES)}")
    key = "evaluation" if score == "eval" else "episodes"
    return np.array([np.mean([row["return"] for row in getattr(r, key)]) for r in results])


def sweep_rows(
    experiment: Experiment,
    variants: Sequence[Variant],
    results: Sequence[RunResult],
    score: str,
) -> list[dict[str, Any]]:
    """One row per variant: its settings, score with 95 % interval over runs, and summaries."""
    grouped = by_algorithm(experiment, results)
    rows = []
    for variant in variants:
        rs = grouped[variant.label]
        scores = run_scores(rs, score)
        half = Z95 * scores.std(ddof=1) / math.sqrt(len(scores)) if len(scores) > 1 else math.nan
        evaluation = [row for r in rs for row in r.evaluation]
        successes = [row["success"] for row in evaluation if row["success"] is not None]
        rows.append(
            {
                "algorithm": variant.base,
                "variant": variant.label,
                **variant.settings,
                "score": float(scores.mean()),
                "score_ci95_low": None if math.isnan(half) else float(scores.mean() - half),
                "score_ci95_high": None if math.isnan(half) else float(scores.mean() + half),
                # For the figure's band, which stays within the runs' scores (not in sweep.csv).
                "score_run_min": float(scores.min()),
                "score_run_max": float(scores.max()),
                "runs": len(rs),
                "train_return_mean": float(run_scores(rs, "train").mean()),
                "eval_return_mean": float(np.mean([row["return"] for row in evaluation]))
                if evaluation
                else None,
                "eval_success_rate": float(np.mean(successes)) if successes else None,
            }
        )
    return rows


def best_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The highest-scoring row of each algorithm, in the order the algorithms first appear."""
    best: dict[str, dict[str, Any]] = {}
    for row in rows:
        current = best.get(row["algorithm"])
        if current is None or row["score"] > current["score"]:
            best[row["algorithm"]] = row
    return list(best.values())


def format_table(rows: Sequence[dict[str, Any]], keys: Sequence[str], score: str) -> str:
    """A plain-text table of ``rows`` with the grid ``keys``, for the terminal."""
    header = ["algorithm", *keys, f"score ({score})", "95 % interval", "runs"]
    lines = []
    for row in rows:
        low, high = row["score_ci95_low"], row["score_ci95_high"]
        interval = "-" if low is None else f"[{low:.1f}, {high:.1f}]"
        lines.append(
            [
                row["algorithm"],
                *(_format(row[k]) if k in row else "-" for k in keys),
                f"{row['score']:.2f}",
                interval,
                str(row["runs"]),
            ]
        )
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)


def write_sweep(rows: Sequence[dict[str, Any]], keys: Sequence[str], out: Path) -> None:
    """sweep.csv (every variant) and best.csv (the best per algorithm) in ``out``."""
    columns = [
        "algorithm",
        "variant",
        *keys,
        "score",
        "score_ci95_low",
        "score_ci95_high",
        "runs",
        "train_return_mean",
        "eval_return_mean",
        "eval_success_rate",
    ]
    write_rows(out / "sweep.csv", columns, rows)
    write_rows(out / "best.csv", columns, best_rows(rows))


@dataclass
class SweepOutcome:
    """A sweep's rows (one per variant), the best per algorithm, and the run outcome."""

    rows: list[dict[str, Any]]
    best: list[dict[str, Any]]
    keys: list[str]
    score: str
    computed: int
    reused: int


def run_sweep(
    experiment: Experiment,
    grid: Mapping[str, Sequence[Any]] | None,
    out: str | Path,
    score: str | None = None,
    **options: Any,
) -> SweepOutcome:
    """Run every variant of ``experiment`` over ``grid`` (added to the file's own) into ``out``.

    ``options`` go to :func:`simulation.simulate.run_experiment` (backend, workers, address,
    progress, fresh). Writes the usual data files for all variants, sweep.csv, best.csv, the
    sweep figure, and the figures of the best variants in ``out/best``.
    """
    from simulation.plots import make_figures, save, sweep_figure
    from simulation.simulate import run_experiment

    full = {**experiment.sweep.grid, **dict(grid or {})}
    score = score or experiment.sweep.score
    if score not in SCORES:
        raise ValueError(f"unknown score {score!r}; expected one of {', '.join(SCORES)}")
    swept, variants = expand(experiment, full)
    out = Path(out)
    outcome = run_experiment(swept, out, figures=False, **options)
    rows = sweep_rows(swept, variants, outcome.results, score)
    keys = list(full)
    write_sweep(rows, keys, out)
    best = best_rows(rows)
    save(sweep_figure(swept, rows, keys, score), out, "sweep")
    chosen = {row["variant"] for row in best}
    best_experiment = dataclasses.replace(
        swept, algorithms=tuple(s for s in swept.algorithms if s.label in chosen)
    )
    make_figures(
        best_experiment, [r for r in outcome.results if r.algorithm in chosen], out / "best"
    )
    return SweepOutcome(rows, best, keys, score, outcome.computed, outcome.reused)
