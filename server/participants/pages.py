"""The participant's pages as HTML: the study link, the language choice, every page of the flow.

The server renders the page at the participant's progress (``Participant.progress``), so a
reload or a return through the same link always lands on the same page. The browser holds the
participant's token in a cookie scoped to the study link; forms post back to the server, which
checks the answers against the page's questionnaire and moves the participant on once: a second
submission of the same page only finds the participant already further and is sent there.

A study may bring its own consent text, its own forms (``Study.questionnaires``), a cap on its
participants, a completion code and a redirect for the end; without them the pages show the
thesis's texts and forms.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from jinja2 import Environment, FileSystemLoader, select_autoescape
from sqlalchemy.orm import Session

from envs import ENVS, study_info
from server.db.models import Condition, Participant, Study
from server.deps import DbDep
from server.forms.schema import (
    Form,
    load_template,
    localize,
    screening_checks,
    templates,
    validate_answers,
)
from server.i18n import default_catalog, negotiate
from server.participants.check_routes import check_page
from server.participants.flow import Page
from server.participants.join_limit import JoinLimitDep, client_address
from server.participants.recruiting import (
    external_id,
    fill_placeholders,
    link_parameters,
    link_query,
    screen_out,
    screen_out_page,
    screens_out,
)
from server.participants.service import (
    PageError,
    code_due,
    confirm_code,
    create_participant,
    current_page,
    give_consent,
    is_full,
    participant_by_token,
    participant_pages,
    submit_page,
)
from server.studies.service import condition_env, condition_kinds, get_study
from server.studies.spec import interaction_kinds

TEMPLATES = Path(__file__).resolve().parents[2] / "web" / "templates"
REDIRECT_DELAY_S = 5
"""Seconds the thank-you page stays before it sends the participant to the study's redirect."""
UNAVAILABLE_STATUS = {
    "unknown_study": 404,
    "study_closed": 409,
    "study_full": 409,
    "too_many_joins": 429,
}

router = APIRouter(include_in_schema=False)
_jinja = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(default=True))


def token_cookie(slug: str) -> str:
    """The cookie holding a participant's token for study ``slug``."""
    return f"coachable-{slug}"


def paragraphs(message: str) -> list[str]:
    """A catalog message split at its blank lines."""
    return [p.strip() for p in message.split("\n\n") if p.strip()]


def study_title(study: Study | None, lang: str) -> str:
    """The study's title as participants see it in ``lang`` (the study file's ``title``), or
    "" for the catalog's neutral one; never the researcher's name, which may name conditions."""
    return (study.title or {}).get(lang, "") if study is not None else ""


@dataclass
class View:
    """What every template needs: the language, the message function, the study's title."""

    lang: str
    slug: str
    study_title: str
    """The study's own title in ``lang``; "": the neutral ``app.study_title``."""

    def t(self, key: str, **kwargs: Any) -> str:
        """The message ``key`` in the page's language."""
        return default_catalog().t(self.lang, key, **kwargs)

    @property
    def heading(self) -> str:
        """The title every page's header and tab show."""
        return self.study_title or self.t("app.study_title")

    def render(self, template: str, status: int = 200, **context: Any) -> HTMLResponse:
        """The template filled in with the view and ``context``."""
        html = _jinja.get_template(template).render(
            view=self, t=self.t, paragraphs=paragraphs, **context
        )
        return HTMLResponse(html, status_code=status, headers={"Cache-Control": "no-store"})


# -- what each page shows --------------------------------------------------------------------


def study_questionnaire(study: Study, name: str) -> Form | str | None:
    """The study's own form for questionnaire ``name``: a whole form, a template's name or None."""
    own = (study.questionnaires or {}).get(name)
    return Form.model_validate(own) if isinstance(own, dict) else own


def demographics_form(study: Study) -> Form:
    """The demographics form: the study's own, a shipped ``demographics_<slug>``, the thesis's."""
    own = study_questionnaire(study, "demographics")
    if isinstance(own, Form):
        return own
    if own is None:
        slugged = f"demographics_{study.slug.replace('-', '_')}"
        own = slugged if slugged in templates() else "demographics"
    return load_template(own)


def impression_form(study: Study) -> Form:
    """The question after each condition: the study's own, else the thesis's."""
    own = study_questionnaire(study, "impression")
    return own if isinstance(own, Form) else load_template(own or "impression")


def final_form(conditions: list[Condition], template: str | None = None) -> Form:
    """The final questions for these conditions, without the ones the study gives no basis for.

    ``template`` (a study's choice) or else the env's own form where there is one (its texts
    name the car, the lander or the taxi); the comparison of kinds only when both feedback and
    advice were given; a speed question per kind only when that kind was given at more than
    one pace.
    """
    if template is None:
        envs = {c.env for c in conditions}
        name = f"final_{next(iter(envs))}" if len(envs) == 1 else "final_mountain_car"
        template = name if name in templates() else "final_mountain_car"
    form = load_template(template)
    given = [set(interaction_kinds(c.interaction)) for c in conditions]
    both = {"feedback", "advice"} <= set().union(*given)

    def paces(kind: str) -> int:
        return len({c.step_wait_ms for c, ks in zip(conditions, given, strict=True) if kind in ks})

    keep = []
    for question in form.questions:
        if question.id in ("easier", "better_results") and not both:
            continue
        if question.id.startswith("speed_") and paces(question.id.removeprefix("speed_")) < 2:
            continue
        keep.append(question)
    return form.model_copy(update={"questions": keep})


def page_form(study: Study, participant: Participant, page: Page) -> Form | None:
    """The questionnaire of a form page, None for pages without questions.

    A study's own form replaces the default as it stands; a template it names for the final
    questions loses the questions the study gives no basis for, as the default does.
    """
    if page.kind == "demographics":
        return demographics_form(study)
    if page.kind == "impression":
        return impression_form(study)
    if page.kind == "final":
        own = study_questionnaire(study, "final")
        if isinstance(own, Form):
            return own
        return final_form(ordered_conditions(study, participant), own)
    return None


ANSWERS_TOTAL = 200_000
"""Characters all text answers of one page may have together (each question has its own
``max_length`` too): what a page stores is bounded whatever the form says."""


def answers_length(answers: Mapping[str, Any]) -> int:
    """Characters of the text in ``answers``: the texts, the chosen options, the ids."""
    total = 0
    for question_id, value in answers.items():
        values = value if isinstance(value, list) else [value]
        total += len(question_id) + sum(len(v) for v in values if isinstance(v, str))
    return total


def page_answers(
    study: Study, participant: Participant, page: Page, raw: Mapping[str, Any], lang: str
) -> tuple[dict[str, Any], dict[str, str]]:
    """The clean answers of ``page`` and an error message per question id: the one check of
    what a participant submits, for the HTML forms and the JSON API alike.

    A form page's answers are checked against its form (``validate_answers``: no unknown
    question, an offered option, a point of the scale, a number in range, required answers
    given, texts within their length); the consent page takes ``consent`` only, the
    instructions nothing. Together the texts may have ``ANSWERS_TOTAL`` characters.
    """
    catalog = default_catalog()
    length = answers_length(raw)
    if length > ANSWERS_TOTAL:
        message = catalog.t(lang, "form.errors.too_much", max=ANSWERS_TOTAL, length=length)
        return {}, {"answers": message}
    form = page_form(study, participant, page)
    if form is not None:
        return validate_answers(form, raw, lang)
    expected = {"consent"} if page.kind == "consent" else set()
    unknown = {
        question_id: catalog.t(lang, "form.errors.unknown_question")
        for question_id in raw
        if question_id not in expected
    }
    if page.kind in ("consent", "instructions"):
        return ({} if unknown else dict(raw)), unknown
    return dict(raw), {}  # training and done: no form, refused by submit_page


def consent_paragraphs(study: Study, lang: str) -> list[str] | None:
    """The study's own consent text in ``lang`` as paragraphs; None: the catalog's (thesis)."""
    if not study.consent:
        return None
    text = study.consent.get(lang) or next(iter(study.consent.values()))
    return paragraphs(text)


def redirect_target(study: Study, participant: Participant) -> str | None:
    """The study's redirect with ``{code}``, ``{pid}`` and the link's kept parameters
    (``{PROLIFIC_PID}``, ...) filled in, URL-encoded; None: none."""
    if not study.redirect_url:
        return None
    return fill_placeholders(study.redirect_url, participant, study)


def ordered_conditions(study: Study, participant: Participant) -> list[Condition]:
    """The study's conditions in the participant's order."""
    by_position = {c.position: c for c in study.conditions}
    return [by_position[p] for p in participant.condition_order]


def times(view: View, n: int) -> str:
    """``n`` times in the page's language ("once", "7 times")."""
    return view.t("instructions.times_one") if n == 1 else view.t("instructions.times", n=n)


def instruction_texts(view: View, conditions: list[Condition], index: int) -> dict[str, Any]:
    """The instructions of the participant's ``index``-th condition, as the forms word them."""
    condition = conditions[index]
    info = study_info(condition_env(condition))
    title = info.title.get(view.lang, info.title["en"])
    # The four envs have their own texts; any other env the texts that name it by its title.
    env = condition.env if condition.env in ENVS else "any_env"
    kinds = list(interaction_kinds(condition.interaction))
    body = paragraphs(view.t(f"instructions.{env}.task", env=title))
    for kind in kinds:
        # Preference queries look alike in every env: their text is the platform's own.
        key = "instructions.preference" if kind == "preference" else f"instructions.{env}.{kind}"
        body += paragraphs(view.t(key))
    veto = "veto" in condition_kinds(condition)
    if veto:
        body.append(view.t("instructions.veto"))
    if condition.interaction_limit is not None:
        for kind in (k for k in kinds if k != "preference"):
            limit = condition.interaction_limit
            body.append(view.t(f"instructions.limit.{kind}", limit=limit, times=times(view, limit)))
        if veto:
            body.append(view.t("instructions.limit.veto_counts"))
    if condition.familiarization:
        body.append(view.t(f"instructions.{env}.familiarization"))
    episodes = condition.episodes_per_run
    body += paragraphs(view.t(f"instructions.{env}.training", times=times(view, episodes)))
    if condition.resettable:
        body.append(view.t(f"instructions.{env}.reset"))
    if condition.stoppable:
        body.append(view.t(f"instructions.{env}.finish"))
    body.append(
        view.t("instructions.runs", runs=condition.runs)
        if condition.runs > 1
        else view.t("instructions.runs_one")
    )
    faster = any(
        c.env == condition.env
        and c.interaction == condition.interaction
        and c.step_wait_ms > condition.step_wait_ms
        for c in conditions[:index]
    )
    if faster:
        body.insert(0, view.t(f"instructions.{env}.faster"))
    return {
        "headings": [view.t(f"instructions.heading.{kind}") for kind in kinds],
        "env_title": title,
        "body": body,
        "part": view.t("instructions.part", i=index + 1, n=len(conditions)),
    }


def training_bundle(lang: str) -> dict[str, str]:
    """The messages the training page's script formats itself."""
    catalog = default_catalog()
    messages: dict[str, str] = {}
    for prefix in ("training.", "familiarization.", "errors.", "keys.", "buttons."):
        messages.update(catalog.bundle(lang, prefix))
    return messages


# -- loading -----------------------------------------------------------------------------------


@dataclass
class Visit:
    """A request to a study link: the study and, when the browser has joined, the participant."""

    study: Study | None
    participant: Participant | None
    lang: str
    code_due: bool = False
    """The participant has consented and is to note the ID code."""
    full: bool = False
    """The study has as many participants as its cap allows."""


def _visit(session: Session, slug: str, token: str | None, accept: str | None) -> Visit:
    study = get_study(session, slug)
    if study is None:
        return Visit(None, None, default_catalog().negotiate(accept))
    participant = participant_by_token(session, token) if token else None
    if participant is not None and participant.study_id != study.id:
        participant = None
    if participant is not None:
        visit = Visit(study, participant, participant.language, code_due(session, participant))
    else:
        available = [code for code in default_catalog().languages() if code in study.languages]
        lang = negotiate(accept, available or study.languages)
        visit = Visit(study, None, lang, full=is_full(session, study))
    session.expunge_all()
    return visit


async def _load(request: Request, db: DbDep, slug: str) -> Visit:
    token = request.cookies.get(token_cookie(slug))
    return await db.run(_visit, slug, token, request.headers.get("accept-language"))


def _redirect(slug: str) -> RedirectResponse:
    return RedirectResponse(f"/s/{slug}", status_code=303)


def unavailable(visit: Visit, slug: str, code: str) -> HTMLResponse:
    """The page of a link that takes no one: ``unknown_study``, ``study_closed``, ``study_full``."""
    view = View(visit.lang, slug, study_title(visit.study, visit.lang))
    return view.render(
        "error.html",
        status=UNAVAILABLE_STATUS[code],
        title=view.t(f"unavailable.{code}"),
        message=view.t(f"errors.{code}"),
        code=code,
    )


def request_refused_page(status: int, max_bytes: int, accept_language: str) -> str:
    """The page a participant sees when the server refuses what their browser sent before any
    route reads it (server/limits.py): 413 too large, 408 too slow; nothing was stored."""
    code = "body_too_large" if status == 413 else "body_too_slow"
    view = View(default_catalog().negotiate(accept_language or None), "", "")
    response = view.render(
        "error.html",
        status=status,
        title=view.t(f"unavailable.{code}"),
        message=view.t(f"errors.{code}", max=max_bytes // 1024),
        code=code,
    )
    return bytes(response.body).decode()


# -- routes ------------------------------------------------------------------------------------


@router.get("/s/{slug}", response_class=HTMLResponse)
async def study_link(slug: str, request: Request, db: DbDep) -> Response:
    """The study link: the language choice before joining, afterwards the current page.

    A returning participant resumes even when the study has closed or filled up since.
    """
    visit = await _load(request, db, slug)
    study, participant = visit.study, visit.participant
    if study is None:
        return unavailable(visit, slug, "unknown_study")
    if participant is None:
        if not study.is_open:
            return unavailable(visit, slug, "study_closed")
        if visit.full:
            return unavailable(visit, slug, "study_full")
        query = link_query(link_parameters(study, request.query_params))
        return language_page(visit, slug, request.query_params.get("pid"), query=query)
    view = View(visit.lang, slug, study_title(study, visit.lang))
    token = request.cookies.get(token_cookie(slug), "")
    answers, errors = refused_submission(request, slug, participant.progress)
    response = render_page(
        view, study, participant, visit.code_due, answers, errors, token=token, status=200
    )
    if refused_cookie(slug) in request.cookies:
        response.delete_cookie(refused_cookie(slug), path=f"/s/{slug}")
    return response


def language_page(
    visit: Visit, slug: str, pid: str | None, error: str | None = None, query: str = ""
) -> Response:
    """The first page: one button per language of the study, each labelled in its language;
    ``query`` carries the recruiting platform's parameters on to the join."""
    assert visit.study is not None
    catalog = default_catalog()
    choices = [
        {
            "code": code,
            "name": catalog.t(code, "meta.name"),
            "label": catalog.t(code, "language.choose"),
        }
        for code in visit.study.languages
    ]
    view = View(visit.lang, slug, study_title(visit.study, visit.lang))
    description = (visit.study.description_texts or {}).get(visit.lang, "")
    return view.render(
        "language.html",
        choices=choices,
        pid=pid or "",
        error=error,
        query=query,
        description=description,
    )


def render_page(
    view: View,
    study: Study,
    participant: Participant,
    code_due: bool,
    answers: dict[str, Any] | None = None,
    errors: dict[str, str] | None = None,
    token: str = "",
    status: int | None = None,
) -> HTMLResponse:
    """The participant's current page, with the answers and errors of a refused submission.

    ``code_due``: the participant has consented and the consent page shows the ID code.
    ``token``: the browser's own token (from its cookie), which the training page hands to
    its live socket; the database has only its hash.
    """
    page = current_page(participant)
    pages = participant_pages(participant)
    common = {
        "index": participant.progress,
        "progress": view.t("app.progress", i=participant.progress + 1, n=len(pages)),
        "answers": answers or {},
        "errors": errors or {},
    }
    if status is None:
        status = 422 if errors else 200
    if page.kind == "check":  # its screen-out says what the check measured
        return check_page(view, study, participant, token, common)
    if participant.screened_out is not None:
        return view.render("screened_out.html", **screen_out_page(study, participant, common))
    if page.kind == "consent" and code_due:
        return view.render("code.html", code=participant.code, **common)
    if page.kind == "consent":
        own = consent_paragraphs(study, view.lang)
        refusable = screens_out(study)
        return view.render("consent.html", status, consent_text=own, refusable=refusable, **common)
    form = page_form(study, participant, page)
    if form is not None:
        return view.render(
            "form.html", status, form=localize(form, view.lang), kind=page.kind, **common
        )
    conditions = ordered_conditions(study, participant)
    if page.kind == "instructions":
        texts = instruction_texts(view, conditions, page.condition or 0)
        return view.render("instructions.html", **texts, **common)
    if page.kind == "training":
        condition = conditions[page.condition or 0]
        info = study_info(condition_env(condition))
        return view.render(
            "training.html",
            token=token,
            env_title=info.title.get(view.lang, info.title["en"]),
            messages=json.dumps(training_bundle(view.lang), ensure_ascii=False).replace(
                "</", "<\\/"
            ),
            **common,
        )
    return view.render(
        "done.html",
        id_code=participant.code,
        completion_code=study.completion_code,
        redirect=redirect_target(study, participant),
        redirect_delay=REDIRECT_DELAY_S,
        **common,
    )


REFUSED_MAX_AGE_S = 60
"""Seconds a refused submission's answers and messages wait for the page they go back to."""
REFUSED_MAX_BYTES = 3500
"""The most a refused submission's cookie holds (browsers keep 4 kB a cookie)."""


def refused_cookie(slug: str) -> str:
    """The short-lived cookie carrying a refused submission back to its page."""
    return f"coachable-{slug}-refused"


def refuse(
    slug: str, index: int, answers: Mapping[str, Any], errors: Mapping[str, str]
) -> RedirectResponse:
    """A refused submission answered with a redirect to its page (303), the answers and messages
    in a cookie: the page is a GET, so Back or a reload never sends the form again.

    Answers too long for a cookie stay out of it, longest first (the page's script keeps what
    was typed, web/static/forms.js).
    """
    kept, said = dict(answers), dict(errors)

    def encoded() -> str:
        data = json.dumps({"page": index, "answers": kept, "errors": said})
        return base64.urlsafe_b64encode(data.encode()).decode()

    value = encoded()
    while len(value) > REFUSED_MAX_BYTES and (kept or said):
        texts = [k for k, v in kept.items() if isinstance(v, str) and v]
        if texts:  # the longest text first: the page's script has it
            del kept[max(texts, key=lambda k: len(kept[k]))]
        elif kept:
            kept.popitem()
        else:  # a form of very many questions: the first messages, as many as fit
            said.popitem()
        value = encoded()
    response = _redirect(slug)
    response.set_cookie(
        refused_cookie(slug),
        value,
        max_age=REFUSED_MAX_AGE_S,
        path=f"/s/{slug}",
        httponly=True,
        samesite="lax",
    )
    return response


def refused_submission(
    request: Request, slug: str, progress: int
) -> tuple[dict[str, Any], dict[str, str]]:
    """The answers and messages of a submission of page ``progress`` refused just before."""
    value = request.cookies.get(refused_cookie(slug))
    if not value:
        return {}, {}
    try:
        data = json.loads(base64.urlsafe_b64decode(value.encode()))
    except (binascii.Error, ValueError, UnicodeDecodeError):
        return {}, {}
    if not isinstance(data, dict) or data.get("page") != progress:
        return {}, {}
    answers, errors = data.get("answers"), data.get("errors")
    if not isinstance(answers, dict) or not isinstance(errors, dict):
        return {}, {}
    return answers, {str(k): str(v) for k, v in errors.items()}


@router.post("/s/{slug}/join")
async def join(slug: str, request: Request, db: DbDep, limiter: JoinLimitDep) -> Response:
    """Join with the chosen language (and the recruiting platform's ``pid``); once per browser.

    The study's cap is checked in the transaction that adds the participant, and again when
    they consent (only then do they take a place): the other one of two for the last place is
    shown that the study is full. Beyond the joins an address or the study may make per
    window, the page asks to wait (429).
    """
    visit = await _load(request, db, slug)
    if visit.participant is not None:
        return _redirect(slug)
    if visit.study is None:
        return unavailable(visit, slug, "unknown_study")
    wait = limiter.admit(client_address(request), slug, time.monotonic())
    if wait > 0:
        refused = unavailable(visit, slug, "too_many_joins")
        refused.headers["Retry-After"] = str(math.ceil(wait))
        return refused
    fields = form_fields(await request.body())
    language = (fields.get("language") or [""])[0]
    pid = (fields.get("pid") or [""])[0].strip()[:200] or None
    kept = link_parameters(visit.study, request.query_params)

    def create(session: Session) -> str:
        study = get_study(session, slug)
        return create_participant(session, study, language, external_id(pid, kept), kept)[1]

    try:
        token = await db.run(create)
    except PageError as err:
        if err.code in UNAVAILABLE_STATUS:
            return unavailable(visit, slug, err.code)
        message = View(visit.lang, slug, "").t(f"errors.{err.code}")
        return language_page(visit, slug, pid, message, link_query(kept))
    response = _redirect(slug)
    response.set_cookie(
        token_cookie(slug),
        token,
        max_age=60 * 60 * 24 * 90,
        path=f"/s/{slug}",
        httponly=True,
        samesite="lax",
    )
    return response


def form_fields(body: bytes) -> dict[str, list[str]]:
    """A posted form's fields; bytes that are not UTF-8 become U+FFFD and NULs are dropped
    (no database stores them), so a broken or hostile body cannot fail the request."""
    text = body.decode("utf-8", errors="replace")
    fields = parse_qs(text, keep_blank_values=True)
    return {k.replace("\x00", ""): [v.replace("\x00", "") for v in vs] for k, vs in fields.items()}


def _form_answers(body: bytes, form: Form | None) -> dict[str, Any]:
    """The posted answers by question id: lists for ``multi`` questions, else one string."""
    fields = form_fields(body)
    if form is None:
        return {k: v[0] for k, v in fields.items()}
    answers: dict[str, Any] = {}
    for question in form.questions:
        values = fields.get(question.id, [])
        answers[question.id] = (
            values if question.kind == "multi" else (values[0] if values else None)
        )
    return answers


async def _participant_step(
    db: DbDep,
    participant: Participant,
    step: Callable[[Session, Participant, int], object],
    index: int,
    passes: set[str] | frozenset[str] = frozenset(),
) -> None:
    """Run ``step(session, participant, index)`` on the participant's row, locked, once.

    A step that no longer fits (a second submission) finds the participant further and
    changes nothing; a ``PageError`` whose code is in ``passes`` is raised to the caller.
    """

    def run(session: Session) -> None:
        found = session.get(Participant, participant.id, with_for_update=True)
        step(session, found, index)

    try:
        await db.run(run)
    except PageError as err:
        if err.code in passes:
            raise


@router.post("/s/{slug}/pages/{index}")
async def submit(slug: str, index: int, request: Request, db: DbDep) -> Response:
    """Submit the current page's form; errors come back on the same page, in the language."""
    visit = await _load(request, db, slug)
    study, participant = visit.study, visit.participant
    if study is None or participant is None or index != participant.progress:
        return _redirect(slug)
    view = View(visit.lang, slug, study_title(study, visit.lang))
    page = current_page(participant)
    body = await request.body()
    form = page_form(study, participant, page)
    raw = _form_answers(body, form)
    if page.kind == "consent" and raw.get("consent") == "no" and screens_out(study):
        await _participant_step(db, participant, refuse_consent, index)
        return _redirect(slug)
    if page.kind == "consent":
        if raw.get("consent") != "yes" and not visit.code_due:
            return refuse(slug, index, {}, {"consent": view.t("consent.must_agree")})
        try:
            await _participant_step(db, participant, give_consent, index, passes={"study_full"})
        except PageError:  # the last place went to someone who consented first
            return unavailable(visit, slug, "study_full")
        return _redirect(slug)
    if form is None and page.kind != "instructions":
        return _redirect(slug)
    if form is None:
        raw = {}  # the instructions' form has no fields; a stray one is not an answer
    answers, errors = page_answers(study, participant, page, raw, visit.lang)
    if errors:
        return refuse(slug, index, raw, errors)

    failed = form is not None and bool(screening_checks(form, answers))

    def store(session: Session, found: Participant, at: int) -> None:
        submit_page(session, found, at, answers, failed)

    await _participant_step(db, participant, store, index)
    return _redirect(slug)


def refuse_consent(session: Session, participant: Participant, index: int) -> None:
    """The participant refused consent on page ``index``: screened out, nothing stored."""
    if index == participant.progress and current_page(participant).kind == "consent":
        screen_out(participant, "consent_refused")


@router.post("/s/{slug}/pages/{index}/code")
async def code_noted(slug: str, index: int, request: Request, db: DbDep) -> Response:
    """The participant has noted their ID code: the server moves them on to the demographics."""
    visit = await _load(request, db, slug)
    if visit.participant is not None and visit.code_due:
        await _participant_step(db, visit.participant, confirm_code, index)
    return _redirect(slug)
