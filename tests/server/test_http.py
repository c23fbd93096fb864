"""HTTP routes against the ASGI app: studies, joining, the pages of a participant's flow."""

from __future__ import annotations

import asyncio
import string

import httpx
import pytest

from server.app import create_app
from server.participants.service import CODE_ALPHABET
from server.settings import Settings
from tests.database import database_settings


@pytest.fixture
def app(tmp_path):
    made = create_app(Settings(**database_settings(tmp_path / "coachable.db"), port=8123))
    yield made
    made.state.db.close()


def call(app, method: str, url: str, **kwargs) -> httpx.Response:
    async def go():
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return await client.request(method, url, **kwargs)

    return asyncio.run(go())


def test_an_empty_database_gets_the_demo_study(app):
    studies = call(app, "GET", "/api/studies").json()
    assert [s["slug"] for s in studies] == ["mountain-car-2"]
    (demo,) = studies
    assert demo["link"] == "http://127.0.0.1:8123/s/mountain-car-2"
    assert demo["condition_order"] == "random"
    advice, tamer = demo["conditions"]
    assert (advice["algorithm"], advice["kinds"]) == ("advice", ["advice"])
    assert (tamer["algorithm"], tamer["kinds"]) == ("tamer", ["feedback"])
    for c in (advice, tamer):
        assert (c["env"], c["runs"], c["episodes_per_run"], c["step_wait_ms"]) == (
            "mountain_car",
            3,
            7,
            68,
        )
        assert c["familiarization"] and c["resettable"] and c["stoppable"]
        assert c["countdown_s"] == 5.0 and c["interaction_limit"] is None
    assert advice["hyperparameters"] == {"a": {"alpha": 0.05}}
    assert tamer["hyperparameters"]["credit"] == {
        "rule": "uniform",
        "min_react": 0.2,
        "max_react": 0.9,
    }
    # The participant's page in either language: the template's title and description for
    # participants, not the researcher's name of the study nor the conditions.
    for lang, title, description in (
        ("en", "Teaching a car to drive up a hill", "You will watch a small car that learns"),
        ("de", "Einem Auto beibringen, einen Berg hinaufzufahren", "Sie sehen einem kleinen Auto"),
    ):
        page = call(app, "GET", "/s/mountain-car-2", headers={"Accept-Language": lang})
        assert page.status_code == 200 and title in page.text and description in page.text
        assert "Mountain Car (2)" not in page.text and "A study on teaching" not in page.text
        assert "Advice" not in page.text and "TAMER" not in page.text
    assert call(app, "GET", "/s/no-such-study").status_code == 404
    assert call(app, "GET", "/api/health").json()["status"] == "ok"


def test_a_participant_goes_through_the_pages_once_in_order(app):
    joined = call(
        app,
        "POST",
        "/api/studies/mountain-car-2/participants",
        json={"language": "de", "external_id": "prolific-123"},
    )
    assert joined.status_code == 201
    body = joined.json()
    assert len(body["token"]) >= 43  # 32 random bytes, URL-safe base64
    assert len(body["code"]) == 8 and set(body["code"]) <= set(CODE_ALPHABET)
    assert sorted(body["condition_order"]) == [0, 1]
    assert body["page"] == {"index": 0, "kind": "consent", "condition": None}
    auth = {"Authorization": f"Bearer {body['token']}"}

    refused = call(app, "POST", "/api/participant/pages/0", json={"answers": {}}, headers=auth)
    assert refused.status_code == 409 and refused.json()["detail"]["code"] == "no_consent"
    ok = call(
        app, "POST", "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=auth
    )
    assert ok.json()["page"]["kind"] == "demographics"
    again = call(
        app, "POST", "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=auth
    )
    assert again.status_code == 409 and again.json()["detail"]["code"] == "wrong_page"
    demographics = {
        "gender": "female",
        "age": "21_29",
        "education": "bachelor",
        "rl_familiarity": "heard",
    }
    assert call(
        app, "POST", "/api/participant/pages/1", json={"answers": demographics}, headers=auth
    ).json()["page"] == {
        "index": 2,
        "kind": "instructions",
        "condition": body["condition_order"][0],
    }
    training = call(app, "POST", "/api/participant/pages/2", json={"answers": {}}, headers=auth)
    assert training.json()["page"]["kind"] == "training"
    form = call(app, "POST", "/api/participant/pages/3", json={"answers": {}}, headers=auth)
    assert form.status_code == 409 and form.json()["detail"]["code"] == "not_a_form"
    assert call(app, "GET", "/api/participant", headers=auth).json()["progress"] == 3


def test_requests_without_a_valid_token_or_body_are_refused(app):
    assert call(app, "GET", "/api/participant").status_code == 401
    forged = {"Authorization": "Bearer " + "A" * 43}
    assert call(app, "GET", "/api/participant", headers=forged).status_code == 401
    token = call(app, "POST", "/api/studies/mountain-car-2/participants", json={}).json()["token"]
    auth = {"Authorization": f"Bearer {token}"}
    bad = call(app, "POST", "/api/participant/pages/0", json={"answers": "yes"}, headers=auth)
    assert bad.status_code == 422
    assert call(app, "POST", "/api/studies/none/participants", json={}).status_code == 404
    wrong = call(app, "POST", "/api/studies/mountain-car-2/participants", json={"language": "fr"})
    assert wrong.status_code == 409 and wrong.json()["detail"]["code"] == "bad_language"


def test_tokens_are_distinct(app):
    tokens = {
        call(app, "POST", "/api/studies/mountain-car-2/participants", json={}).json()["token"]
        for _ in range(5)
    }
    assert len(tokens) == 5
    assert all(set(t) <= set(string.ascii_letters + string.digits + "-_") for t in tokens)
