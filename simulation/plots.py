"""Figures like the thesis's (5.2): learning curves, final behaviour, interactions per episode.

- ``learning_curves``: the mean episodic return per training episode with the Gaussian 95 %
  confidence band over runs, clipped at each episode to the range of the runs' returns (the
  Gaussian interval alone reaches returns no episode can have, e.g. -237 where -200 is the
  floor).
- ``evaluation``: boxplots of the evaluation returns of all learned models (box from the lower
  to the upper quartile, a line at the median); for the taxi, whose returns take a handful of
  values, a histogram of the share of evaluation episodes per return instead (figure 5.6).
- ``interactions``: the mean number of feedback and advice interactions per training episode.

Each is written as PNG (200 dpi) and SVG; identical runs give byte-identical files. Every
algorithm has its own colour, line style and marker (or hatch), so that coinciding curves stay
visible and the figures read in greyscale; episodes are integer ticks, and sweep keys are
labelled in words with their units.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from simulation.experiment import Experiment  # noqa: E402
from simulation.results import by_algorithm, mean_ci95  # noqa: E402
from simulation.runner import RunResult  # noqa: E402

FORMATS = ("png", "svg")
DPI = 200
FIGURE_STEMS = ("learning_curves", "evaluation", "interactions")
"""The figures :func:`make_figures` writes, each as every one of ``FORMATS``."""
SAVE_RC = {"svg.hashsalt": "coachable"}
"""Fixed ids in the SVG (no random salt), so identical runs give identical files."""
METADATA = {"svg": {"Date": None}, "png": {}}
"""No creation date in the files, for the same reason."""
LINE_STYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")
HATCHES = ("", "//", "..", "xx", "\\\\", "++", "oo", "--", "**", "||")
MARKS = 10
"""Markers per curve: enough to tell curves apart, few enough not to hide them."""


def colour(i: int) -> str:
    """The colour of the ``i``-th algorithm, the same in every figure."""
    return plt.get_cmap("tab10")(i % 10)


def line_style(i: int) -> dict:
    """Colour, line style and marker of the ``i``-th algorithm, unique per algorithm."""
    return {
        "color": colour(i),
        "linestyle": LINE_STYLES[i % len(LINE_STYLES)],
        "marker": MARKERS[i % len(MARKERS)],
    }


def mark_every(n: int, i: int, count: int) -> tuple[int, int]:
    """``markevery`` for the ``i``-th of ``count`` curves of ``n`` points: about ``MARKS``
    markers, each curve's shifted so that the markers of coinciding curves do not overlap."""
    every = max(1, n // MARKS)
    return (i * every // max(count, 1)) % every, every


def clipped_band(
    low: np.ndarray, high: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The band ``low``..``high`` clipped per column to the range of ``values`` (runs x
    points): a mean lies within its runs' range, a Gaussian interval of it need not."""
    return np.maximum(low, values.min(axis=0)), np.minimum(high, values.max(axis=0))


MODEL_NAMES = {
    "q": "Q (reward)",
    "f": "F (feedback)",
    "a": "A (advice)",
    "a_s": "A (supervised advice)",
}
PARAMETER_NAMES = {
    "alpha": "learning rate α",
    "gamma": "discount γ",
    "lam": "trace decay λ",
    "init": "initial value",
}
SETTING_LABELS = {
    "fusion": "fusion",
    "credit.k": "credited steps",
    "credit.min_react": "credit: shortest reaction (s)",
    "credit.max_react": "credit: longest reaction (s)",
    "policy.start": "exploration ε at the start",
    "policy.end": "exploration ε at the end",
    "policy.decay_episodes": "episodes of ε decay",
    "teacher.probability": "teacher: interaction probability per step",
    "teacher.human.delay_low": "teacher: shortest reaction delay (s)",
    "teacher.human.delay_high": "teacher: longest reaction delay (s)",
    "teacher.human.delay_median": "teacher: median reaction delay (s)",
    "teacher.human.delay_sigma": "teacher: σ of the log reaction delay",
    "teacher.human.delay_mean": "teacher: mean reaction delay (s)",
    "teacher.human.delay_shape": "teacher: shape k of the reaction delay",
    "teacher.human.delay_min": "teacher: least reaction delay (s)",
    "teacher.human.delay_max": "teacher: greatest reaction delay (s)",
    "teacher.human.error": "teacher: error rate (share of interactions)",
    "teacher.human.sparsity": "teacher: interaction probability per step",
    "teacher.human.fatigue": "teacher: fatigue (fall of the rate per episode)",
    "teacher.human.fatigue_floor": "teacher: least share of the first rate",
    "teacher.human.drift": "teacher: drift probability per episode",
    "teacher.human.budget": "teacher: interactions per episode",
}


def setting_label(key: str) -> str:
    """A sweep key in words, with its unit: "f.alpha" -> "F (feedback): learning rate α",
    "teacher.human.delay_high" -> "teacher: longest reaction delay (s)"; an unknown key as it
    is. A label prefix ("Advice:a.alpha") is kept in front."""
    label, _, path = key.rpartition(":")
    prefix = f"{label}: " if label else ""
    if path in SETTING_LABELS:
        return prefix + SETTING_LABELS[path]
    model, _, parameter = path.partition(".")
    if model in MODEL_NAMES and parameter in PARAMETER_NAMES:
        return f"{prefix}{MODEL_NAMES[model]}: {PARAMETER_NAMES[parameter]}"
    if path.startswith("weights."):
        return f"{prefix}weight {path.removeprefix('weights.')}"
    return key


def integer_episodes(ax: plt.Axes) -> None:
    """Episode ticks on whole numbers (a short run would get 1.5, 2.5, ...)."""
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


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
    with plt.rc_context(SAVE_RC):
        for fmt in FORMATS:
            path = out / f"{stem}.{fmt}"
            fig.savefig(path, dpi=DPI, bbox_inches="tight", metadata=METADATA[fmt])
            paths.append(path)
    plt.close(fig)
    return paths


def remove_figures(out: Path, stems: Sequence[str] = FIGURE_STEMS) -> list[Path]:
    """Delete the figures ``stems`` in ``out`` (a previous run's, which new numbers would sit
    beside); returns the files deleted."""
    removed = []
    for stem in stems:
        for fmt in FORMATS:
            path = Path(out) / f"{stem}.{fmt}"
            if path.is_file():
                path.unlink()
                removed.append(path)
    return removed


def learning_curves(experiment: Experiment, results: Sequence[RunResult]) -> plt.Figure:
    """Mean episodic return per training episode with the Gaussian 95 % band over runs,
    clipped at each episode to the range of the runs' (smoothed) returns."""
    fig, ax = plt.subplots(figsize=(7, 4))
    window = experiment.plots.smooth
    grouped = by_algorithm(experiment, results)
    for i, (label, rs) in enumerate(grouped.items()):
        returns = running_mean(
            np.array([[row["return"] for row in r.episodes] for r in rs]), window
        )
        mean, low, high = mean_ci95(returns)
        x = np.arange(1, mean.size + 1)
        ax.plot(
            x,
            mean,
            label=f"{label} ({len(rs)} runs)",
            lw=1.5,
            markersize=4,
            markevery=mark_every(mean.size, i, len(grouped)),
            **line_style(i),
        )
        if len(rs) > 1:
            low, high = clipped_band(low, high, returns)
            ax.fill_between(x, low, high, color=colour(i), alpha=0.2, lw=0)
    ax.set_xlabel("training episode")
    integer_episodes(ax)
    ylabel = "episodic return"
    if window > 1:
        ylabel += f" (mean of the last {window} episodes)"
    ax.set_ylabel(ylabel)
    ax.set_title(
        f"{_title(experiment)}\nmean episodic return, 95 % confidence band "
        "(Gaussian, clipped to the runs' range)"
    )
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
        order = list(by_algorithm(experiment, results))
        for patch, label in zip(box["boxes"], grouped, strict=True):
            i = order.index(label)
            patch.set_facecolor(colour(i))
            patch.set_alpha(0.5)
            patch.set_hatch(HATCHES[i % len(HATCHES)])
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
            hatch=HATCHES[order.index(label) % len(HATCHES)],
            edgecolor="black",
            linewidth=0.5,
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
    """Mean feedback (solid) and advice (dashed) interactions per training episode; each
    algorithm has its colour and marker."""
    fig, ax = plt.subplots(figsize=(7, 4))
    window = experiment.plots.smooth
    drawn = False
    grouped = by_algorithm(experiment, results)
    for i, (label, rs) in enumerate(grouped.items()):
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
                np.arange(1, mean.size + 1),
                mean,
                linestyle=style,
                color=colour(i),
                marker=MARKERS[i % len(MARKERS)],
                markersize=4,
                markevery=mark_every(mean.size, i, len(grouped)),
                label=f"{label}: {kind}",
            )
            drawn = True
    ax.set_xlabel("training episode")
    integer_episodes(ax)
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

    Algorithms that no key applies to are drawn as horizontal references. The band is the
    Gaussian 95 % interval of the score over runs, clipped to the range of the runs' scores.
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
                    ax.axhline(
                        mine[0]["score"],
                        ls=LINE_STYLES[i % len(LINE_STYLES)],
                        color=colour(i),
                        label=f"{base} (no such setting)",
                    )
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
            ax.plot(x, y, label=base, markersize=5, **line_style(i))
            if None not in low:
                if all("score_run_min" in row for row in line):
                    low = np.maximum(low, [row["score_run_min"] for row in line])
                    high = np.minimum(high, [row["score_run_max"] for row in line])
                ax.fill_between(x, low, high, color=colour(i), alpha=0.15, lw=0)
        if not numeric:
            ax.set_xticks(range(len(values)), [str(v) for v in values])
        elif min(values) > 0 and max(values) >= 10 * min(values):
            ax.set_xscale("log")  # learning rates are searched on a log scale
        elif all(isinstance(v, int) for v in values):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(setting_label(key))
        ax.set_ylabel("mean evaluation return" if score == "eval" else "mean training return")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize="small")
    fig.suptitle(
        f"{_title(experiment)}: sweep (score with 95 % band over runs, clipped to their range)"
    )
    return fig


def make_figures(experiment: Experiment, results: Sequence[RunResult], out: Path) -> list[Path]:
    """Write the three figures of ``results`` into ``out``; returns the files. A previous
    run's evaluation figure goes when this experiment has no evaluation."""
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
    else:
        remove_figures(out, ("evaluation",))
    paths += save(interactions_per_episode(experiment, results), out, "interactions")
    return paths
