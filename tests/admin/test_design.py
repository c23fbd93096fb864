"""Designing studies: the thesis's templates, TOML in and out, clone, edit, open and close."""

from __future__ import annotations

import html
import re

import pytest

from server.admin.design import SpecError, spec_from_toml, spec_to_toml, templates
from server.studies.service import get_study
from tests.admin.seed import seed_study

THESIS_STUDIES = {
    "mountain-car-1": ["Advice", "TAMER"],
    "mountain-car-2": ["Advice", "TAMER"],
    "lunar-lander-expert": ["TAMER", "Advice", "TAMER AB", "TAMER CS", "Advice AB", "Advice CS"],
    "lunar-lander-non-experts": ["TAMER AB", "Advice AB"],
    "taxi-slow-fast": [
        "TAMER slow",
        "Supervised Advice slow",
        "TAMER fast",
        "Supervised Advice fast",
    ],
}


@pytest.mark.parametrize("slug", sorted(THESIS_STUDIES))
def test_thesis_templates_validate_and_round_trip(slug):
    spec = spec_from_toml(templates()[slug])
    assert [c.name for c in spec.conditions] == THESIS_STUDIES[slug]
    assert spec_from_toml(spec_to_toml(spec)) == spec


@pytest.mark.parametrize("slug", sorted(THESIS_STUDIES))
def test_thesis_templates_have_a_neutral_title_and_description_in_each_language(slug):
    spec = spec_from_toml(templates()[slug])
    assert isinstance(spec.title, dict) and isinstance(spec.description, dict)
    for texts in (spec.title, spec.description):
        assert sorted(texts) == sorted(spec.languages) == ["de", "en"]
        for text in texts.values():
            # Never the researcher's name of the study, nor a condition a participant would
            # then know of (the algorithms, advice against feedback, the speeds).
            assert spec.name not in text
            words = {w.strip(".,").lower() for w in text.split()}
            for name in [c.name for c in spec.conditions] + [c.algorithm for c in spec.conditions]:
                assert not set(name.lower().split()) <= words, (name, text)
            assert not {"tamer", "advice", "feedback", "slow", "fast", "expert"} & words, text
    assert spec.title["en"] != spec.title["de"]


def test_template_settings_follow_the_thesis():
    taxi = spec_from_toml(templates()["taxi-slow-fast"])
    assert [c.step_wait_ms for c in taxi.conditions] == [1200, 1200, 800, 800]
    assert {c.interaction_limit for c in taxi.conditions} == {20}
    car2 = spec_from_toml(templates()["mountain-car-2"])
    assert all(c.stoppable and c.resettable and c.countdown_s == 5.0 for c in car2.conditions)
    assert all(c.interaction_limit is None for c in car2.conditions)
    car1 = spec_from_toml(templates()["mountain-car-1"])
    assert (car1.conditions[0].runs, car1.conditions[0].episodes_per_run) == (3, 7)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('env = "taxi"', 'env = "taxl"'), "conditions[0].env: no environment 'taxl'"),
        (("runs = 1", "runs = 0"), "conditions[0].runs: Input should be greater than or equal"),
        (('interaction = "feedback"', 'interaction = "advice"'), "conditions[0].interaction: "),
        (("countdown_s = 3.0", "countdown = 3.0"), "conditions[0].countdown: Extra inputs"),
        (('slug = "taxi-slow-fast"', 'slug = "Taxi"'), "slug: String should match pattern"),
        (("step_wait_ms = 1200", "step_wait_ms = [1"), "toml: "),
    ],
)
def test_validation_messages_name_the_field(change, message):
    with pytest.raises(SpecError) as raised:
        spec_from_toml(templates()["taxi-slow-fast"].replace(*change, 1))
    assert any(m.startswith(message) for m in raised.value.messages), raised.value.messages


def test_create_from_template_then_clone_close_and_download(app, admin_client):
    page = admin_client.get("/admin/studies/new?template=taxi-slow-fast")
    assert "Supervised Advice fast" in page.text
    toml = templates()["taxi-slow-fast"]
    created = admin_client.post(
        "/admin/studies",
        data={"toml": toml, "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert (
        created.status_code == 303
        and created.headers["location"] == "/admin/studies/taxi-slow-fast"
    )
    study = app.state.db.call(get_study, "taxi-slow-fast")
    assert [c.step_wait_ms for c in study.conditions] == [1200, 1200, 800, 800]
    assert study.condition_order == "fixed" and not study.is_open

    again = admin_client.post(
        "/admin/studies", data={"toml": toml, "csrf_token": admin_client.csrf}
    )
    assert again.status_code == 422 and "slug: a study called" in again.text

    bad = admin_client.post(
        "/admin/studies",
        data={"toml": toml.replace("runs = 1", "runs = -1", 1), "csrf_token": admin_client.csrf},
    )
    assert bad.status_code == 422 and "conditions[0].runs:" in bad.text

    cloned = admin_client.post(
        "/admin/studies/taxi-slow-fast/clone",
        data={"new_slug": "taxi-2", "new_name": "Taxi again", "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert cloned.status_code == 303
    copy = app.state.db.call(get_study, "taxi-2")
    assert copy.name == "Taxi again" and len(copy.conditions) == 4

    opened = admin_client.post(
        "/admin/studies/taxi-2/open",
        data={"is_open": "true", "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert opened.status_code == 303 and app.state.db.call(get_study, "taxi-2").is_open

    file = admin_client.get("/admin/studies/taxi-2/study.toml")
    assert spec_from_toml(file.text).slug == "taxi-2"


def test_edit_only_until_someone_joins(app, admin_client):
    toml = templates()["mountain-car-1"]
    admin_client.post("/admin/studies", data={"toml": toml, "csrf_token": admin_client.csrf})
    edited = admin_client.post(
        "/admin/studies/mountain-car-1/edit",
        data={"toml": toml.replace("runs = 3", "runs = 2"), "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert edited.status_code == 303
    assert [c.runs for c in app.state.db.call(get_study, "mountain-car-1").conditions] == [2, 2]
    seed_study(app.state.db, "joined")
    page = admin_client.get("/admin/studies/joined")
    assert "Participants have joined" in page.text
    refused = admin_client.post(
        "/admin/studies/joined/edit",
        data={
            "toml": spec_to_toml(spec_from_toml(toml)).replace("mountain-car-1", "joined"),
            "csrf_token": admin_client.csrf,
        },
    )
    assert refused.status_code == 422 and "clone it to change them" in refused.text


OPTIONS = """
participant_cap = 30
completion_code = "C0MPLETE-42"
redirect_url = "https://recruit.example/done?code={code}&pid={pid}"
evaluation = { episodes = 25, model = "fused" }
consent = { en = "We record your clicks.\\n\\nStop at any time.", de = "Wir speichern Klicks." }
questionnaires = { final = "final_taxi" }
"""


def test_study_options_are_stored_and_round_trip(app):
    text = templates()["mountain-car-2"].replace(
        'condition_order = "random"', 'condition_order = "random"' + OPTIONS
    )
    spec = spec_from_toml(text)
    assert spec.participant_cap == 30 and spec.evaluation.model == "fused"
    assert spec_from_toml(spec_to_toml(spec)) == spec
    from server.admin.design import spec_of_study
    from server.studies.service import create_study

    db = app.state.db
    db.call(create_study, spec.model_copy(update={"slug": "with-options"}))
    stored = db.call(lambda s: spec_of_study(get_study(s, "with-options")))
    options = ("participant_cap", "consent", "questionnaires", "completion_code", "redirect_url")
    assert [getattr(stored, k) for k in options] == [getattr(spec, k) for k in options]
    assert stored.evaluation == spec.evaluation
    assert stored.consent["en"].startswith("We record your clicks.")
    assert stored.questionnaires == {"final": "final_taxi"}


def without_texts(text: str) -> str:
    """A study file without its participant-facing title and description (to set others)."""
    lines = text.splitlines()
    return "\n".join(s for s in lines if not s.startswith(("title = ", "description = "))) + "\n"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("participant_cap = 0", "participant_cap: Input should be greater than or equal to 1"),
        ('redirect_url = "ftp://x"', "redirect_url: String should match pattern"),
        ('consent = { en = "Only English." }', "consent: no text in de"),
        ('title = { en = "Only English." }', "title: no text in de"),
        ('title = { en = "A car", de = "" }', "title.de: String should have at least 1"),
        ('questionnaires = { final = "final_chess" }', "questionnaires.final: no form template"),
        ('questionnaires = { exit = "impression" }', "questionnaires.exit"),
        ('evaluation = { model = "policy" }', "evaluation.model: Input should be 'q' or 'fused'"),
    ],
)
def test_study_option_typos_name_the_field(change, message):
    text = without_texts(templates()["mountain-car-2"]).replace(
        'condition_order = "random"', f'condition_order = "random"\n{change}'
    )
    with pytest.raises(SpecError) as err:
        spec_from_toml(text)
    assert any(m.startswith(message) for m in err.value.messages), err.value.messages


TITLES = """
title = { en = "Teaching a car to climb a hill", de = "Einem Auto das Bergauffahren beibringen" }
description = { en = "Help a small car reach a flag.", de = "Helfen Sie einem Auto zur Fahne." }
"""


def test_titles_and_descriptions_per_language_round_trip_through_the_dashboard(app, admin_client):
    text = without_texts(templates()["mountain-car-2"])
    text = text.replace('condition_order = "random"', 'condition_order = "random"' + TITLES, 1)
    created = admin_client.post(
        "/admin/studies", data={"toml": text, "csrf_token": admin_client.csrf}
    )
    assert created.status_code == 200, created.text
    study = app.state.db.call(get_study, "mountain-car-2")
    assert study.title == {
        "en": "Teaching a car to climb a hill",
        "de": "Einem Auto das Bergauffahren beibringen",
    }
    assert study.description_texts["de"] == "Helfen Sie einem Auto zur Fahne."
    assert study.name == "Mountain Car (2): advice or feedback"
    downloaded = spec_from_toml(admin_client.get("/admin/studies/mountain-car-2/study.toml").text)
    assert downloaded.title == study.title and downloaded.description == study.description_texts
    assert (
        "Einem Auto das Bergauffahren beibringen"
        in admin_client.get("/admin/studies/mountain-car-2").text
    )
    # Saved back as the dashboard shows it, the titles stay; a plain note stays a note.
    noted = spec_to_toml(downloaded).replace(
        'description = { en = "Help a small car reach a flag.", '
        'de = "Helfen Sie einem Auto zur Fahne." }',
        'description = "Our own note"',
    )
    saved = admin_client.post(
        "/admin/studies/mountain-car-2/edit",
        data={"toml": noted, "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert saved.status_code == 303
    study = app.state.db.call(get_study, "mountain-car-2")
    assert study.title["de"] == "Einem Auto das Bergauffahren beibringen"
    assert (study.description, study.description_texts) == ("Our own note", None)
    with pytest.raises(SpecError) as err:
        spec_from_toml(noted.replace('"Our own note"', '{ de = "Nur Deutsch." }'))
    assert err.value.messages == ["description: no text in en"]


COMMENTED = """# Our pilot of 18 January: one condition, two short runs.
slug = "commented"
name = "Commented study"   # the researcher's name
languages = ["en", "de"]
condition_order = "fixed"
is_open = false

[[conditions]]
# The advice condition of Mountain Car (2), shortened for the pilot.
name = "Advice"
env = "mountain_car"
algorithm = "advice"
interaction = "advice"
runs = 2          # two tries
episodes_per_run = 2
"""


def test_the_new_study_page_labels_its_fields_and_keeps_the_template_after_a_refusal(
    admin_client,
):
    page = admin_client.get("/admin/studies/new?template=taxi-slow-fast").text
    assert '<label for="template">Start from one of the thesis\'s user studies</label>' in page
    assert '<select id="template" name="template">' in page
    assert '<label for="toml">Study file (TOML)</label>' in page and 'id="toml"' in page
    bad = templates()["taxi-slow-fast"].replace("runs = 1", "runs = -1", 1)
    refused = admin_client.post(
        "/admin/studies",
        data={"toml": bad, "template": "taxi-slow-fast", "csrf_token": admin_client.csrf},
    )
    assert refused.status_code == 422 and "conditions[0].runs:" in refused.text
    assert '<option value="taxi-slow-fast" selected>' in refused.text
    assert refused.text.count(" selected>") == 1


def test_a_saved_study_file_keeps_its_comments_as_written(app, admin_client):
    created = admin_client.post(
        "/admin/studies",
        data={"toml": COMMENTED.replace("\n", "\r\n"), "csrf_token": admin_client.csrf},
    )
    assert created.status_code == 200
    assert html.unescape(textarea(created.text)) == COMMENTED
    assert '<label for="toml">Study file (TOML)</label>' in created.text
    assert admin_client.get("/admin/studies/commented/study.toml").text == COMMENTED

    edited = COMMENTED.replace("runs = 2          # two tries", "runs = 3          # three tries")
    saved = admin_client.post(
        "/admin/studies/commented/edit", data={"toml": edited, "csrf_token": admin_client.csrf}
    )
    assert saved.status_code == 200
    assert "Saved. The study file is kept exactly as you wrote it, comments included." in saved.text
    assert html.unescape(textarea(saved.text)) == edited
    assert [c.runs for c in app.state.db.call(get_study, "commented").conditions] == [3]

    # Opening the study changes its is_open line, and nothing else of the file.
    admin_client.post(
        "/admin/studies/commented/open", data={"is_open": "true", "csrf_token": admin_client.csrf}
    )
    assert admin_client.get("/admin/studies/commented/study.toml").text == edited.replace(
        "is_open = false", "is_open = true"
    )
    # A clone has no file of its own: it is shown as generated from the study.
    admin_client.post(
        "/admin/studies/commented/clone",
        data={"new_slug": "copied", "csrf_token": admin_client.csrf},
    )
    copy = admin_client.get("/admin/studies/copied/study.toml").text
    assert "#" not in copy and spec_from_toml(copy).conditions[0].runs == 3


def textarea(page: str) -> str:
    """The study file in the page's text area."""
    return re.search(r'<textarea id="toml"[^>]*>(.*?)</textarea>', page, re.S).group(1)


def test_a_conditions_playout_survives_the_study_file_the_dashboard_makes(app):
    from server.admin.design import spec_of_study
    from server.studies.service import create_study

    spec = spec_from_toml(templates()["mountain-car-2"])
    paced = [
        c.model_copy(update={"playout": "off" if i else "adaptive", "playout_max_ms": 30 + i})
        for i, c in enumerate(spec.conditions)
    ]
    app.state.db.call(create_study, spec.model_copy(update={"slug": "paced", "conditions": paced}))
    stored = app.state.db.call(lambda s: spec_of_study(get_study(s, "paced")))
    again = spec_from_toml(spec_to_toml(stored))
    assert [(c.playout, c.playout_max_ms) for c in again.conditions] == [
        (c.playout, c.playout_max_ms) for c in paced
    ]
