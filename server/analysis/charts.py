"""The results' charts, drawn on the server with matplotlib as SVG (the one way everywhere).

Each condition has its own colour, line style and marker, so that coinciding curves stay
visible; episodes are integer ticks; the same results give the same SVG, byte for byte.
"""

from __future__ import annotations

import io
from typing import Any

import matplotlib
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

LINE_STYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")

DISTINCT_FOR_HISTOGRAM = 5
"""Evaluations with at most this many distinct returns are shown as a histogram (thesis 5.15)."""


def condition_style(i: int) -> dict[str, str]:
    """Line style and marker of the ``i``-th condition (its colour is the axes' next one)."""
    return {"linestyle": LINE_STYLES[i % len(LINE_STYLES)], "marker": MARKERS[i % len(MARKERS)]}


def svg(figure: Figure) -> str:
    """The figure as an SVG document (fixed ids, no date: the same figure, the same bytes)."""
    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "coachable"}):
        figure.savefig(buffer, format="svg", bbox_inches="tight", metadata={"Date": None})
    text = buffer.getvalue()
    return text[text.index("<svg") :]


def learning_curves(results: dict[str, Any]) -> str:
    """Mean episodic return per episode and condition with its confidence band (fig. 5.9a)."""
    figure = Figure(figsize=(6.4, 3.6))
    ax = figure.add_subplot()
    for i, c in enumerate(results["conditions"]):
        curve = c["curve"]
        episodes = list(range(1, len(curve["mean"]) + 1))
        if not episodes:
            continue
        (line,) = ax.plot(episodes, curve["mean"], label=c["name"], **condition_style(i))
        low = [m if x is None else x for x, m in zip(curve["low"], curve["mean"], strict=True)]
        high = [m if x is None else x for x, m in zip(curve["high"], curve["mean"], strict=True)]
        ax.fill_between(episodes, low, high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("return per episode (mean over runs)")
    ax.set_title(f"Learning curves, {results['confidence_level']:.0%} confidence")
    if ax.lines:
        ax.legend()
    return svg(figure)


def interactions(results: dict[str, Any]) -> str:
    """Average interactions per episode by kind and condition (fig. 5.9c)."""
    figure = Figure(figsize=(6.4, 3.6))
    ax = figure.add_subplot()
    for i, c in enumerate(results["conditions"]):
        for j, (label, means) in enumerate(c["interactions_per_episode"].items()):
            ax.plot(
                range(1, len(means) + 1),
                means,
                linestyle=LINE_STYLES[j % len(LINE_STYLES)],  # the kind
                marker=MARKERS[i % len(MARKERS)],  # the condition
                label=f"{c['name']}: {label}",
            )
    ax.set_xlabel("episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("interactions per episode (mean over runs)")
    ax.set_title("Interactions per episode")
    if ax.lines:
        ax.legend(fontsize="small")
    return svg(figure)


def evaluations(results: dict[str, Any]) -> str:
    """The learned models' evaluation returns: boxplots, or a histogram for few distinct returns."""
    figure = Figure(figsize=(6.4, 3.6))
    ax = figure.add_subplot()
    named = [
        (c["name"], [x for run in c["evaluation"]["returns"] for x in run])
        for c in results["conditions"]
    ]
    named = [(n, v) for n, v in named if v]
    distinct = {x for _, v in named for x in v}
    if named and len(distinct) <= DISTINCT_FOR_HISTOGRAM:
        values = sorted(distinct)
        width = 0.8 / len(named)
        for i, (name, v) in enumerate(named):
            xs = [k + i * width for k in range(len(values))]
            ax.bar(xs, [v.count(x) / len(v) for x in values], width=width, label=name)
        ax.set_xticks([k + 0.4 - width / 2 for k in range(len(values))], [f"{x:g}" for x in values])
        ax.set_xlabel("return per evaluation episode")
        ax.set_ylabel("share of episodes")
        ax.legend()
    elif named:
        ax.boxplot([v for _, v in named], tick_labels=[n for n, _ in named])
        ax.set_ylabel("return per evaluation episode")
    ax.set_title("Final behaviour of the learned models")
    return svg(figure)


CHARTS = {"curves": learning_curves, "interactions": interactions, "evaluation": evaluations}
"""The charts by the name the page uses."""
