"""A condition's playout setting, from the study file to the page's welcome."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest
from pydantic import ValidationError
from websockets.asyncio.client import connect

from tests.server.conftest import add_study, fast_condition, join_training


async def welcome_of(ws_url: str, token: str) -> dict:
    """The welcome a page gets for ``token``."""
    async with connect(ws_url) as ws:
        await ws.send(json.dumps({"type": "hello", "token": token, "resume": False}))
        while True:
            message = await ws.recv()
            if isinstance(message, str) and json.loads(message)["type"] == "welcome":
                return json.loads(message)


@pytest.mark.parametrize(
    ("fields", "listed", "max_ms"),
    [
        ({}, ("adaptive", None), 25),  # adaptive by default, at most one step wait (25 ms)
        ({"playout_max_ms": 10}, ("adaptive", 10), 10),
        ({"playout": "off", "playout_max_ms": 10}, ("off", 10), None),  # off: no buffer
    ],
)
def test_the_welcome_carries_the_longest_playout_delay(live_server, fields, listed, max_ms):
    slug = f"playout-{fields.get('playout', 'adaptive')}-{fields.get('playout_max_ms', 'step')}"
    add_study(live_server.db, slug, fast_condition(step_wait_ms=25, countdown_s=30.0, **fields))
    (condition,) = httpx.get(f"{live_server.url}/api/studies/{slug}").json()["conditions"]
    assert (condition["playout"], condition["playout_max_ms"]) == listed
    token = join_training(live_server.url, slug)
    welcome = asyncio.run(welcome_of(live_server.ws_url, token))
    assert welcome["playout_max_ms"] == max_ms


@pytest.mark.parametrize(
    ("fields", "field"),
    [({"playout": "smooth"}, "playout"), ({"playout_max_ms": -1}, "playout_max_ms")],
)
def test_a_playout_the_page_does_not_have_is_refused_by_name(fields, field):
    with pytest.raises(ValidationError) as refused:
        fast_condition(**fields)
    assert refused.value.errors()[0]["loc"][0] == field
