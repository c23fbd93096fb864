"""Questionnaires as researchers write them down, and the check of a participant's answers.

A ``Form`` is a list of questions with their texts in every language the form declares; the
thesis's forms (appendix B) ship as templates in ``templates/``. Six kinds of question:
``choice`` (one option), ``multi`` (any options), ``likert`` (a point 1..``points`` between two
labelled ends), ``text`` (free text up to ``max_length``), ``number`` (within ``min``/``max``) and
``attention`` (an attention check: a choice whose label instructs the answer, ``instructed``;
shown as a choice, failed by any other answer, screening out where ``screen_out`` says so).

Questions carry no conditions of their own: a study that does not vary the speed simply uses a
form without the speed questions (``final_mountain_car`` rather than ``final_taxi``). Every field
is checked with ``extra="forbid"``, so a misspelt field in a researcher's file is named in the
error instead of being ignored.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from server.i18n import Catalog, default_catalog

TEMPLATES_DIR = Path(__file__).resolve().parent / "templates"

Slug = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,39}$")]
"""A question or form id: lower case, digits and ``_``, as a column name in the exports."""
OptionValue = Annotated[str, Field(pattern=r"^[a-z0-9][a-z0-9_]{0,39}$")]
"""What an answer stores for an option, e.g. ``"21_29"``; the label is only shown."""
Language = Annotated[str, Field(pattern=r"^[a-z]{2,3}$")]
Text = dict[Language, Annotated[str, Field(min_length=1, max_length=10_000)]]
"""One text per language code, e.g. ``{"en": "Gender", "de": "Geschlecht"}``."""
QuestionKind = Literal["choice", "multi", "likert", "text", "number", "attention"]

DEFAULT_TEXT_LENGTH = 2000
"""Characters a free-text answer may have when the question does not say."""


class Option(BaseModel):
    """One answer offered by a ``choice`` or ``multi`` question."""

    model_config = ConfigDict(extra="forbid")

    value: OptionValue
    label: Text


class Question(BaseModel):
    """One question; which fields apply depends on its ``kind``."""

    model_config = ConfigDict(extra="forbid")

    id: Slug
    kind: QuestionKind
    label: Text
    required: bool = True
    options: list[Option] = Field(default_factory=list)
    """choice, multi: the answers offered, in the order shown."""
    points: Annotated[int, Field(ge=2, le=11)] | None = None
    """likert: the number of points of the scale, answered as 1..points."""
    low: Text | None = None
    """likert: the label of point 1."""
    high: Text | None = None
    """likert: the label of the last point."""
    max_length: Annotated[int, Field(ge=1, le=100_000)] | None = None
    """text: the most characters an answer may have (default 2000)."""
    multiline: bool | None = None
    """text: a box of several lines (default) or a single line."""
    min: float | None = None
    """number: the smallest accepted answer."""
    max: float | None = None
    """number: the largest accepted answer."""
    integer: bool | None = None
    """number: only whole numbers (default False)."""
    instructed: OptionValue | None = None
    """attention: the option the label instructs the participant to choose (an attention
    check, shown as a choice question: "To show that you read this, choose 'Blue'")."""
    screen_out: bool | None = None
    """attention: screen out a participant who fails the check, if the study defines a
    screen-out code or redirect (default False: the answer is only recorded)."""

    @model_validator(mode="after")
    def _check_kind(self) -> Question:
        where = f"question {self.id!r}"
        allowed = {
            "choice": {"options"},
            "multi": {"options"},
            "likert": {"points", "low", "high"},
            "text": {"max_length", "multiline"},
            "number": {"min", "max", "integer"},
            "attention": {"options", "instructed", "screen_out"},
        }[self.kind]
        for field in ("options", "points", "low", "high", "max_length", "multiline", "instructed"):
            if field not in allowed and getattr(self, field) not in (None, []):
                raise ValueError(f"{where}: {field} does not apply to a {self.kind} question")
        for field in ("min", "max", "integer", "screen_out"):
            if field not in allowed and getattr(self, field) is not None:
                raise ValueError(f"{where}: {field} does not apply to a {self.kind} question")
        if self.kind == "attention":
            offered = [o.value for o in self.options]
            if self.instructed is None:
                raise ValueError(
                    f"{where}: instructed: an attention check needs the option to choose"
                )
            if self.instructed not in offered:
                raise ValueError(
                    f"{where}: instructed: {self.instructed!r} is not one of the options {offered}"
                )
            self.screen_out = bool(self.screen_out)
        if self.kind in ("choice", "multi", "attention"):
            if len(self.options) < 2:
                raise ValueError(f"{where}: options: a {self.kind} question needs two or more")
            values = [o.value for o in self.options]
            duplicates = sorted({v for v in values if values.count(v) > 1})
            if duplicates:
                raise ValueError(f"{where}: options: values offered twice: {duplicates}")
        if self.kind == "likert":
            for field in ("points", "low", "high"):
                if getattr(self, field) is None:
                    raise ValueError(f"{where}: {field}: a likert question needs it")
        if self.kind == "text":
            self.max_length = self.max_length or DEFAULT_TEXT_LENGTH
            self.multiline = True if self.multiline is None else self.multiline
        if self.kind == "number":
            for field in ("min", "max"):
                bound = getattr(self, field)
                if bound is not None and not math.isfinite(bound):
                    raise ValueError(f"{where}: {field}: must be a finite number")
            if self.min is not None and self.max is not None and self.min > self.max:
                raise ValueError(f"{where}: min {self.min:g} is larger than max {self.max:g}")
            self.integer = bool(self.integer)
        return self

    def texts(self) -> Iterator[tuple[str, dict[str, str]]]:
        """Every text of the question with the field it sits in."""
        yield "label", self.label
        for i, option in enumerate(self.options):
            yield f"options[{i}].label", option.label
        for field in ("low", "high"):
            text = getattr(self, field)
            if text is not None:
                yield field, text


class Form(BaseModel):
    """A questionnaire: its id, languages, title, optional introduction and questions."""

    model_config = ConfigDict(extra="forbid")

    id: Slug
    languages: Annotated[list[Language], Field(min_length=1)]
    """Every text of the form must be given in exactly these languages."""
    title: Text
    intro: Text | None = None
    questions: Annotated[list[Question], Field(min_length=1)]

    @model_validator(mode="after")
    def _check_form(self) -> Form:
        if len(set(self.languages)) != len(self.languages):
            raise ValueError(f"languages: a language is listed twice: {self.languages}")
        ids = [q.id for q in self.questions]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"questions: ids used twice: {duplicates}")
        declared = set(self.languages)
        for where, text in self.texts():
            missing = sorted(declared - text.keys())
            if missing:
                raise ValueError(f"{where}: no text in {', '.join(missing)}")
            extra = sorted(text.keys() - declared)
            if extra:
                raise ValueError(
                    f"{where}: text in {', '.join(extra)}, which is not one of the form's "
                    f"languages {self.languages}"
                )
        return self

    def texts(self) -> Iterator[tuple[str, dict[str, str]]]:
        """Every text of the form with the field it sits in, e.g. ``questions[2].label``."""
        yield "title", self.title
        if self.intro is not None:
            yield "intro", self.intro
        for i, question in enumerate(self.questions):
            for field, text in question.texts():
                yield f"questions[{i}] ({question.id}).{field}", text

    def question(self, question_id: str) -> Question:
        """The question called ``question_id``; KeyError if the form has none."""
        for question in self.questions:
            if question.id == question_id:
                return question
        raise KeyError(question_id)

    def language(self, lang: str | None) -> str:
        """``lang`` if the form has it, else the form's first language."""
        return lang if lang in self.languages else self.languages[0]


def parse_form(text: str) -> Form:
    """A form from a TOML document; pydantic's ValidationError names any wrong field."""
    return Form.model_validate(tomllib.loads(text))


def templates() -> list[str]:
    """The names of the shipped form templates (the thesis's forms)."""
    return sorted(path.stem for path in TEMPLATES_DIR.glob("*.toml"))


def load_template(name: str) -> Form:
    """The shipped template ``name``; ValueError lists the known ones."""
    known = templates()
    if name not in known:
        raise ValueError(f"no form template {name!r}; known: {', '.join(known)}")
    form = parse_form((TEMPLATES_DIR / f"{name}.toml").read_text(encoding="utf-8"))
    if form.id != name:
        raise ValueError(f"template {name}.toml declares id {form.id!r}")
    return form


def localize(form: Form, lang: str | None) -> dict[str, Any]:
    """The form in one language as a page renders it: every text a plain string."""
    code = form.language(lang)

    def text(value: dict[str, str] | None) -> str | None:
        return None if value is None else value[code]

    questions = []
    for q in form.questions:
        shown: dict[str, Any] = {"id": q.id, "kind": q.kind, "label": q.label[code]}
        shown["required"] = q.required
        if q.kind == "attention":
            # Shown as any choice question: the page must not tell the check apart.
            shown["kind"] = "choice"
        if q.kind in ("choice", "multi", "attention"):
            shown["options"] = [{"value": o.value, "label": o.label[code]} for o in q.options]
        elif q.kind == "likert":
            shown.update(points=q.points, low=text(q.low), high=text(q.high))
        elif q.kind == "text":
            shown.update(max_length=q.max_length, multiline=q.multiline)
        else:
            shown.update(min=q.min, max=q.max, integer=q.integer)
        questions.append(shown)
    return {
        "id": form.id,
        "language": code,
        "title": form.title[code],
        "intro": text(form.intro),
        "questions": questions,
    }


# -- answers ---------------------------------------------------------------------------------


def _is_empty(value: Any) -> bool:
    return value is None or (isinstance(value, str) and not value.strip()) or value == []


def _number(value: Any) -> float | None:
    """A finite number from a JSON value or a typed string (a decimal comma is accepted)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value.strip().replace(",", "."))
        except ValueError:
            return None
    else:
        return None
    return number if math.isfinite(number) else None


def _shown(bound: float) -> str:
    """A bound as a participant reads it: 18, not 18.0."""
    return f"{bound:g}"


def _check(question: Question, value: Any) -> tuple[Any, tuple[str, dict[str, Any]] | None]:
    """The clean answer to ``question``, or the catalog key and arguments of its error."""
    if question.kind in ("choice", "attention"):
        offered = {o.value for o in question.options}
        if isinstance(value, str) and value in offered:
            return value, None
        return None, ("form.errors.invalid_option", {})
    if question.kind == "multi":
        chosen = [value] if isinstance(value, str) else value
        offered = [o.value for o in question.options]
        if not isinstance(chosen, list) or not all(
            isinstance(v, str) and v in offered for v in chosen
        ):
            return None, ("form.errors.invalid_option", {})
        return [v for v in offered if v in chosen], None
    if question.kind == "likert":
        point = _number(value)
        if point is None or not point.is_integer() or not 1 <= point <= (question.points or 0):
            return None, ("form.errors.invalid_option", {})
        return int(point), None
    if question.kind == "text":
        if not isinstance(value, str):
            return None, ("form.errors.not_text", {})
        answer = value.strip()
        limit = question.max_length or DEFAULT_TEXT_LENGTH
        if len(answer) > limit:
            return None, ("form.errors.too_long", {"max": limit, "length": len(answer)})
        return answer, None
    number = _number(value)
    if number is None:
        return None, ("form.errors.not_a_number", {})
    if question.integer and not number.is_integer():
        return None, ("form.errors.not_integer", {})
    if question.min is not None and number < question.min:
        return None, ("form.errors.too_small", {"min": _shown(question.min)})
    if question.max is not None and number > question.max:
        return None, ("form.errors.too_large", {"max": _shown(question.max)})
    return (int(number) if question.integer else number), None


_UNANSWERED = {
    "choice": "form.errors.choose_one",
    "likert": "form.errors.choose_one",
    "multi": "form.errors.choose_at_least_one",
    "text": "form.errors.required",
    "number": "form.errors.required",
    "attention": "form.errors.choose_one",
}


def failed_checks(form: Form, answers: Mapping[str, Any]) -> list[str]:
    """The attention checks of ``form`` whose answer is not the instructed one, by id."""
    return [
        q.id for q in form.questions if q.kind == "attention" and answers.get(q.id) != q.instructed
    ]


def screening_checks(form: Form, answers: Mapping[str, Any]) -> list[str]:
    """The failed attention checks that screen a participant out (``screen_out = true``)."""
    screening = {q.id for q in form.questions if q.kind == "attention" and q.screen_out}
    return [q for q in failed_checks(form, answers) if q in screening]


def validate_answers(
    form: Form, answers: Mapping[str, Any], lang: str | None, catalog: Catalog | None = None
) -> tuple[dict[str, Any], dict[str, str]]:
    """Check a participant's answers; returns (clean answers, error message per question id).

    The clean answers hold every question of the form, None where an optional one was left
    empty; the messages are in ``lang`` from the catalog. Answers to questions the form does not
    have are errors too, so a page can never store more than the form asks.
    """
    catalog = catalog or default_catalog()
    clean: dict[str, Any] = {}
    errors: dict[str, str] = {}
    for question in form.questions:
        value = answers.get(question.id)
        if _is_empty(value):
            clean[question.id] = None
            if question.required:
                errors[question.id] = catalog.t(lang, _UNANSWERED[question.kind])
            continue
        answer, error = _check(question, value)
        if error is None:
            clean[question.id] = answer
        else:
            key, kwargs = error
            errors[question.id] = catalog.t(lang, key, **kwargs)
    known = {q.id for q in form.questions}
    for question_id in answers:
        if question_id not in known:
            errors[question_id] = catalog.t(lang, "form.errors.unknown_question")
    if errors:
        clean = {k: v for k, v in clean.items() if k not in errors}
    return clean, errors
