"""The demo study seeded into an empty database: the thesis's second Mountain Car study (5.3.2).

Advice and TAMER within participants, in random order per participant; each with one
familiarization episode and three training runs of seven episodes; the participant may reset
an episode and finish a run early; five seconds of countdown between episodes. Both learn with
the Mountain Car RBF features of the simulations at a learning rate of 0.05; TAMER credits
feedback uniformly over reaction times from 0.2 s to 0.9 s. Participants read the title and
description of the study's template (``templates/mountain-car-2.toml``), never the conditions.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from server.studies.spec import ConditionSpec, StudySpec

_TEMPLATE = tomllib.loads(
    (Path(__file__).parent / "templates" / "mountain-car-2.toml").read_text(encoding="utf-8")
)

_PACE = {
    "episodes_per_run": 7,
    "runs": 3,
    "familiarization": True,
    "resettable": True,
    "stoppable": True,
    "countdown_s": 5.0,
    "interaction_limit": None,
}

DEMO_STUDY = StudySpec(
    slug="mountain-car-2",
    name="Mountain Car (2): advice or feedback",
    title=_TEMPLATE["title"],
    description=_TEMPLATE["description"],
    condition_order="random",
    conditions=[
        ConditionSpec(
            name="Advice",
            env="mountain_car",
            algorithm="advice",
            interaction="advice",
            hyperparameters={"a": {"alpha": 0.05}},
            **_PACE,
        ),
        ConditionSpec(
            name="TAMER",
            env="mountain_car",
            algorithm="tamer",
            interaction="feedback",
            hyperparameters={
                "f": {"alpha": 0.05},
                "credit": {"rule": "uniform", "min_react": 0.2, "max_react": 0.9},
            },
            **_PACE,
        ),
    ],
)
