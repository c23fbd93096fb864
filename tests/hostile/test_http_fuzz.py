"""The HTTP API under schemathesis: no operation of the OpenAPI spec answers with a server error.

Every generated request is sent twice: as generated (random slugs, tokens and cookies, which the
routes refuse early) and anchored to real data (the seeded study's slug, a participant's token,
an admin's cookie), so random bodies and queries reach the code behind the checks.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.python.asgi import shutdown_lifespans
from sqlalchemy import func, select

from server.admin.accounts import create_admin, open_session
from server.admin.deps import COOKIE
from server.app import create_app
from server.db.models import Participant, QuestionnaireResponse
from server.participants.service import token_hash
from server.settings import Settings
from tests.database import database_settings
from tests.server.conftest import DEMOGRAPHICS, add_study, fast_condition

SLUG = "fuzzed"
EXAMPLES = 15
"""Cases per operation, generation mode and anchoring."""


@dataclass
class Api:
    """The app under test and the real data requests are anchored to."""

    app: Any
    schema: Any
    tokens: list[str]
    """Participants on the consent page, the demographics page and a training page."""
    admin_cookie: str


def _join(app: Any, pages: int) -> str:
    """A participant of the fuzzed study who submitted ``pages`` pages; their token."""
    transport = httpx.ASGITransport(app=app)

    async def go() -> str:
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            r = await client.post(f"/api/studies/{SLUG}/participants", json={"language": "en"})
            r.raise_for_status()
            token = r.json()["token"]
            headers = {"Authorization": f"Bearer {token}"}
            answers = ({"consent": True}, DEMOGRAPHICS, {})
            for page in range(pages):
                r = await client.post(
                    f"/api/participant/pages/{page}",
                    json={"answers": answers[page]},
                    headers=headers,
                )
                r.raise_for_status()
            return token

    return asyncio.run(go())


def seeded_app(path: Path) -> Any:
    """The app on a fresh database with the fuzzed study (two conditions)."""
    app = create_app(Settings(**database_settings(path), seed_demo=False, workers=1))
    add_study(app.state.db, SLUG, fast_condition(), fast_condition(name="TAMER", env="taxi"))
    return app


@pytest.fixture(scope="module")
def api(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Api]:
    """The app with three participants and an admin session, loaded by schemathesis (which
    starts the app's lifespan and ends it with the test)."""
    app = seeded_app(tmp_path_factory.mktemp("http-fuzz") / "coachable.db")
    tokens = [_join(app, pages) for pages in (0, 1, 3)]
    account = app.state.db.call(create_admin, "fuzzer", "correct horse battery")
    cookie = app.state.db.call(open_session, account.id, app.state.clock.now(), 3600.0)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    yield Api(app, schema, tokens, cookie)
    shutdown_lifespans()


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The app without its lifespan: the participant routes need only the database."""
    made = seeded_app(tmp_path_factory.mktemp("http-hostile") / "coachable.db")
    yield made
    made.state.db.close()


OPERATIONS = {
    "GET /api/studies",
    "GET /api/studies/{slug}",
    "POST /api/studies/{slug}/participants",
    "GET /api/participant",
    "POST /api/participant/pages/{index}",
    "GET /api/admin/studies",
    "GET /api/admin/studies/{slug}/results",
    "GET /api/health",
}
"""The spec's operations at the time of writing: a new one is fuzzed too, none may vanish."""


def fuzz(strategy: Any, cookies: dict[str, str]) -> tuple[int, str | None]:
    """Send up to ``EXAMPLES`` cases drawn from ``strategy``: how many went out, and the first
    server error (None: there was none)."""
    sent = 0

    @given(case=strategy)
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        derandomize=True,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    def send(case: Any) -> None:
        nonlocal sent
        sent += 1
        case.call_and_validate(checks=[not_a_server_error], cookies=cookies)

    try:
        send()
    except Unsatisfiable:
        return 0, None
    except Exception as err:  # noqa: BLE001 - every failure is collected, then reported
        return sent, f"{type(err).__name__}: {str(err)[:600]}"
    return sent, None


def anchored(operation: Any, mode: GenerationMode, tokens: list[str]) -> Any:
    """Cases of ``operation`` on the fuzzed study, with one of the participants' tokens."""
    params = {p.name for p in operation.path_parameters}
    headers = {p.name.lower() for p in operation.headers}
    return st.sampled_from(tokens).flatmap(
        lambda token: operation.as_strategy(
            generation_mode=mode,
            path_parameters={"slug": SLUG} if "slug" in params else None,
            headers={"authorization": f"Bearer {token}"} if "authorization" in headers else None,
        )
    )


def test_no_operation_answers_with_a_server_error(api: Api) -> None:
    sent: dict[str, int] = {}
    errors: dict[str, str] = {}
    for result in api.schema.get_all_operations():
        operation = result.ok()
        label = operation.label
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            runs = [
                (operation.as_strategy(generation_mode=mode), {}),
                (anchored(operation, mode, api.tokens), {COOKIE: api.admin_cookie}),
            ]
            for strategy, cookies in runs:
                n, error = fuzz(strategy, cookies)
                sent[label] = sent.get(label, 0) + n
                if error is not None:
                    errors.setdefault(label, error)
    assert not errors, "\n\n".join(f"{label}: {error}" for label, error in errors.items())
    # Negative cases may not exist (no inputs, or only free strings), positive ones always do.
    assert set(sent) >= OPERATIONS
    assert all(n > 0 for n in sent.values())


HOSTILE_JOINS = [
    '{"language": "\\ud800e"}',  # a lone surrogate: no valid Unicode
    '{"language": "en", "external_id": "\\udfff"}',
    '{"language": "en", "external_id": "P\\u0000ID"}',  # NUL, which PostgreSQL refuses
    '{"language": "en", "external_id": 1' + "0" * 5000 + "}",  # too long for Python's int
    "[" * 50_000,
]
HOSTILE_ANSWERS = [
    '{"answers": {"\\ud800": "a"}}',
    '{"answers": {"age": "\\ud800"}}',
    '{"answers": {"age": "a\\u0000b"}}',
    '{"answers": {"age": NaN}}',
    '{"answers": {"age": Infinity}}',
    '{"answers": {"age": 1e400}}',
    '{"answers": {"age": ["x", "\\udc00"]}}',
    '{"answers": {"age": "' + "x" * 100_001 + '"}}',
]
"""Request bodies schemathesis does not write (its strings are valid Unicode, its numbers
finite), each of which made a participant route answer 500 or store what no database keeps."""


def _call(app: Any, method: str, url: str, body: str, token: str | None = None) -> Any:
    """One request with a raw ``body`` (lone surrogates kept); the response."""
    headers = {"content-type": "application/json"}
    if token:
        headers["authorization"] = f"Bearer {token}"

    async def go() -> Any:
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            content = body.encode("utf-8", "surrogatepass")
            return await client.request(method, url, content=content, headers=headers)

    return asyncio.run(go())


@pytest.mark.parametrize("body", HOSTILE_JOINS)
def test_a_hostile_join_is_refused_with_a_4xx_and_nobody_joins(app, body):
    def joined(session: Any) -> int:
        return session.scalar(select(func.count(Participant.id)))

    before = app.state.db.call(joined)
    r = _call(app, "POST", f"/api/studies/{SLUG}/participants", body)
    assert r.status_code in (400, 422), r.text
    assert r.json()["detail"]
    assert app.state.db.call(joined) == before


@pytest.mark.parametrize("body", HOSTILE_ANSWERS)
def test_hostile_answers_are_refused_with_422_and_not_stored(app, body):
    token = _join(app, 1)  # on the demographics page, which stores its answers

    def state(session: Any) -> tuple[int, int]:
        participant = session.scalar(
            select(Participant).where(Participant.token_hash == token_hash(token))
        )
        answers = session.scalar(
            select(func.count(QuestionnaireResponse.id)).where(
                QuestionnaireResponse.participant_id == participant.id
            )
        )
        return participant.progress, answers

    before = app.state.db.call(state)
    r = _call(app, "POST", "/api/participant/pages/1", body, token)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][:2] == ["body", "answers"]
    assert app.state.db.call(state) == before
