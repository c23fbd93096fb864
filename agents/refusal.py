"""Why an event was not taken, as one set of codes for the episode, the server and the page."""

from __future__ import annotations

from enum import StrEnum


class Refusal(StrEnum):
    """Why an event was not taken: the codes an episode, a live session and the protocol's
    ``error.code`` share (``docs/protocol.md``). Nothing of a refused event is learned."""

    NOT_RUNNING = "not_running"
    """No episode takes events now (it is over, or none has started)."""
    WRONG_KIND = "wrong_kind"
    """The condition does not take this kind of event."""
    INTERACTION_LIMIT = "interaction_limit"
    """The episode's interactions are used up."""
    FUTURE_STEP = "future_step"
    """The event names a step that has not happened."""
    BAD_ACTION = "bad_action"
    """Advice of an action the env does not have."""
    STALE_STEP = "stale_step"
    """A veto of a step that is no longer the planned one."""
    UNKNOWN_QUERY = "unknown_query"
    """An answer to a preference query that was never asked (or was withdrawn)."""
    ANSWERED = "answered"
    """A second answer to a preference query."""
    # Decided by the live session, before the episode sees the event:
    DUPLICATE = "duplicate"
    UNKNOWN_FRAME = "unknown_frame"
    STALE_FRAME = "stale_frame"
    BAD_TIME = "bad_time"
    NOT_ALLOWED = "not_allowed"
    RATE_LIMITED = "rate_limited"
    BAD_MESSAGE = "bad_message"
    BAD_JSON = "bad_json"
    UNKNOWN_TYPE = "unknown_type"
