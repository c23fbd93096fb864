"""Questionnaires: the form schema, the thesis's forms as templates, and answer validation."""

from server.forms.schema import (
    Form,
    Option,
    Question,
    load_template,
    localize,
    parse_form,
    templates,
    validate_answers,
)

__all__ = [
    "Form",
    "Option",
    "Question",
    "load_template",
    "localize",
    "parse_form",
    "templates",
    "validate_answers",
]
