"""The thesis's statements about each simulation, and how our runs over seeds bear them out.

Each experiment file that reproduces part of the thesis has a :class:`Reproduction` here: which
numbers a run is reduced to (:mod:`simulation.evidence`) and the claims, each a function of the
evidence that returns a table row: the thesis's statement, our number with its interval and
seed count, and a verdict (:data:`simulation.claims.VERDICTS`) decided by a stated rule, with
the reason where it is known. ``coachable results`` writes these rows into docs/results.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from simulation.evidence import Crossing, Evidence, Outcome, Window, crossing_estimate


@dataclass(frozen=True)
class Row:
    """One claim: what the thesis says, what we measured, the verdict and why."""

    thesis: str
    ours: str
    verdict: str
    note: str = ""


Claims = Callable[[Evidence], list[Row]]


@dataclass(frozen=True)
class Reproduction:
    """How one experiment file's runs are reduced and judged."""

    experiment: str
    """The experiment file's stem, e.g. "gridworld"."""
    claims: Claims
    windows: Mapping[str, Window] = field(default_factory=dict)
    outcomes: Mapping[str, Outcome] = field(default_factory=dict)
    crossings: Mapping[str, Crossing] = field(default_factory=dict)

    def evidence(self, results) -> Evidence:
        """The evidence of ``results`` (experiment seed -> runs)."""
        return Evidence.from_results(results, self.windows, self.outcomes, self.crossings)


def _seeds(evidence: Evidence) -> str:
    n = len(evidence.seed_list)
    return f"{n} seed{'s' if n != 1 else ''}"


def _better(evidence: Evidence, a: str, b: str, number: str) -> tuple[str, str]:
    """Text and verdict of "a is higher than b on number", paired over runs."""
    c = evidence.compare(a, b, number)
    if c.difference > 0 and c.significant:
        verdict = "reproduced"
    elif c.difference > 0:
        verdict = "weaker"
    else:
        verdict = "not reproduced"
    return f"{a} − {b}: {c.text()}", verdict


def _worst(verdicts: list[str]) -> str:
    from simulation.claims import VERDICTS

    return max(verdicts, key=VERDICTS.index)


# -- gridworld (5.2.1) ----------------------------------------------------------------------

ORACLE_GRID = ("SRL", "Advice", "TAMER")
CHEST = 30.0
"""An episode returning more than this reached the chest (+50): the coins give at most 10 - 1."""


def gridworld_claims(e: Evidence) -> list[Row]:
    rows = []
    parts, verdicts = [], []
    for label in ("SARSA", *ORACLE_GRID):
        estimate, never = crossing_estimate(e.crossing(label, "chest"))
        text = estimate.text(0) if estimate else "never"
        parts.append(
            f"{label} {text}" + (f" (never in {never} seeds)" if never and estimate else "")
        )
        if label != "SARSA":
            late = never or (estimate is not None and estimate.high > 50)
            verdicts.append("weaker" if late else "reproduced")
    rows.append(
        Row(
            "With the oracle the agent reaches the chest (+50) after a short training time.",
            "first episode whose mean return shows the chest (> 30): " + "; ".join(parts),
            _worst(verdicts),
            "rule: every oracle-taught algorithm's interval ends within the first half of training",
        )
    )
    chest = e.count("SARSA", "chest")
    runs = e.runs_with("SARSA", "chest")
    rows.append(
        Row(
            "SARSA only learns to find the lower goals.",
            f"SARSA's evaluation episodes at the chest: {chest.text()}; "
            f"runs whose model goes for the chest: {runs.k} of {runs.n}",
            "reproduced" if chest.k == 0 else "weaker" if chest.rate < 0.5 else "not reproduced",
            ""
            if chest.k == 0
            else "SARSA mostly settles on the coins, but some of its runs find the chest",
        )
    )
    texts, verdicts = [], []
    for label in ORACLE_GRID:
        text, verdict = _better(e, label, "SARSA", "eval")
        texts.append(text)
        verdicts.append(verdict)
    rows.append(
        Row(
            "SARSA's final behaviour is worse than the interactive algorithms'.",
            "evaluation return, " + "; ".join(texts),
            _worst(verdicts),
        )
    )
    tamer = e.count("TAMER", "no goal")
    rows.append(
        Row(
            "TAMER never fails to reach a goal (return −200) in evaluation, the only one.",
            "evaluation episodes without a goal: "
            + "; ".join(f"{label} {e.count(label, 'no goal').text()}" for label in e.labels()),
            "reproduced" if tamer.k == 0 else "not reproduced",
            "TAMER never fails; here the others do not fail either (next row)"
            if all(e.count(label, "no goal").k == 0 for label in e.labels())
            else "",
        )
    )
    srl, sarsa = e.count("SRL", "no goal"), e.count("SARSA", "no goal")
    comparison = e.compare("SRL", "SARSA", "eval no goal")
    fails_more = comparison.difference > 0 and comparison.significant
    rows.append(
        Row(
            "SRL fails to reach a goal more often than SARSA (8.8 % against 3 %); Advice 0.4 %.",
            f"SRL {srl.text()}; SARSA {sarsa.text()}; Advice {e.count('Advice', 'no goal').text()}",
            "reproduced" if fails_more else "not reproduced",
            ""
            if fails_more
            else "SRL's Q starts at −50 and is updated along the oracle's "
            "paths, which all lead to the chest; the thesis does not say where its SRL got stuck",
        )
    )
    return rows


GRIDWORLD = Reproduction(
    "gridworld",
    gridworld_claims,
    windows={"last 20": (-20, None)},
    outcomes={
        "chest": lambda row: row["return"] > CHEST,
        "no goal": lambda row: bool(row["truncated"]),
    },
    crossings={"chest": Crossing(CHEST)},
)

# -- taxi (5.2.2) ---------------------------------------------------------------------------


def taxi_claims(e: Evidence) -> list[Row]:
    advice = e.count("Advice", "not 15")
    tamer = e.share("TAMER", "15")
    sarsa_more = e.count("SARSA", "two or more")
    sarsa_goal = e.share("SARSA", "goal")
    rows = [
        Row(
            "With Advice all evaluation episodes reach the optimal 15.",
            f"Advice's episodes below 15: {advice.text()}",
            "reproduced" if advice.k == 0 else "weaker",
        ),
        Row(
            "TAMER's models reach 15 in most cases.",
            f"TAMER's share of 15: {tamer.text(1, 100, ' %')} ({_seeds(e)})",
            "reproduced" if tamer.low > 0.5 else "weaker",
        ),
        Row(
            "SARSA brings at most one passenger to the goal.",
            f"SARSA's episodes with two or more delivered: {sarsa_more.text()}",
            "reproduced" if sarsa_more.k == 0 else "weaker",
        ),
        Row(
            "SARSA approaches the goal directly in most runs.",
            f"SARSA's episodes that end at the goal: {sarsa_goal.text(1, 100, ' %')}; "
            "the rest run out of time",
            "reproduced" if sarsa_goal.low > 0.5 else "not reproduced",
            ""
            if sarsa_goal.low > 0.5
            else "most SARSA models wander until the time limit "
            "(ε falls to 0 and the greedy policy loops)",
        ),
    ]
    fires = {label: e.count(label, "fire") for label in e.labels()}
    rows.append(
        Row(
            "All algorithms, SARSA too, learn to always avoid the fires.",
            "episodes in a fire: "
            + "; ".join(f"{label} {c.text()}" for label, c in fires.items())
            + "; runs with one: "
            + ", ".join(f"{label} {e.runs_with(label, 'fire').k}" for label in fires),
            "reproduced" if all(c.k == 0 for c in fires.values()) else "weaker",
            ""
            if all(c.k == 0 for c in fires.values())
            else "rare but not never: the RBF models' values spread to the cells next to the "
            "fires, and a few models step into one from some start states",
        )
    )
    return rows


TAXI = Reproduction(
    "taxi",
    taxi_claims,
    outcomes={
        "fire": lambda row: row["return"] == -15.0,
        "15": lambda row: row["return"] == 15.0,
        "not 15": lambda row: row["return"] != 15.0,
        "two or more": lambda row: row["return"] >= 3.0,
        "goal": lambda row: not row["truncated"] and row["return"] >= 0.0,
    },
)

# -- Mountain Car without reward (5.2.3, figure 5.7) ---------------------------------------

ORACLE_MC = ("TAMER", "Advice", "Advised TAMER")
MC_RETURNS = (-200.0, 0.0)
"""The range of a Mountain Car return: intervals over three seeds are clipped to it."""


def _mc(e: Evidence, label: str, number: str) -> str:
    """A Mountain Car return's estimate over seeds as text."""
    return e.estimate(label, number, MC_RETURNS).text()


def mountain_car_claims(e: Evidence) -> list[Row]:
    early = {label: e.estimate(label, "train 6-20", MC_RETURNS) for label in ORACLE_MC}
    near = all(x.low >= -150 and x.high <= -120 for x in early.values())
    texts, verdicts = [], []
    for label in ORACLE_MC:
        text, verdict = _better(e, "SARSA", label, "eval")
        texts.append(text)
        verdicts.append(verdict)
    evals = {label: e.estimate(label, "eval", MC_RETURNS) for label in ORACLE_MC}
    spread = max(x.mean for x in evals.values()) - min(x.mean for x in evals.values())
    step, kind = "Advised TAMER", "Advised TAMER (draw per kind)"
    rows = [
        Row(
            "Learning only from the oracle, a return of about −135 is reached very quickly.",
            "mean return of episodes 6–20: "
            + "; ".join(f"{label} {x.text()}" for label, x in early.items()),
            "reproduced" if near else "weaker",
            "rule: every interval within [−150, −120]",
        ),
        Row(
            "The oracle's advice is not optimal: in the long run SARSA is clearly better.",
            "evaluation return, " + "; ".join(texts),
            _worst(verdicts),
        ),
        Row(
            "Curves and final behaviour look alike for all oracle-taught algorithms.",
            "evaluation return: "
            + "; ".join(f"{label} {x.text()}" for label, x in evals.items())
            + f" (spread of the means {spread:.1f})",
            "reproduced" if spread < 10 else "weaker",
            "rule: the means lie within 10 points",
        ),
    ]
    if kind in e.runs:
        rows.append(
            Row(
                "(not in the thesis) Advised TAMER with one draw per step against one per kind.",
                f"interactions per episode {e.estimate(step, 'interactions').text()} against "
                f"{e.estimate(kind, 'interactions').text()}; evaluation "
                f"{_mc(e, step, 'eval')} against {_mc(e, kind, 'eval')}; "
                f"{e.compare(kind, step, 'eval').text()}",
                "—",
            )
        )
    return rows


MOUNTAIN_CAR = Reproduction(
    "mountain_car",
    mountain_car_claims,
    windows={"6-20": (5, 20), "last 50": (-50, None)},
)

# -- Mountain Car with reward (5.2.3, figure 5.8) ------------------------------------------


def mountain_car_reward_claims(e: Evidence) -> list[Row]:
    rows = []
    texts, verdicts = [], []
    for fast in ("Sim Advice", "Sim"):
        text, verdict = _better(e, fast, "Sim TAMER", "train")
        texts.append(text)
        verdicts.append(verdict)
    rows.append(
        Row(
            "Sim Advice and Sim learn fastest, faster than Sim TAMER.",
            "mean training return, " + "; ".join(texts),
            _worst(verdicts),
        )
    )
    text, verdict = _better(e, "Sim TAMER", "SARSA", "train")
    rows.append(Row("Sim TAMER also speeds training up against SARSA.", text, verdict))
    srl = e.compare("SRL", "SARSA", "train")
    rows.append(
        Row(
            "SRL brings no substantial improvement over SARSA.",
            f"mean training return, SRL − SARSA: {srl.text()}",
            "reproduced" if srl.difference < 5 else "not reproduced",
            "rule: less than 5 points better",
        )
    )
    texts, verdicts, differences = [], [], []
    for label in ("SRL", "Sim TAMER", "Sim Advice", "Sim"):
        c = e.compare("SARSA", label, "eval")
        differences.append(c.difference)
        texts.append(f"SARSA − {label}: {c.text()}")
        verdicts.append(
            "reproduced"
            if c.difference > 0 and c.significant
            else "weaker"
            if c.difference > 0
            else "not reproduced"
        )
    rows.append(
        Row(
            "In evaluation the interactive algorithms are slightly worse than SARSA.",
            "evaluation return, " + "; ".join(texts),
            _worst(verdicts),
            _evaluation_note(_worst(verdicts), differences),
        )
    )
    texts, verdicts = [], []
    for cs, ab in (("Sim TAMER (CS)", "Sim TAMER"), ("Sim Advice (CS)", "Sim Advice")):
        ratio = e.estimate(cs, "flicker").mean / e.estimate(ab, "flicker").mean
        slower = e.compare(ab, cs, "train first 50")
        texts.append(
            f"{cs} changes its action {ratio:.1f}× as often as {ab}; first 50 episodes, "
            f"{ab} − {cs}: {slower.text()}"
        )
        verdicts.append("reproduced" if ratio > 2 and slower.significant else "weaker")
    rows.append(
        Row(
            "Control Sharing did not work: it flickers between actions where Mountain Car "
            "needs one action kept (C = 2, the Control Sharing fusion's default).",
            "; ".join(texts),
            _worst(verdicts),
        )
    )
    step, kind = "Sim", "Sim (draw per kind)"
    if kind in e.runs:
        rows.append(
            Row(
                "(not in the thesis) Sim with one draw per step against one per kind.",
                f"interactions per episode {e.estimate(step, 'interactions').text()} against "
                f"{e.estimate(kind, 'interactions').text()}; mean training return "
                f"{_mc(e, step, 'train')} against {_mc(e, kind, 'train')}"
                f"; {e.compare(kind, step, 'train').text()}; evaluation "
                f"{_mc(e, step, 'eval')} against {_mc(e, kind, 'eval')}",
                "—",
            )
        )
    return rows


def _evaluation_note(verdict: str, differences: list[float]) -> str:
    if verdict == "reproduced":
        return ""
    if all(d < 0 for d in differences):
        return (
            "here every interactive algorithm's models are better than SARSA's, though not "
            "significantly at 0.01: 150 episodes leave SARSA (Q = −120) short of its final policy"
        )
    return "the evaluations differ by a few points either way and do not tell them apart"


MOUNTAIN_CAR_REWARD = Reproduction(
    "mountain_car_reward",
    mountain_car_reward_claims,
    windows={"first 50": (0, 50)},
)

# -- SARSA(lambda) against the textbook ------------------------------------------------------

TEXTBOOK = "SARSA(λ) α = 0.5/8"
THESIS_ALPHA = "SARSA(λ) α = 0.01"
ACCUMULATING = "SARSA(λ) α = 0.5/8, accumulating"


def textbook_claims(e: Evidence) -> list[Row]:
    estimate, never = crossing_estimate(e.crossing(TEXTBOOK, "solved"))
    within = estimate is not None and not never and estimate.low >= 170 and estimate.high <= 250
    rows = [
        Row(
            "(Sutton & Barto) linear SARSA(λ), 8 tilings, replacing traces: the 100-episode "
            "mean reaches −110 after roughly 200–220 episodes.",
            f"{TEXTBOOK}: episode {estimate.text(0) if estimate else 'never'}"
            + (f", never in {never} seeds" if never else "")
            + f"; mean of the last 100 episodes {_mc(e, TEXTBOOK, 'train last 100')}",
            "reproduced" if within else "weaker",
            "rule: the interval lies within episodes 170–250",
        )
    ]
    slow, slow_never = crossing_estimate(e.crossing(THESIS_ALPHA, "solved"))
    rows.append(
        Row(
            "(thesis table 5.2) α = 0.01 with the thesis's accumulating traces.",
            f"episode {slow.text(0) if slow else 'never'}"
            + (f", never in {slow_never} seeds" if slow_never else "")
            + "; mean of the last 100 episodes "
            + _mc(e, THESIS_ALPHA, "train last 100"),
            "—",
        )
    )
    if ACCUMULATING in e.runs:
        rows.append(
            Row(
                "(why the textbook row keeps replacing traces) α = 0.5/8 with accumulating traces.",
                f"mean training return {_mc(e, ACCUMULATING, 'train')}",
                "—",
            )
        )
    return rows


MOUNTAIN_CAR_SARSA = Reproduction(
    "mountain_car_sarsa",
    textbook_claims,
    windows={"last 100": (-100, None)},
    crossings={"solved": Crossing(-110.0, window=100)},
)

REPRODUCTIONS: dict[str, Reproduction] = {
    r.experiment: r
    for r in (GRIDWORLD, TAXI, MOUNTAIN_CAR, MOUNTAIN_CAR_REWARD, MOUNTAIN_CAR_SARSA)
}
"""The reproductions by experiment file stem."""
