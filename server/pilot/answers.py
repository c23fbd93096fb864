"""Plausible answers to a study's forms, drawn from each question's own options and scales."""

from __future__ import annotations

import random
from typing import Any

from server.forms.schema import DEFAULT_TEXT_LENGTH, Form, Question

PILOT_TEXTS = (
    "It learned what I showed it after a while.",
    "Hard to tell at first, clearer later.",
    "The agent reacted to my advice.",
    "Fine.",
)
"""What a simulated participant writes into a free-text answer."""


def plausible_answer(question: Question, rng: random.Random) -> Any:
    """An answer ``validate_answers`` takes: an offered option, a point of the scale, a number
    within the bounds, a short text within the length; an attention check's instructed one."""
    instructed = getattr(question, "instructed", None)
    if instructed is not None:
        return instructed
    if question.kind == "choice":
        return rng.choice(question.options).value
    if question.kind == "multi":
        chosen = rng.sample(question.options, rng.randint(1, len(question.options)))
        return [o.value for o in chosen]
    if question.kind == "likert":
        return rng.randint(1, question.points or 2)
    if question.kind == "text":
        text = rng.choice(PILOT_TEXTS)
        return text[: question.max_length or DEFAULT_TEXT_LENGTH]
    low = question.min if question.min is not None else 0.0
    high = question.max if question.max is not None else max(low, 0.0) + 100.0
    if question.integer:
        return rng.randint(int(-(-low // 1)), int(high // 1))
    return round(rng.uniform(low, high), 2)


def plausible_answers(form: Form, rng: random.Random) -> dict[str, Any]:
    """Answers to every question of ``form`` (the optional ones too)."""
    return {q.id: plausible_answer(q, rng) for q in form.questions}
