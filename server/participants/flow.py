"""The pages a participant goes through, in order; the server owns the index into them.

Consent, the pre-session check (where the study has one), demographics, then for each condition
in the participant's order its instructions, the live training (familiarization and runs) and
the impression question, then the final questions (when there is more than one condition to
compare) and the end. A reload shows the page at ``Participant.progress``, so a participant can
neither skip nor repeat a page.

The consent page ends with the anonymous ID code: once the consent is stored the same page
shows the code, until the participant confirms having noted it (``service.confirm_code``).
The code is thus no page of its own, and the API, which hands out the code when a participant
joins, goes from the consent straight to the demographics.
"""

from __future__ import annotations

from dataclasses import dataclass

QUESTIONNAIRES = ("consent", "demographics", "impression", "final")
"""Pages whose answers are stored as a questionnaire response."""


@dataclass(frozen=True)
class Page:
    """One page of the flow; ``condition`` indexes the participant's condition order."""

    kind: str
    """``consent``, ``check``, ``demographics``, ``instructions``, ``training``, ``impression``,
    ``final`` or ``done``."""
    condition: int | None = None


def study_flow(n_conditions: int, check: bool = False) -> list[Page]:
    """Every page of a study with ``n_conditions`` conditions, in order; ``check``: with the
    pre-session check right after the consent, so that a participant it screens out has given
    no more time than the consent (``server.participants.check``)."""
    pages = [Page("consent"), *([Page("check")] if check else []), Page("demographics")]
    for i in range(n_conditions):
        pages += [Page("instructions", i), Page("training", i), Page("impression", i)]
    if n_conditions > 1:
        pages.append(Page("final"))
    pages.append(Page("done"))
    return pages
