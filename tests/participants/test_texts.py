"""What the form and instruction pages say: the final questions a study gives a basis for, and
the instructions of every env and interaction kind in both languages."""

from __future__ import annotations

import itertools
from typing import Any

import pytest

from envs import ENVS
from server.db.models import Condition, Study
from server.forms.schema import Form
from server.i18n import MISSING_MARKER, default_catalog
from server.participants.flow import Page
from server.participants.pages import View, final_form, instruction_texts, page_form
from tests.participants.conftest import GAMES_FORM

NOUNS = {
    ("mountain_car", "en"): "car",
    ("mountain_car", "de"): "Auto",
    ("lunar_lander", "en"): "spaceship",
    ("lunar_lander", "de"): "Raumschiff",
    ("taxi", "en"): "taxi",
    ("taxi", "de"): "Taxi",
    ("gridworld", "en"): "smiley",
    ("gridworld", "de"): "Smiley",
}
"""What each env's instructions call the agent, as the thesis's forms do."""


def condition(env: str = "mountain_car", interaction: str = "feedback", wait: int = 68, **kw):
    """A condition as the database holds it (not stored)."""
    fields = {
        "position": 0,
        "name": f"{env} {interaction} {wait}",
        "env": env,
        "algorithm": "tamer",
        "interaction": interaction,
        "veto": None,
        "step_wait_ms": wait,
        "interaction_limit": None,
        "episodes_per_run": 7,
        "runs": 3,
        "familiarization": True,
        "resettable": True,
        "stoppable": True,
        "countdown_s": 5.0,
    }
    return Condition(**{**fields, **kw})


def question_ids(conditions: list[Condition], template: str | None = None) -> list[str]:
    return [q.id for q in final_form(conditions, template).questions]


# -- the final questions -----------------------------------------------------------------------


def test_one_env_with_feedback_only_keeps_just_the_remarks() -> None:
    feedback = [condition(interaction="feedback"), condition(interaction="feedback", wait=68)]
    assert question_ids(feedback) == ["remarks"]
    assert final_form(feedback).id == "final_mountain_car"


def test_feedback_and_advice_are_compared() -> None:
    both_kinds = [condition(interaction="feedback"), condition(interaction="advice")]
    assert question_ids(both_kinds) == ["easier", "better_results", "remarks"]
    lander = [condition("lunar_lander", "feedback", 63), condition("lunar_lander", "advice", 63)]
    assert final_form(lander).id == "final_lunar_lander"
    assert question_ids(lander) == ["easier", "better_results", "remarks"]
    assert question_ids([condition(interaction="both")]) == ["easier", "better_results", "remarks"]


def test_the_taxi_at_two_speeds_asks_about_the_speed_of_each_kind_given_at_both() -> None:
    taxi = [
        condition("taxi", kind, wait)
        for kind, wait in itertools.product(("feedback", "advice"), (1200, 600))
    ]
    assert final_form(taxi).id == "final_taxi"
    assert question_ids(taxi) == [
        "easier",
        "better_results",
        "speed_feedback",
        "speed_advice",
        "remarks",
    ]
    advice_twice = [condition("taxi", "advice", 1200), condition("taxi", "advice", 600)]
    assert question_ids(advice_twice) == ["speed_advice", "remarks"]
    one_pace = [condition("taxi", "feedback", 1200), condition("taxi", "advice", 1200)]
    assert question_ids(one_pace) == ["easier", "better_results", "remarks"]
    # Feedback at two paces, advice at one: only the feedback's speed is asked.
    mixed = taxi[:3]
    assert question_ids(mixed) == ["easier", "better_results", "speed_feedback", "remarks"]
    # Feedback given beside preference queries is feedback: its pace counts, and with advice
    # elsewhere the kinds are compared.
    queried = [condition("taxi", "feedback+preference", 1200), condition("taxi", "feedback", 600)]
    assert question_ids(queried) == ["speed_feedback", "remarks"]
    compared = [condition("taxi", "feedback+preference", 1200), condition("taxi", "advice", 1200)]
    assert question_ids(compared) == ["easier", "better_results", "remarks"]


def test_a_template_a_study_names_is_pruned_a_whole_form_is_not() -> None:
    car = [condition(interaction="feedback"), condition(interaction="advice")]
    assert question_ids(car, "final_taxi") == ["easier", "better_results", "remarks"]

    study = Study(slug="s", name="s", questionnaires={"final": "final_taxi"})
    study.conditions = [condition(interaction="feedback", position=0)]
    study.conditions.append(condition(interaction="feedback", position=1, wait=200))

    class Someone:
        condition_order = [0, 1]

    # Feedback only, at two paces: no comparison of kinds, no speed of advice.
    named = page_form(study, Someone(), Page("final"))
    assert named.id == "final_taxi"
    assert [q.id for q in named.questions] == ["speed_feedback", "remarks"]
    own = {**GAMES_FORM, "id": "final_own"}
    study.questionnaires = {"final": own}
    assert page_form(study, Someone(), Page("final")) == Form.model_validate(own)


# -- the instructions --------------------------------------------------------------------------


def catalog_paragraphs(lang: str, key: str, **kwargs: Any) -> list[str]:
    text = default_catalog().t(lang, key, **kwargs)
    return [p.strip() for p in text.split("\n\n") if p.strip()]


@pytest.mark.parametrize("lang", ["en", "de"])
@pytest.mark.parametrize("env", list(ENVS))
@pytest.mark.parametrize("interaction", ["feedback", "advice", "both"])
def test_instructions_of_every_env_and_kind_are_complete_in_the_envs_own_words(
    lang: str, env: str, interaction: str
) -> None:
    slow = condition(env, interaction, 1000, interaction_limit=12, runs=1, episodes_per_run=5)
    fast = condition(env, interaction, 500, interaction_limit=12, runs=3, episodes_per_run=5)
    view = View(lang, "s", "s")
    for index, shown in ((0, slow), (1, fast)):
        texts = instruction_texts(view, [slow, fast], index)
        words = " ".join([*texts["headings"], texts["env_title"], texts["part"], *texts["body"]])
        assert MISSING_MARKER.split("{")[0] not in words
        kinds = ["feedback", "advice"] if interaction == "both" else [interaction]
        assert texts["headings"] == [
            default_catalog().t(lang, f"instructions.heading.{k}") for k in kinds
        ]
        assert texts["part"] == default_catalog().t(lang, "instructions.part", i=index + 1, n=2)
        keys = ["task", *kinds, "familiarization", "reset", "finish"]
        expected = [p for k in keys for p in catalog_paragraphs(lang, f"instructions.{env}.{k}")]
        five = default_catalog().t(lang, "instructions.times", n=5)
        expected += catalog_paragraphs(lang, f"instructions.{env}.training", times=five)
        for paragraph in expected:
            assert paragraph in texts["body"], (env, lang, paragraph[:40])
        # The second, faster condition of the same kind starts by saying so.
        faster = default_catalog().t(lang, f"instructions.{env}.faster")
        assert (texts["body"][0] == faster) == (shown is fast)
        assert NOUNS[(env, lang)] in texts["body"][0]
        runs = "instructions.runs_one" if shown.runs == 1 else "instructions.runs"
        assert default_catalog().t(lang, runs, runs=shown.runs) in texts["body"]
        for kind in kinds:
            twelve = default_catalog().t(lang, "instructions.times", n=12)
            limit = default_catalog().t(lang, f"instructions.limit.{kind}", limit=12, times=twelve)
            assert limit in texts["body"] and "12" in limit
        veto = default_catalog().t(lang, "instructions.veto")
        assert (veto in texts["body"]) == (env == "taxi")
        others = [e for e in ENVS if e != env]
        for other in others:
            for paragraph in catalog_paragraphs(lang, f"instructions.{other}.task"):
                assert paragraph not in texts["body"]


@pytest.mark.parametrize("lang", ["en", "de"])
@pytest.mark.parametrize("env", list(ENVS))
def test_one_episode_and_one_interaction_read_once_not_1_times(lang: str, env: str) -> None:
    one = condition(env, "both", 1000, interaction_limit=1, runs=1, episodes_per_run=1)
    body = " ".join(instruction_texts(View(lang, "s", "s"), [one], 0)["body"])
    once = default_catalog().t(lang, "instructions.times_one")
    assert body.count(once) >= 3  # the run's length and both kinds' limits
    assert "1 times" not in body and "1 Mal" not in body and "1-mal" not in body


@pytest.mark.parametrize("lang", ["en", "de"])
def test_the_car_instructions_name_the_colour_the_box_under_the_car_is_lit_in(lang: str) -> None:
    # The lit segment's fill, as the server and the page draw it (envs/frames.py, frames.js).
    from pathlib import Path

    from envs.frames import LIT_COLOR

    script = (Path(__file__).resolve().parents[2] / "web" / "static" / "frames.js").read_text()
    red, green, blue = LIT_COLOR
    assert f"rgb({red}, {green}, {blue})" in script
    assert red > 200 and 150 < green < 230 and blue < 60  # a yellow, not a green
    text = default_catalog().t(lang, "instructions.mountain_car.feedback")
    yellow, green_word = {"en": ("yellow", "green"), "de": ("gelb", "grün")}[lang]
    assert yellow in text and green_word not in text


def test_env_titles_on_the_pages_are_plain_words_not_research_jargon() -> None:
    from envs import study_info

    titles = {env: study_info(env).title for env in ENVS}
    assert titles["taxi"] == {"en": "Taxi", "de": "Taxi"}
    for title in titles.values():
        assert "Gridworld" not in title["en"] and "Gitterwelt" not in title["de"]
    assert default_catalog().t("en", "app.study_title") == "A study on teaching a computer"
    assert "Reinforcement" not in default_catalog().t("de", "app.study_title")
