"""A participant goes through a whole study in real Chromium, in English and in German.

Two conditions in fixed order: Mountain Car with advice (a familiarization, then one run of two
episodes, trained with keys and buttons, reloaded mid-episode, reset, finished early) and the
taxi with feedback and the veto (keys, buttons, space). Afterwards the database must hold what
the participant did, and every page is saved as a screenshot under ``artifacts/screenshots/``.
"""

from __future__ import annotations

from typing import Any

import pytest
from sqlalchemy import select

from server.db.models import (
    Episode,
    Interaction,
    Participant,
    QuestionnaireResponse,
    Study,
    TrainingRun,
)
from server.i18n import t
from tests.server.conftest import add_study, fast_condition
from tests.web.browsing import TIMEOUT, Flow, fill_choices, form_title, new_tab

SLUG = "web-flow"


@pytest.fixture(scope="module")
def study(web_server: Any) -> str:
    """The study both participants take."""
    add_study(
        web_server.db,
        SLUG,
        fast_condition(
            name="Mountain Car advice",
            # 200 steps of 250 ms: episode 1 outlasts the keys, the reload and the reset on a
            # busy machine (at 100 ms it once ended by itself first, and the reset, pressed
            # between episodes, was refused), and the message between episodes stays up long
            # enough to be seen. No step is waited for: the run is reset and finished early.
            step_wait_ms=250,
            familiarization=True,
            countdown_s=3.0,
        ),
        fast_condition(
            name="Taxi feedback",
            env="taxi",
            algorithm="tamer",
            interaction="feedback",
            hyperparameters={},
            # Slow enough that a veto reaches the server before its step is done, on a
            # busy machine too, and that the keys are all pressed before the episode can end
            # (a taxi starts where its first step cannot end it, thesis 5.1: the earliest end
            # is 12 s in). The run is finished early, so the slow steps cost no time.
            step_wait_ms=6000,
            countdown_s=0.5,
            interaction_limit="env",
        ),
    )
    return SLUG


def train_mountain_car(flow: Flow) -> None:
    page, lang = flow.page, flow.lang
    page.locator("#phase").filter(has_text=t(lang, "familiarization.title")).wait_for(
        timeout=TIMEOUT
    )
    page.get_by_test_id("advise-right").wait_for(timeout=TIMEOUT)
    flow.episode_running()
    page.keyboard.press("ArrowRight")
    flow.shot("familiarization")
    page.get_by_test_id("finish").click()  # "End trying out"
    flow.hud("hud-episode", t(lang, "training.episode", i=1, n=2))
    flow.episode_running()
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowRight")
    page.get_by_test_id("advise-right").click()
    page.get_by_text(t(lang, "training.sent_advice", action=t_action(lang, "right"))).wait_for(
        timeout=TIMEOUT
    )
    flow.shot("training-advice")
    page.reload()  # in the middle of episode 1: the episode goes on
    flow.hud("hud-episode", t(lang, "training.episode", i=1, n=2))
    flow.episode_running()
    page.keyboard.press("ArrowRight")
    page.get_by_test_id("advise-none").click()
    page.get_by_test_id("reset").click()
    # The reset used up the run's first episode, and the page says so.
    said = t(lang, "training.reset_counted", i=1, n=2, left=1)
    page.get_by_text(said).wait_for(timeout=TIMEOUT)
    flow.shot("training-between-episodes")
    flow.hud("hud-episode", t(lang, "training.episode", i=2, n=2))
    flow.episode_running()
    page.keyboard.press("ArrowLeft")
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_test_id("finish").click()  # finish the run early


def training_page_state(page: Any) -> str:
    """What the training page shows (for a failure's message): HUD, banner, message, last
    reply, and whether its buttons are enabled."""
    parts = []
    for selector in ("#phase", "#hud-episode", "#hud-left", "#banner", "#message", "#sent"):
        node = page.locator(selector)
        if node.count():
            hidden = " (hidden)" if not node.first.is_visible() else ""
            parts.append(f"{selector}{hidden}: {node.first.inner_text()!r}")
    buttons = page.locator("button.interact")
    enabled = [buttons.nth(i).is_enabled() for i in range(buttons.count())]
    parts.append(f"interact buttons enabled: {enabled}")
    return "\n".join(parts)


def t_action(lang: str, name: str) -> str:
    from envs import study_info

    info = study_info("mountain_car")
    return info.actions[info.action_index(name)].label[lang]


def train_taxi(flow: Flow) -> None:
    page, lang = flow.page, flow.lang
    flow.hud("hud-episode", t(lang, "training.episode", i=1, n=2))
    flow.episode_running()
    page.get_by_test_id("good").wait_for(timeout=TIMEOUT)
    page.keyboard.press("ArrowUp")
    page.get_by_text(t(lang, "training.sent_good")).wait_for(timeout=TIMEOUT)
    page.keyboard.press("+")
    page.get_by_test_id("bad").click()
    page.get_by_text(t(lang, "training.sent_bad")).wait_for(timeout=TIMEOUT)
    page.keyboard.press("Space")
    page.get_by_text(t(lang, "training.sent_veto")).wait_for(timeout=TIMEOUT)
    flow.hud("hud-left", t(lang, "training.interactions_left", n=16))
    flow.shot("training-taxi")
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_test_id("finish").click()


def go_through(browser: Any, base_url: str, lang: str, pid: str) -> str:
    """The whole study in ``lang``; returns the participant's ID code."""
    page = new_tab(browser, lang)
    context = page.context
    flow = Flow(page, lang)
    page.goto(f"{base_url}/s/{SLUG}?pid={pid}")
    flow.heading(t(lang, "language.title"))
    flow.shot("language")
    page.get_by_test_id(f"language-{lang}").click()

    flow.heading(t(lang, "consent.title"))
    flow.submit()  # without consent: refused with a message
    page.get_by_role("alert").filter(has_text=t(lang, "consent.must_agree")).wait_for()
    flow.shot("consent")
    page.locator("input[name=consent]").check()
    flow.submit()

    flow.heading(t(lang, "code.title"))
    code = page.get_by_test_id("id-code").inner_text().strip()
    page.reload()  # the code page survives a reload
    assert page.get_by_test_id("id-code").inner_text().strip() == code
    flow.shot("code")
    flow.submit()

    flow.heading(form_title("demographics", lang))
    flow.submit()  # nothing filled in: every required question says so
    assert page.locator(".field-error").count() == 4
    page.get_by_text(t(lang, "form.errors.choose_one")).first.wait_for()
    flow.shot("demographics")
    fill_choices(
        page,
        {"gender": "female", "age": "21_29", "education": "bachelor", "rl_familiarity": "heard"},
    )
    page.locator("#in-education_other").fill("Meisterin" if lang == "de" else "Trade school")
    flow.submit()

    for part, train in ((1, train_mountain_car), (2, train_taxi)):
        flow.heading(t(lang, "instructions.title"))
        assert t(lang, "instructions.part", i=part, n=2) in page.inner_text("main")
        flow.shot(f"instructions-{part}")
        flow.submit()
        try:
            train(flow)
        except Exception as err:
            shown = training_page_state(page)
            raise AssertionError(f"training part {part}: {err}\n{shown}") from err
        flow.heading(form_title("impression", lang))
        flow.shot(f"impression-{part}")
        page.locator("#in-impression").fill(f"{lang} impression {part}")
        flow.submit()

    flow.heading(form_title("final_mountain_car", lang))
    flow.submit()
    assert page.locator(".field-error").count() == 2
    flow.shot("final")
    fill_choices(page, {"easier": "advice", "better_results": "equal"})
    page.locator("#in-remarks").fill("ß & <b>nothing</b>")
    flow.submit()

    flow.heading(t(lang, "done.title"))
    # No completion code in this study: the end reminds of the ID code instead.
    assert page.get_by_test_id("id-code").inner_text().strip() == code
    assert page.get_by_test_id("completion-code").count() == 0
    flow.shot("done")
    page.goto(f"{base_url}/s/{SLUG}")  # returning through the link lands on the end again
    flow.heading(t(lang, "done.title"))
    context.close()
    return code


def participant_data(db: Any, code: str) -> dict[str, Any]:
    """Everything the database holds about the participant with ``code``."""

    def load(session: Any) -> dict[str, Any]:
        participant = session.scalar(select(Participant).where(Participant.code == code))
        study = session.get(Study, participant.study_id)
        names = {c.id: c.name for c in study.conditions}
        responses = session.scalars(
            select(QuestionnaireResponse)
            .where(QuestionnaireResponse.participant_id == participant.id)
            .order_by(QuestionnaireResponse.page)
        ).all()
        runs = session.scalars(
            select(TrainingRun)
            .where(TrainingRun.participant_id == participant.id)
            .order_by(TrainingRun.id)
        ).all()
        run_ids = [r.id for r in runs]
        episodes = session.scalars(
            select(Episode).where(Episode.run_id.in_(run_ids)).order_by(Episode.id)
        ).all()
        interactions = session.scalars(
            select(Interaction).where(Interaction.run_id.in_(run_ids)).order_by(Interaction.id)
        ).all()
        return {
            "participant": {
                "language": participant.language,
                "external_id": participant.external_id,
                "finished": participant.finished_at is not None,
            },
            "responses": [(r.name, names.get(r.condition_id), r.answers) for r in responses],
            "runs": [(names[r.condition_id], r.kind, r.status) for r in runs],
            "episodes": [
                {
                    "run": names[runs[run_ids.index(e.run_id)].condition_id],
                    "kind": runs[run_ids.index(e.run_id)].kind,
                    "number": e.number,
                    "outcome": e.outcome,
                    "reset": e.reset,
                    "finished_early": e.finished_early,
                    "pauses": e.pauses,
                    "shown": e.frames_shown,
                }
                for e in episodes
            ],
            "interactions": [
                {
                    "run": names[runs[run_ids.index(i.run_id)].condition_id],
                    "kind": i.kind,
                    "value": i.value,
                    "action": i.action,
                    "accepted": i.accepted,
                    "t_browser": i.t_browser,
                    "t_received": i.t_received,
                    "frame": i.frame_seq,
                }
                for i in interactions
            ],
        }

    return db.call(load)


@pytest.mark.parametrize("lang", ["en", "de"])
def test_a_participant_goes_through_the_whole_study(
    web_server: Any, browser: Any, study: str, lang: str
) -> None:
    code = go_through(browser, web_server.url, lang, pid=f"PLATFORM-{lang}")
    data = participant_data(web_server.db, code)

    assert data["participant"] == {
        "language": lang,
        "external_id": f"PLATFORM-{lang}",
        "finished": True,
    }
    other = "Meisterin" if lang == "de" else "Trade school"
    assert data["responses"] == [
        ("consent", None, {"consent": True}),
        (
            "demographics",
            None,
            {
                "gender": "female",
                "age": "21_29",
                "education": "bachelor",
                "education_other": other,
                "rl_familiarity": "heard",
            },
        ),
        ("impression", "Mountain Car advice", {"impression": f"{lang} impression 1"}),
        ("impression", "Taxi feedback", {"impression": f"{lang} impression 2"}),
        (
            "final",
            None,
            {"easier": "advice", "better_results": "equal", "remarks": "ß & <b>nothing</b>"},
        ),
    ]

    runs = data["runs"]
    assert ("Mountain Car advice", "training", "finished_early") in runs
    assert ("Taxi feedback", "training", "finished_early") in runs
    assert runs[0][:2] == ("Mountain Car advice", "familiarization")

    car = [e for e in data["episodes"] if e["run"] == "Mountain Car advice"]
    trained = [e for e in car if e["kind"] == "training"]
    # Episode 1 was reloaded in the middle (a pause, no interruption) and then reset;
    # episode 2 was cut by finishing the run early.
    assert trained[0]["number"] == 1 and trained[0]["reset"] and trained[0]["pauses"] >= 1
    assert trained[0]["outcome"] == "reset"
    assert trained[-1]["number"] == 2 and trained[-1]["finished_early"]
    assert all(e["shown"] > 0 for e in car)

    moves = [i for i in data["interactions"] if i["run"] == "Mountain Car advice"]
    # familiarization →; episode 1: ←, →, button →, after the reload →, button •; episode 2: ←
    assert [i["action"] for i in moves if i["accepted"]] == [2, 0, 2, 2, 2, 1, 0]
    assert {i["kind"] for i in moves} == {"advice"}

    taxi = [i for i in data["interactions"] if i["run"] == "Taxi feedback"]
    assert [(i["kind"], i["value"]) for i in taxi] == [
        ("feedback", 1),
        ("feedback", 1),
        ("feedback", -1),
        ("veto", None),
    ]
    assert all(i["accepted"] for i in taxi)
    for i in data["interactions"]:
        # The browser stamped each press on its own clock (seconds since the epoch), which
        # on this machine agrees with the server's receipt within the loopback's delay.
        assert i["frame"] is not None
        assert abs(i["t_browser"] - i["t_received"]) < 5.0
