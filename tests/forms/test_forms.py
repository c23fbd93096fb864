"""The thesis's forms as templates, the form schema, and the check of a participant's answers."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from server.forms import Form, load_template, localize, parse_form, templates, validate_answers
from server.forms.schema import TEMPLATES_DIR

TEMPLATES = ["demographics", "final_lunar_lander", "final_mountain_car", "final_taxi", "impression"]

COMPLETE = {
    "demographics": {
        "gender": "female",
        "age": "21_29",
        "education": "bachelor",
        "education_other": "",
        "rl_familiarity": "heard",
    },
    "impression": {"impression": "  Eine Richtung wurde nicht mehr angezeigt  "},
    "final_mountain_car": {"easier": "advice", "better_results": "advice", "remarks": None},
    "final_lunar_lander": {"easier": "equal", "better_results": "feedback", "remarks": "ok"},
    "final_taxi": {
        "easier": "advice",
        "better_results": "equal",
        "speed_feedback": "slow",
        "speed_advice": "fast",
    },
}
"""A complete, correct answer set per template, as a page submits it."""

CLEAN = {
    "demographics": {**COMPLETE["demographics"], "education_other": None},
    "impression": {"impression": "Eine Richtung wurde nicht mehr angezeigt"},
    "final_mountain_car": COMPLETE["final_mountain_car"],
    "final_lunar_lander": COMPLETE["final_lunar_lander"],
    "final_taxi": {**COMPLETE["final_taxi"], "remarks": None},
}
"""What the check stores: every question, stripped text, None for a skipped optional one."""

CUSTOM = """
id = "custom"
languages = ["en", "de"]
title = { en = "Custom", de = "Eigen" }

[[questions]]
id = "years"
kind = "number"
label = { en = "Years of driving experience", de = "Jahre Fahrpraxis" }
min = 0
max = 80
integer = true

[[questions]]
id = "hours"
kind = "number"
label = { en = "Hours of games per week", de = "Stunden Spiele pro Woche" }
required = false
min = 0.5

[[questions]]
id = "workload"
kind = "likert"
label = { en = "How demanding was it?", de = "Wie anstrengend war es?" }
points = 5
low = { en = "not at all", de = "gar nicht" }
high = { en = "very", de = "sehr" }

[[questions]]
id = "devices"
kind = "multi"
label = { en = "Which input devices do you use?", de = "Welche Eingabegeräte nutzen Sie?" }
options = [
    { value = "mouse", label = { en = "Mouse", de = "Maus" } },
    { value = "touchpad", label = { en = "Touchpad", de = "Touchpad" } },
    { value = "gamepad", label = { en = "Gamepad", de = "Gamepad" } },
]
"""


@pytest.fixture(scope="module")
def custom() -> Form:
    return parse_form(CUSTOM)


def test_templates_are_the_thesis_forms() -> None:
    assert templates() == TEMPLATES


@pytest.mark.parametrize("name", TEMPLATES)
def test_every_template_loads_in_english_and_german(name) -> None:
    form = load_template(name)
    assert form.id == name
    assert form.languages == ["en", "de"]
    for question in form.questions:
        assert question.label["en"] != question.label["de"], question.id


@pytest.mark.parametrize("name", TEMPLATES)
@pytest.mark.parametrize("lang", ["en", "de"])
def test_a_complete_correct_answer_set_is_accepted(name, lang) -> None:
    clean, errors = validate_answers(load_template(name), COMPLETE[name], lang)
    assert errors == {}
    assert clean == CLEAN[name]


def test_demographics_offer_the_thesis_answers() -> None:
    form = load_template("demographics")
    labels = {q.id: [o.label["en"] for o in q.options] for q in form.questions}
    assert labels["gender"] == ["male", "female", "diverse"]
    assert labels["age"] == ["≤17", "18-20", "21-29", "30-39", "40-49", "50-59", "≥60"]
    assert labels["education"] == [
        "No Degree",
        "Lower Secondary School Leaving Certificate",
        "Intermediate Secondary School Leaving Certificate",
        "University Entrance Qualification",
        "Completed Vocational Training",
        "Bachelor",
        "Master",
        "PhD",
    ]
    assert labels["rl_familiarity"] == [
        "No, never heard of it",
        "Heard of it, but I don't know what it is",
        "I know what Reinforcement Learning is",
    ]
    german = [o.label["de"] for o in form.question("education").options]
    assert german[3] == "Abitur" and german[6] == "Master oder Diplom"


def test_only_the_taxi_asks_about_speed() -> None:
    for name in ("final_mountain_car", "final_lunar_lander"):
        assert [q.id for q in load_template(name).questions] == [
            "easier",
            "better_results",
            "remarks",
        ]
    taxi = load_template("final_taxi")
    assert [o.value for o in taxi.question("speed_advice").options] == ["fast", "slow", "equal"]
    assert "des Taxis" in taxi.question("easier").label["de"]


def test_a_missing_required_answer_names_the_question_in_the_participants_language() -> None:
    answers = {**COMPLETE["demographics"]}
    del answers["gender"]
    answers["age"] = "   "
    clean, errors = validate_answers(load_template("demographics"), answers, "de")
    assert errors == {
        "gender": "Bitte wählen Sie eine der Antworten aus.",
        "age": "Bitte wählen Sie eine der Antworten aus.",
    }
    assert "gender" not in clean and clean["education"] == "bachelor"


def test_an_option_that_is_not_offered_is_refused() -> None:
    answers = {**COMPLETE["final_taxi"], "speed_feedback": "medium", "easier": 1}
    _, errors = validate_answers(load_template("final_taxi"), answers, "en")
    assert errors == {
        "speed_feedback": "Please choose one of the offered answers.",
        "easier": "Please choose one of the offered answers.",
    }


def test_a_too_long_text_is_refused_with_the_limit_and_its_length() -> None:
    _, errors = validate_answers(load_template("impression"), {"impression": "x" * 5001}, "en")
    assert errors == {
        "impression": "Please shorten your answer to at most 5000 characters (it has 5001)."
    }
    clean, errors = validate_answers(load_template("impression"), {"impression": "x" * 5000}, "en")
    assert errors == {} and len(clean["impression"]) == 5000


def test_a_text_answer_must_be_text() -> None:
    _, errors = validate_answers(load_template("impression"), {"impression": 42}, "de")
    assert errors == {"impression": "Bitte geben Sie einen Text ein."}


def test_an_unknown_question_id_is_refused() -> None:
    answers = {**COMPLETE["final_mountain_car"], "shoe_size": "43"}
    clean, errors = validate_answers(load_template("final_mountain_car"), answers, "en")
    assert errors == {"shoe_size": "This question is not part of the form."}
    assert "shoe_size" not in clean


@pytest.mark.parametrize(
    ("years", "message"),
    [
        (-1, "Please enter a number of at least 0."),
        (81, "Please enter a number of at most 80."),
        (2.5, "Please enter a whole number."),
        ("many", "Please enter a number."),
        (True, "Please enter a number."),
        (float("nan"), "Please enter a number."),
    ],
)
def test_a_number_out_of_range_or_no_number_is_refused(custom: Form, years, message) -> None:
    answers = {"years": years, "workload": 3, "devices": ["mouse"]}
    _, errors = validate_answers(custom, answers, "en")
    assert errors == {"years": message}


def test_number_bounds_are_shown_as_participants_read_them(custom: Form) -> None:
    answers = {"years": 3, "hours": 0.25, "workload": 3, "devices": ["mouse"]}
    _, errors = validate_answers(custom, answers, "de")
    assert errors == {"hours": "Bitte geben Sie eine Zahl von mindestens 0.5 ein."}


def test_numbers_typed_as_text_are_accepted_with_a_decimal_comma(custom: Form) -> None:
    answers = {"years": "12", "hours": "1,5", "workload": "4", "devices": "gamepad"}
    clean, errors = validate_answers(custom, answers, "de")
    assert errors == {}
    assert clean == {"years": 12, "hours": 1.5, "workload": 4, "devices": ["gamepad"]}
    assert isinstance(clean["years"], int)


@pytest.mark.parametrize("point", [0, 6, 2.5, True, "high"])
def test_a_likert_answer_must_be_a_point_of_the_scale(custom: Form, point) -> None:
    _, errors = validate_answers(custom, {"years": 1, "workload": point, "devices": []}, "en")
    assert errors["workload"] == "Please choose one of the offered answers."
    assert errors["devices"] == "Please choose at least one answer."


def test_multiple_choice_keeps_the_forms_order_and_refuses_other_options(custom: Form) -> None:
    answers = {"years": 1, "workload": 5, "devices": ["gamepad", "mouse", "gamepad"]}
    clean, errors = validate_answers(custom, answers, "en")
    assert errors == {} and clean["devices"] == ["mouse", "gamepad"]
    _, errors = validate_answers(custom, {**answers, "devices": ["mouse", "joystick"]}, "en")
    assert errors == {"devices": "Please choose one of the offered answers."}


def test_localize_gives_a_page_one_language_and_falls_back_to_the_first() -> None:
    shown = localize(load_template("final_taxi"), "de")
    assert shown["title"] == "Abschließende Fragen"
    assert shown["questions"][2]["options"][1] == {"value": "slow", "label": "Das langsame Taxi"}
    assert shown["questions"][4] == {
        "id": "remarks",
        "kind": "text",
        "label": "Sonstige Anmerkungen",
        "required": False,
        "max_length": 5000,
        "multiline": True,
    }
    assert localize(load_template("impression"), "fr")["language"] == "en"


def test_an_unknown_template_is_refused_naming_the_known_ones() -> None:
    with pytest.raises(ValueError, match="known: demographics, final_lunar_lander"):
        load_template("../schema")


# -- a researcher's mistakes are named -------------------------------------------------------


def invalid(text: str) -> str:
    with pytest.raises(ValidationError) as err:
        parse_form(text)
    return str(err.value)


def test_a_typo_in_a_question_field_names_the_field() -> None:
    text = CUSTOM.replace("required = false", "requierd = false")
    assert "questions.1.requierd" in invalid(text)
    assert "Extra inputs are not permitted" in invalid(text)


def test_a_typo_in_a_form_field_names_the_field() -> None:
    assert "titel" in invalid(CUSTOM.replace("title = {", "titel = {"))


def test_a_label_lacking_a_declared_language_is_refused() -> None:
    text = CUSTOM.replace('{ en = "Gamepad", de = "Gamepad" }', '{ en = "Gamepad" }')
    assert "questions[3] (devices).options[2].label: no text in de" in invalid(text)


def test_a_text_in_an_undeclared_language_is_refused() -> None:
    text = CUSTOM.replace(
        'high = { en = "very", de = "sehr" }', 'high = { en = "very", dee = "x" }'
    )
    message = invalid(text)
    assert "questions[2] (workload).high: no text in de" in message


def test_option_values_must_be_unique() -> None:
    text = CUSTOM.replace('value = "touchpad"', 'value = "mouse"')
    assert "question 'devices': options: values offered twice: ['mouse']" in invalid(text)


def test_question_ids_must_be_unique() -> None:
    text = CUSTOM.replace('id = "hours"', 'id = "years"')
    assert "questions: ids used twice: ['years']" in invalid(text)


def test_fields_of_another_kind_are_refused() -> None:
    text = CUSTOM.replace("integer = true", "integer = true\npoints = 5")
    assert "question 'years': points does not apply to a number question" in invalid(text)


def test_a_likert_question_needs_its_points_and_ends() -> None:
    assert "question 'workload': points: a likert question needs it" in invalid(
        CUSTOM.replace("points = 5\n", "")
    )


def test_number_bounds_must_be_in_order() -> None:
    assert "min 90 is larger than max 80" in invalid(CUSTOM.replace("min = 0\n", "min = 90\n"))


def test_an_id_must_be_a_slug() -> None:
    assert "questions.0.id" in invalid(CUSTOM.replace('id = "years"', 'id = "Years of"'))


def test_a_template_with_a_typo_fails_naming_the_field() -> None:
    text = (TEMPLATES_DIR / "final_taxi.toml").read_text(encoding="utf-8")
    message = invalid(text.replace('kind = "choice"', 'knid = "choice"', 1))
    assert "questions.0.knid" in message and "questions.0.kind" in message
