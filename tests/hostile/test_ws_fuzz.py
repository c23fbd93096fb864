"""The live WebSocket under fuzzing: every malformed message gets an error with a code, or the
socket is closed with a code and a reason; nothing of it is stored, and a second participant on
the same server trains on undisturbed.

Against uvicorn on loopback. The fuzzed participant trains the taxi with feedback, advice and
vetoes; the other one Mountain Car, as a simulated page in its own thread.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import select

from envs import study_info
from server.db.models import Interaction
from server.live.protocol import (
    BROWSER_TYPES,
    MAX_SAFE_INTEGER,
    Advice,
    Answer,
    Feedback,
    Finish,
    Frames,
    Hello,
    Pong,
    ProtocolError,
    Reset,
    Shown,
    Veto,
    Visibility,
    parse_browser_message,
)
from tests.hostile.conftest import BackgroundPage, RawPage
from tests.server.conftest import LiveServer, add_study, fast_condition, join_training
from tests.server.test_live import run_rows

MODELS = {
    "hello": Hello,
    "pong": Pong,
    "shown": Shown,
    "feedback": Feedback,
    "advice": Advice,
    "veto": Veto,
    "answer": Answer,
    "frames": Frames,
    "reset": Reset,
    "finish": Finish,
    "visibility": Visibility,
}
FIELDS = {
    "hello": {"token": "text", "resume": "bool", "last_seq": "seq?"},
    "pong": {"id": "seq", "t": "time"},
    "shown": {"seq": "seq", "t": "time"},
    "feedback": {"id": "text", "value": "value", "t": "time", "frame": "seq?"},
    "advice": {"id": "text", "action": "seq", "t": "time", "frame": "seq?"},
    "veto": {"id": "text", "t": "time", "frame": "seq?"},
    "answer": {"id": "text", "query": "seq", "answer": "choice", "t": "time", "shown": "time"},
    "frames": {"query": "seq"},
    "reset": {"t": "time"},
    "finish": {"t": "time"},
    "visibility": {"hidden": "bool", "t": "time"},
}
"""Every field of every browser message and what it holds (``?``: null allowed)."""
TAXI_ACTIONS = len(study_info("taxi").actions)
EXAMPLES = 25
"""Messages per kind of damage."""
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    derandomize=True,  # the same examples every run: a failure in CI reproduces anywhere
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def valid(kind: str, n: int) -> dict[str, Any]:
    """A well-formed message of ``kind`` (``n`` makes its event id unique)."""
    t = time.time() * 1000.0
    values = {
        "hello": {"token": "t" * 20, "resume": False, "last_seq": None},
        "pong": {"id": 1, "t": t},
        "shown": {"seq": 1, "t": t},
        "feedback": {"id": f"fz-{n}", "value": 1, "t": t, "frame": None},
        "advice": {"id": f"fz-{n}", "action": 0, "t": t, "frame": None},
        "veto": {"id": f"fz-{n}", "t": t, "frame": None},
        "answer": {"id": f"fz-{n}", "query": 0, "answer": "left", "t": t, "shown": t},
        "frames": {"query": 0},
        "reset": {"t": t},
        "finish": {"t": t},
        "visibility": {"hidden": False, "t": t},
    }[kind]
    return {"type": kind, **values}


_scalars = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12)
_json = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=6,
)
_containers = st.lists(_scalars, max_size=3) | st.dictionaries(st.text(max_size=6), _scalars)
WRONG = {
    "text": st.none() | st.booleans() | st.integers() | st.floats() | _containers,
    "bool": st.none() | st.integers() | st.floats() | st.text(max_size=8) | _containers,
    "seq": st.none() | st.booleans() | st.floats() | st.text(max_size=8) | _containers,
    "seq?": st.booleans() | st.floats() | st.text(max_size=8) | _containers,
    "time": st.none() | st.booleans() | st.text(max_size=8) | _containers,
    "value": st.none()
    | st.booleans()
    | st.integers().filter(lambda v: v not in (1, -1))
    | st.floats().filter(lambda v: v not in (1.0, -1.0))
    | st.text(max_size=8)
    | _containers,
    "choice": st.none()
    | st.booleans()
    | st.integers()
    | st.floats()
    | st.text(max_size=8).filter(lambda v: v not in ("left", "right", "equal", "cant_tell"))
    | _containers,
}
"""Values of a JSON type each field never takes (strict: no "1" for 1, no 1.0 for a seq)."""
OUT_OF_RANGE = {
    "seq": st.integers(max_value=-1) | st.integers(min_value=MAX_SAFE_INTEGER + 1),
    "time": st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e15, 1e300])
    | st.integers(min_value=10**15, max_value=10**300),
    "value": st.sampled_from([math.nan, math.inf, 0, 2, -2, 10**30]),
}
"""NaN, infinities, negative sequence numbers and integers beyond what a page can hold."""
OUT_OF_RANGE["seq?"] = OUT_OF_RANGE["seq"]


@st.composite
def wrong_types(draw: st.DrawFn) -> str:
    """A message with one field of a wrong type."""
    kind = draw(st.sampled_from(BROWSER_TYPES))
    name = draw(st.sampled_from(sorted(FIELDS[kind])))
    message = valid(kind, draw(st.integers(0, 10**6)))
    message[name] = draw(WRONG[FIELDS[kind][name]])
    return json.dumps(message)


@st.composite
def out_of_range(draw: st.DrawFn) -> str:
    """A message with one number out of range: NaN, Infinity, negative, huge."""
    kind = draw(st.sampled_from([k for k in BROWSER_TYPES if set(FIELDS[k].values()) - {"text"}]))
    names = [n for n, what in FIELDS[kind].items() if what in OUT_OF_RANGE]
    name = draw(st.sampled_from(names))
    message = valid(kind, draw(st.integers(0, 10**6)))
    message[name] = draw(OUT_OF_RANGE[FIELDS[kind][name]])
    return json.dumps(message)  # NaN and Infinity as JavaScript writes them, unquoted


@st.composite
def missing_fields(draw: st.DrawFn) -> str:
    """A message without one of its required fields."""
    kind = draw(st.sampled_from([k for k in BROWSER_TYPES if required(k)]))
    message = valid(kind, draw(st.integers(0, 10**6)))
    del message[draw(st.sampled_from(required(kind)))]
    return json.dumps(message)


@st.composite
def extra_fields(draw: st.DrawFn) -> str:
    """A well-formed message with one field the protocol does not have."""
    kind = draw(st.sampled_from(BROWSER_TYPES))
    message = valid(kind, draw(st.integers(0, 10**6)))
    name = draw(st.text(min_size=1, max_size=20).filter(lambda n: n not in message))
    message[name] = draw(_json)
    return json.dumps(message)


@st.composite
def unknown_types(draw: st.DrawFn) -> str:
    """An object whose ``type`` the protocol does not have, or has none."""
    body = draw(st.dictionaries(st.text(max_size=8).filter(lambda k: k != "type"), _scalars))
    kind = draw(st.text(max_size=30).filter(lambda k: k not in BROWSER_TYPES) | _containers)
    if draw(st.booleans()):
        body["type"] = kind
    return json.dumps(body)


@st.composite
def huge_integers(draw: st.DrawFn) -> str:
    """An integer longer than Python converts (4300 digits) in a numeric field."""
    kind = draw(st.sampled_from(["pong", "shown", "advice"]))
    name = {"pong": "id", "shown": "seq", "advice": "action"}[kind]
    message = valid(kind, draw(st.integers(0, 10**6)))
    message[name] = "@"
    digits = "9" * draw(st.integers(4301, 20_000))
    return json.dumps(message).replace('"@"', digits)


def nested(depth: int, brackets: str) -> str:
    """JSON nested ``depth`` deep: arrays, or objects under a key."""
    if brackets == "[":
        return "[" * depth + "]" * depth
    return '{"a":' * depth + "1" + "}" * depth


@st.composite
def deeply_nested(draw: st.DrawFn) -> str:
    """Arrays or objects nested up to 10 000 deep (within the size limit), alone or as a field
    of a message."""
    inner = nested(draw(st.integers(10, 10_000)), draw(st.sampled_from("[{")))
    if draw(st.booleans()):
        return inner
    return json.dumps(valid("shown", 0))[:-1] + f', "extra": {inner}}}'


def _not_json(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return True
    return False


def required(kind: str) -> list[str]:
    """The fields a message of ``kind`` cannot do without."""
    fields = MODELS[kind].model_fields
    return sorted(n for n, f in fields.items() if f.is_required() and n != "type")


@dataclass
class Arena:
    """The server, the fuzzed participant's raw page and the participant training alongside."""

    server: LiveServer
    fuzzed: RawPage
    token: str
    other: BackgroundPage
    other_token: str
    max_size: int


@pytest.fixture(scope="module")
def arena(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Arena]:
    """A server with the two participants training; the refusal budget is raised so that every
    malformed message gets its own answer (the flood tests exercise the budget)."""
    from tests.server.conftest import start_server

    server = start_server(tmp_path_factory.mktemp("ws-fuzz") / "coachable.db", ws_abuse_limit=10**6)
    fuzzed = fast_condition(
        name="Both",
        env="taxi",
        algorithm="sim",
        interaction="both",
        hyperparameters={},
        step_wait_ms=100,
        episodes_per_run=50,
    )
    add_study(server.db, "fuzzed", fuzzed)
    add_study(server.db, "bystander", fast_condition(step_wait_ms=25, episodes_per_run=20))
    token, other_token = join_training(server.url, "fuzzed"), join_training(server.url, "bystander")
    other = BackgroundPage(server.ws_url, other_token)
    other.run(other.page.open())
    other.run(other.page.wait_paint(lambda p: True))
    page = RawPage(server.ws_url, token)
    welcome = page.open()
    assert welcome["kinds"] == ["feedback", "advice", "veto"]
    yield Arena(server, page, token, other, other_token, server.app.state.settings.ws_max_size)
    page.close()
    other.stop()
    server.stop()


def assert_refused(answer: Any, codes: set[str]) -> None:
    """The server answered with an error carrying one of ``codes`` and kept the socket open."""
    assert answer.close_code is None, f"closed ({answer.close_code} {answer.close_reason})"
    assert answer.error is not None and answer.error["code"] in codes, answer.error
    assert answer.error["message"]


@pytest.fixture
def bystander_progresses(arena: Arena) -> Iterator[None]:
    """The other participant's frames keep coming: it paints a frame newer than any it had when
    the test began (waiting, not timing: a loaded machine only makes it slower)."""
    other = arena.other.page
    before = max(other.paints, default=0)
    yield
    arena.other.run(other.wait_paint(lambda p: p.seq > before, timeout=60))
    assert not other.closed.is_set()


NOT_OBJECTS = _json.filter(lambda v: not isinstance(v, dict)).map(json.dumps)
"""JSON that is no object: arrays, strings, numbers, null."""
CASES = {
    "wrong types": (wrong_types(), {"bad_message"}),
    "out of range": (out_of_range(), {"bad_message"}),
    "missing fields": (missing_fields(), {"bad_message"}),
    "extra fields": (extra_fields(), {"bad_message"}),
    "unknown types": (unknown_types(), {"unknown_type"}),
    "huge integers": (huge_integers(), {"bad_json"}),
    "deeply nested": (deeply_nested(), {"bad_json", "bad_message", "unknown_type"}),
    "not JSON": (st.text(max_size=200).filter(_not_json), {"bad_json"}),
    "not objects": (NOT_OBJECTS, {"bad_message"}),
    "binary garbage": (st.binary(max_size=2000), {"bad_message"}),
    "actions the env lacks": (
        st.integers(TAXI_ACTIONS, MAX_SAFE_INTEGER).map(
            lambda a: json.dumps({**valid("advice", a), "action": a})
        ),
        {"bad_action"},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_malformed_message_gets_an_error_with_a_code(arena, bystander_progresses, case):
    strategy, codes = CASES[case]

    @given(data=strategy)
    @FUZZ
    def fuzz(data: str | bytes) -> None:
        assert_refused(arena.fuzzed.send(data), codes)

    fuzz()


@given(size=st.integers(1, 100_000), binary=st.booleans())
@settings(max_examples=8, deadline=None, database=None, derandomize=True)
def test_an_oversized_message_closes_the_socket_with_1009_and_a_reason(arena, size, binary):
    data = b"\x00" * (arena.max_size + size) if binary else "x" * (arena.max_size + size)
    answer = arena.fuzzed.send(data)
    assert answer.message is None
    assert answer.close_code == 1009
    size = len(data)
    limit = arena.max_size
    assert answer.close_reason == f"a message of {size} bytes exceeds the limit of {limit} bytes"
    # The participant comes back: the session resumes where it was.
    welcome = arena.fuzzed.open()
    assert welcome["resumed"] is True


FIRST = st.one_of(
    wrong_types(),
    missing_fields(),
    extra_fields(),
    unknown_types(),
    huge_integers(),
    deeply_nested(),
    st.binary(max_size=100),
    st.sampled_from(["pong", "shown", "feedback", "advice", "veto", "reset", "finish"]).map(
        lambda k: json.dumps(valid(k, 0))
    ),
    st.text(min_size=16, max_size=40, alphabet="abcdefghijklmnopqrstuvwxyz").map(
        lambda token: json.dumps({"type": "hello", "token": token})
    ),
)
"""First messages that are no hello, or a hello that is malformed or names nobody."""


@given(data=FIRST)
@settings(
    max_examples=30,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=list(HealthCheck),
)
def test_a_bad_first_message_is_refused_and_the_socket_closed_with_1008(arena, data):
    page = RawPage(arena.server.ws_url, arena.token)
    page.connect()
    answer = page.send(data)
    codes = {"not_hello", "bad_message", "bad_json", "unknown_type", "unknown_token"}
    assert answer.error is not None and answer.error["code"] in codes, answer
    # After the error the socket is closed: 1008, with the code as the reason.
    closed = page.wait(lambda m: False)
    assert (closed.close_code, closed.close_reason) == (1008, answer.error["code"])


@pytest.mark.parametrize(
    "text",
    [
        json.dumps({"type": "w" * 60_000}),
        json.dumps({"type": "pong", "id": 1, "t": 5.0, "x" * 60_000: 1}),
        json.dumps({"type": [[[[["deep"] * 9000]]]]}),
    ],
)
def test_a_refusal_does_not_echo_a_large_payload(text):
    with pytest.raises(ProtocolError) as refused:
        parse_browser_message(text)
    assert len(refused.value.message) < 200


def test_the_fuzzed_fields_are_every_field_of_the_protocol():
    assert set(MODELS) == set(BROWSER_TYPES) == set(FIELDS)
    for kind, model in MODELS.items():
        assert set(model.model_fields) - {"type"} == set(FIELDS[kind]), kind


def test_nothing_malformed_was_stored_and_the_other_participant_trained_on(arena):
    # After all the fuzzing a well-formed event is taken and stored: the store works.
    answer = arena.fuzzed.event("advice", id="well-formed", action=1)
    assert answer.message is not None, answer
    _, episodes, _, events = run_rows(arena.server.db, arena.token)
    assert [(e.client_id, e.kind, e.action) for e in events] == [("well-formed", "advice", 1)]
    assert events[0].accepted == (answer.message["type"] == "ack")
    with arena.server.db.sessions() as session:
        fuzzed = session.scalars(
            select(Interaction.client_id).where(Interaction.client_id.like("fz-%"))
        ).all()
    assert fuzzed == []
    # The other participant finishes its episode in progress, every step stored in order.
    other = arena.other.page
    start = len(other.messages)
    ended = arena.other.run(other.wait_type("episode_end", timeout=120, start=start))
    # The episode's row is complete once the next countdown is announced.
    after = other.messages.index(ended) + 1
    arena.other.run(other.wait_type("countdown", timeout=60, start=after))
    runs, episodes, steps, _ = run_rows(arena.server.db, arena.other_token)
    (done,) = [e for e in episodes[runs[0].id] if e.number == ended["episode"]]
    assert done.steps == ended["steps"] > 0
    assert [s.index for s in steps[done.id]] == list(range(done.steps))
    assert done.frames_sent >= done.steps and done.pauses == 0
