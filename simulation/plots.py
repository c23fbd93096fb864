"""Figures like the thesis's (5.2): learning curves, final behaviour, interactions per episode.

- ``learning_curves``: the mean episodic return per training episode with the Gaussian 95 %
  confidence band.
- ``evaluation``: boxplots of the evaluation returns of all learned models (box from the lower
  to the upper quartile, a line at the median); for the taxi, whose returns take a handful of
  values, a histogram of the share of evaluation episodes per return instead (figure 5.6).
- ``interactions``: the mean number of feedback and advice interactions per training episode.

Each is written as PNG and SVG.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from simulation.experiment import Experiment  # noqa: E402
from simulation.results import by_algorithm, mean_ci95  # noqa: E402
from simulation.runner import RunResult  # noqa: E402

FORMATS = ("png", "svg")
DPI = 90


def colour(i: int) -> str:
    """The colour of the ``i``-th algorithm, the same in every figure."""
    return plt.get_cmap("tab10")(i % 10)


def running_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` episodes along the last axis (shorter at the start)."""
    if window <= 1:
        return np.asarray(values, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    csum = np.cumsum(values, axis=-1)
    out = np.empty_like(csum)
    n = values.shape[-1]
    for j in range(n):
        lo = j - window
        total = csum[..., j] - (csum[..., lo] if lo >= 0 else 0.0)
        out[..., j] = total / min(j + 1, window)
    return out


def legend(ax: plt.Axes) -> None:
    """A legend inside the axes when it is short, to the right of them when it is long."""
    if len(ax.get_legend_handles_labels()[0]) > 4:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend(fontsize="small", loc="best")


def _title(experiment: Experiment) -> str:
    return experiment.title or experiment.name


def save(fig: plt.Figure, out: Path, stem: str) -> list[Path]:
    """Write ``fig`` as ``stem``.png and ``stem``.svg into ``out``; returns the paths."""
    paths = []
    for fmt in FORMATS:
        path = out / f"{stem}.{fmt}"
        fig.savefig(path, dpi=DPI, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def learning_curves(experiment: Experiment, results: Sequence[RunResult]) -> plt.Figure:
    """Mean episodic return per training episode with the Gaussian 95 % band."""
    fig, ax = plt.subplots(figsize=(7, 4))
    window = experiment.plots.smooth
    for i, (label, rs) in enumerate(by_algorithm(experiment, results).items()):
        returns = running_mean(
            np.array([[row["return"] for row in r.episodes] for r in rs]), window
        )
        mean, low, high = mean_ci95(returns)
        x = np.arange(1, mean.size + 1)
        ax.plot(x, mean, color=colour(i), label=f"{label} ({len(rs)} runs)", lw=1.5)
        if len(rs) > 1:
            ax.fill_between(x, low, high, color=colour(i), alpha=0.2, lw=0)
    ax.set_xlabel("training episode")
    ylabel = "episodic return"
    if window > 1:
        ylabel += f" (mean of the last {window} episodes)"
    ax.set_ylabel(ylabel)
    ax.set_title(f"{_title(experiment)}\nmean episodic return with 95 % confidence band")
    ax.grid(alpha=0.3)
    legend(ax)
    return fig


def evaluation_boxplots(experiment: Experiment, results: Sequence[RunResult]) -> plt.Figure:
    """Boxplots of the evaluation returns per algorithm."""
    grouped = {k: v for k, v in by_algorithm(experiment, results).items() if v[0].evaluation}
    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(grouped) + 2), 4))
    data = [[row["return"] for r in rs for row in r.evaluation] for rs in grouped.values()]
    if data:
        box = ax.boxplot(
            data, tick_labels=list(grouped), patch_artist=True, medianprops={"color": "black"}
        )
        for patch, label in zip(box["boxes"], grouped, strict=True):
            patch.set_facecolor(colour(list(by_algorithm(experiment, results)).index(label)))
            patch.set_alpha(0.5)
    ax.set_ylabel("evaluation return")
    ax.set_title(
        f"{_title(experiment)}: final behaviour ({experiment.eval_episodes} episodes/model)"
    )
    ax.grid(alpha=0.3, axis="y")
    plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    return fig


def evaluation_histogram(experiment: Experiment, results: Sequence[RunResult]) -> plt.Figure:
    """Share of evaluation episodes per distinct return, a group of bars per return."""
    grouped = {k: v for k, v in by_algorithm(experiment, results).items() if v[0].evaluation}
    order = list(by_algorithm(experiment, results))
    returns = {
        k: np.array([row["return"] for r in rs for row in r.evaluation])
        for k, rs in grouped.items()
    }
    values = sorted({float(v) for rs in returns.values() for v in rs})
    fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(values) * max(len(grouped), 1) / 2 + 3), 4))
    width = 0.8 / max(len(grouped), 1)
    x = np.arange(len(values))
    for j, (label, rs) in enumerate(returns.items()):
        share = [float(np.mean(rs == v)) for v in values]
        ax.bar(
            x + (j - (len(grouped) - 1) / 2) * width,
            share,
            width,
            label=label,
            color=colour(order.index(label)),
        )
    ax.set_xticks(x, [f"{v:g}" for v in values])
    ax.set_xlabel("evaluation return")
    ax.set_ylabel("share of evaluation episodes")
    ax.set_ylim(0, 1)
    ax.set_title(f"{_title(experiment)}: final behaviour")
    ax.grid(alpha=0.3, axis="y")
    legend(ax)
    return fig


def interactions_per_episode(experiment: Experiment, results: Sequence[RunResult]) -> plt.Figure:
    """Mean feedback (solid) and advice (dashed) interactions per training episode."""
    fig, ax = plt.subplots(figsize=(7, 4))
    window = experiment.plots.smooth
    drawn = False
    for i, (label, rs) in enumerate(by_algorithm(experiment, results).items()):
        for kind, style in (("feedback", "-"), ("advice", "--")):
            counts = np.array(
                [
                    [
                        sum(v for k, v in row.items() if k.startswith(f"{kind}_"))
                        for row in r.episodes
                    ]
                    for r in rs
                ],
                dtype=np.float64,
            )
            if not counts.any():
                continue
            mean = running_mean(counts, window).mean(axis=0)
            ax.plot(
                np.arange(1, mean.size + 1), mean, style, color=colour(i), label=f"{label}: {kind}"
            )
            drawn = True
    ax.set_xlabel("training episode")
    ax.set_ylabel("interactions per episode (mean over runs)")
    ax.set_title(f"{_title(experiment)}: interactions")
    ax.grid(alpha=0.3)
    if drawn:
        legend(ax)
    else:
        ax.text(
            0.5, 0.5, "no algorithm learns from interaction", ha="center", transform=ax.transAxes
        )
    return fig


def sweep_figure(
    experiment: Experiment, rows: Sequence[dict], keys: Sequence[str], score: str
) -> plt.Figure:
    """Score against each grid key, one line per algorithm, the other keys at their first value.

    Algorithms that no key applies to are drawn as dashed horizontal references.
    """
    fig, axes = plt.subplots(1, len(keys), figsize=(4.5 * len(keys) + 1, 4), squeeze=False)
    bases = list(dict.fromkeys(row["algorithm"] for row in rows))
    first = {k: next(row[k] for row in rows if k in row) for k in keys}
    for ax, key in zip(axes[0], keys, strict=True):
        values = list(dict.fromkeys(row[key] for row in rows if key in row))
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        x_of = {v: (float(v) if numeric else i) for i, v in enumerate(values)}
        for i, base in enumerate(bases):
            mine = [row for row in rows if row["algorithm"] == base]
            if key not in mine[0]:
                if not any(k in mine[0] for k in keys):
                    ax.axhline(mine[0]["score"], ls="--", color=colour(i), label=base)
                continue
            line = [
                row
                for row in mine
                if all(row[k] == first[k] for k in keys if k in row and k != key)
            ]
            line.sort(key=lambda row: x_of[row[key]])
            x = [x_of[row[key]] for row in line]
            y = [row["score"] for row in line]
            low = [row["score_ci95_low"] for row in line]
            high = [row["score_ci95_high"] for row in line]
            ax.plot(x, y, "o-", color=colour(i), label=base)
            if None not in low:
                ax.fill_between(x, low, high, color=colour(i), alpha=0.15, lw=0)
        if not numeric:
            ax.set_xticks(range(len(values)), [str(v) for v in values])
        elif min(values) > 0 and max(values) >= 10 * min(values):
            ax.set_xscale("log")  # learning rates are searched on a log scale
        ax.set_xlabel(key)
        ax.set_ylabel("mean evaluation return" if score == "eval" else "mean training return")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize="small")
    fig.suptitle(f"{_title(experiment)}: sweep (score with 95 % band over runs)")
    return fig


def make_figures(experiment: Experiment, results: Sequence[RunResult], out: Path) -> list[Path]:
    """Write the three figures of ``results`` into ``out``; returns the files."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = save(learning_curves(experiment, results), out, "learning_curves")
    if experiment.eval_episodes:
        plot = (
            evaluation_histogram
            if experiment.plots.evaluation == "histogram"
            else evaluation_boxplots
        )
        paths += save(plot(experiment, results), out, "evaluation")
    paths += save(interactions_per_episode(experiment, results), out, "interactions")
    return paths
