"""The generated part of docs/results.md: one table per experiment, its data and its figures.

For each experiment ``write_report`` writes ``docs/results/<experiment>.json`` (every run's
numbers, :class:`simulation.evidence.Evidence`), ``docs/results/<experiment>.md`` (the table)
and rewrites the block between ``<!-- results: NAME -->`` and ``<!-- end results: NAME -->``
in docs/results.md with the same table; the prose around the blocks is written by hand. The
figures of the first seed are copied to ``docs/figures/<experiment>_<figure>.png``.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Sequence
from pathlib import Path

from simulation.evidence import Evidence
from simulation.experiment import Experiment
from simulation.reproductions import Reproduction, Row

FIGURES = ("learning_curves", "evaluation", "interactions")


def begin_marker(name: str) -> str:
    """The line that opens experiment ``name``'s generated block."""
    return f"<!-- results: {name} (written by `coachable results`; edit around it) -->"


def end_marker(name: str) -> str:
    """The line that closes it."""
    return f"<!-- end results: {name} -->"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _budget(experiment: Experiment) -> str:
    budgets = sorted(
        {(experiment.runs_of(s), experiment.episodes_of(s)) for s in experiment.algorithms}
    )
    runs = " or ".join(f"{r} runs of {e} episodes" for r, e in budgets)
    return f"{runs}, {experiment.eval_episodes} evaluation episodes per model"


def render_table(
    experiment: Experiment, rows: Sequence[Row], seeds: Sequence[int], figures_seed: int
) -> str:
    """The generated block's content: what it rests on, then one row per claim."""
    seed_text = ", ".join(str(s) for s in seeds)
    lines = [
        f"Experiment seeds {seed_text} ({len(seeds)} seeds; each {_budget(experiment)}); "
        f"figures: seed {figures_seed}. Intervals are 95 % over the seeds' means (Student t); "
        "comparisons are paired over runs (Wilcoxon signed-rank, level 0.01); counts pool "
        "every seed's evaluation episodes (exact 95 % interval).",
        "",
        "| thesis | ours | verdict |",
        "|---|---|---|",
    ]
    for row in rows:
        verdict = f"**{row.verdict}**" if row.verdict != "—" else "—"
        if row.note:
            verdict += f": {row.note}"
        lines.append(f"| {_cell(row.thesis)} | {_cell(row.ours)} | {_cell(verdict)} |")
    return "\n".join(lines)


def replace_block(document: str, name: str, content: str) -> str | None:
    """``document`` with ``name``'s block holding ``content``; None if it has no such block."""
    pattern = re.compile(
        rf"^<!-- results: {re.escape(name)} .*?-->\n.*?^{re.escape(end_marker(name))}$",
        re.DOTALL | re.MULTILINE,
    )
    if not pattern.search(document):
        return None
    block = f"{begin_marker(name)}\n{content}\n{end_marker(name)}"
    return pattern.sub(lambda _: block, document, count=1)


def block_of(document: str, name: str) -> str | None:
    """The content of ``name``'s block in ``document`` (None if it has none)."""
    match = re.search(
        rf"^<!-- results: {re.escape(name)} .*?-->\n(.*?)\n^{re.escape(end_marker(name))}$",
        document,
        re.DOTALL | re.MULTILINE,
    )
    return match.group(1) if match else None


def write_report(
    experiment: Experiment,
    reproduction: Reproduction,
    evidence: Evidence,
    seeds: Sequence[int],
    out: Path,
    docs: Path,
    figures: bool = True,
    budget: dict[str, int | None] | None = None,
) -> list[Path]:
    """Write the experiment's data, table, block and (if ``figures``) the first seed's figures
    into ``docs``; the files written. ``budget`` is what the command line changed of the file's
    (runs, episodes, eval_episodes; None: the file's), kept so the table can be rendered again."""
    name = experiment.name
    tables = docs / "results"
    tables.mkdir(parents=True, exist_ok=True)
    data = {
        "experiment": name,
        "seeds": list(seeds),
        "budget": dict(budget or {}),
        **evidence.to_json(),
    }
    written = [tables / f"{name}.json", tables / f"{name}.md"]
    written[0].write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    table = render_table(experiment, reproduction.claims(evidence), seeds, seeds[0])
    title = experiment.title or name
    written[1].write_text(f"# {title}\n\n{table}\n", encoding="utf-8")
    results_md = docs / "results.md"
    if results_md.is_file():
        updated = replace_block(results_md.read_text(encoding="utf-8"), name, table)
        if updated is not None:
            results_md.write_text(updated, encoding="utf-8")
            written.append(results_md)
    figure_dir = docs / "figures"
    figure_dir.mkdir(parents=True, exist_ok=True)
    for stem in FIGURES:
        source = out / f"seed-{seeds[0]}" / f"{stem}.png"
        if figures and source.is_file():
            target = figure_dir / f"{name}_{stem}.png"
            shutil.copyfile(source, target)
            written.append(target)
    return written


def load_evidence(docs: Path, name: str) -> tuple[list[int], Evidence]:
    """The seeds and evidence ``docs/results/<name>.json`` holds."""
    data = json.loads((docs / "results" / f"{name}.json").read_text(encoding="utf-8"))
    return list(data["seeds"]), Evidence.from_json(data)


def load_budget(docs: Path, name: str) -> dict[str, int | None]:
    """The budget the stored runs had beyond the file's (``Experiment.with_budget`` keywords)."""
    data = json.loads((docs / "results" / f"{name}.json").read_text(encoding="utf-8"))
    return dict(data.get("budget", {}))
