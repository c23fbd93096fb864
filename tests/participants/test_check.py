"""The pre-session check over HTTP and its WebSocket, with a simulated page: a page that answers
at once passes and goes on to the demographics; one whose answers take longer than the study's
``max_rtt_ms`` is screened out, its figures stored, and its page becomes the screen-out."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import select

from server.admin.accounts import create_admin
from server.admin.design import SpecError, spec_from_toml, spec_to_toml
from server.db.models import CheckClaim, Participant
from server.export.tables import table_columns, tables_for_slug
from server.i18n import t
from server.participants.check import (
    CheckRecord,
    Paint,
    SentFrame,
    jitter,
    late_frames,
    percentile,
)
from server.participants.check_claim import claim_check, release_check
from server.participants.check_client import CheckVisit, take_check
from server.pilot.runner import PilotTarget, pilot_participant
from server.studies.service import create_study
from server.studies.spec import CheckSpec, StudySpec
from tests.admin.conftest import PASSWORD, USERNAME, log_in
from tests.server.conftest import LiveServer, fast_condition, start_server

CLOCK_AHEAD_MS = 5000.0
"""The simulated page's clock runs this far ahead of the server's."""
STEP_WAIT_MS = 50
LIMITS = {
    "enabled": True,
    "seconds": 1.0,
    "max_rtt_ms": 100.0,
    "max_jitter_ms": 60.0,
    "min_refresh_hz": 30.0,
    "max_late_frames_percent": 20.0,
}


@pytest.fixture(scope="module")
def db_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("check") / "coachable.db"


@pytest.fixture(scope="module")
def server(db_path: Path) -> Iterator[LiveServer]:
    running = start_server(db_path)
    for slug, check in (("checked", LIMITS), ("unchecked", {})):
        spec = StudySpec(
            slug=slug,
            name=slug,
            condition_order="fixed",
            conditions=[fast_condition(step_wait_ms=STEP_WAIT_MS)],
            screen_out_code="NOFIT42",
            check=check,
            evaluation={"episodes": 0},
        )
        running.db.call(create_study, spec)
    yield running
    running.stop()


def join_consented(server: LiveServer, slug: str) -> tuple[str, dict[str, Any]]:
    """A new participant who has consented (over the API): their token and state."""
    with httpx.Client(base_url=server.url, timeout=30) as client:
        r = client.post(f"/api/studies/{slug}/participants", json={"language": "en"})
        r.raise_for_status()
        token = r.json()["token"]
        headers = {"Authorization": f"Bearer {token}"}
        r = client.post(
            "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=headers
        )
        r.raise_for_status()
        return token, r.json()


def check(server: LiveServer, token: str, delay_s: float = 0.0) -> CheckVisit:
    """The check of ``token`` by a simulated page whose clock is 5 s ahead."""
    url = f"ws://127.0.0.1:{server.port}/ws/check"
    return asyncio.run(take_check(url, token, delay_s, clock_ahead_ms=CLOCK_AHEAD_MS))


def stored(server: LiveServer, token_of: str) -> Participant:
    from server.participants.service import participant_by_token

    def load(session: Any) -> Participant:
        found = participant_by_token(session, token_of)
        session.expunge(found)
        return found

    return server.db.call(load)


def page_html(server: LiveServer, slug: str, token: str) -> str:
    cookies = {f"coachable-{slug}": token}
    with httpx.Client(base_url=server.url, timeout=30, cookies=cookies) as client:
        r = client.get(f"/s/{slug}")
        r.raise_for_status()
        return r.text


def test_a_quick_page_passes_and_goes_on_to_the_demographics(server: LiveServer) -> None:
    token, state = join_consented(server, "checked")
    assert state["page"]["kind"] == "check"
    # consent, check, demographics, instructions, training, impression, done
    assert state["pages"] == 7
    html = page_html(server, "checked", token)
    assert 'src="/static/check.js"' in html and t("en", "check.title") in html
    # The page cannot be skipped through the API.
    with httpx.Client(base_url=server.url, timeout=30) as client:
        r = client.post(
            "/api/participant/pages/1",
            json={"answers": {}},
            headers={"Authorization": f"Bearer {token}"},
        )
    assert r.status_code == 409 and r.json()["detail"]["code"] == "not_a_form"

    seen = check(server, token)
    result = seen.result
    assert result is not None and result["type"] == "result", result
    assert result["passed"] is True and result["failed"] == []
    assert seen.welcome is not None and seen.welcome["frames"] == 20  # 1 s of 50 ms steps
    assert seen.frames == list(range(20))
    assert seen.pongs == 1

    participant = stored(server, token)
    record = CheckRecord.from_json(participant.pre_check)
    assert record.state == "passed" and participant.screened_out is None
    figures = record.figures
    assert figures is not None
    assert figures.frames_due == 20 and figures.frames_painted == 20
    assert figures.frames_late <= 2 and figures.late_percent <= 10
    assert figures.rtt_p50_ms is not None and figures.rtt_p50_ms < 100
    assert figures.pongs == figures.pings >= 15
    # The page's clock is 5 s ahead: the NTP midpoint finds it within the round trip.
    assert abs(figures.clock_offset_ms - CLOCK_AHEAD_MS) < 50
    assert figures.refresh_hz == 60.0
    assert record.limits.max_rtt_ms == 100.0 and record.limits.seconds == 1.0
    assert participant.progress == 2  # the demographics
    with httpx.Client(base_url=server.url, timeout=30) as client:
        me = client.get("/api/participant", headers={"Authorization": f"Bearer {token}"}).json()
    assert me["page"]["kind"] == "demographics"

    # Measured once: a second check of the same participant is refused.
    again = check(server, token).result
    assert again is not None and again["code"] == "not_checking"


def test_answers_slower_than_max_rtt_screen_the_participant_out(server: LiveServer) -> None:
    token, _ = join_consented(server, "checked")
    result = check(server, token, delay_s=0.15).result
    assert result is not None and result["passed"] is False and "rtt" in result["failed"], result
    assert result["figures"]["rtt_p50_ms"] >= 150

    participant = stored(server, token)
    record = CheckRecord.from_json(participant.pre_check)
    assert record.state == "failed" and "rtt" in record.failed
    assert record.figures is not None and record.figures.rtt_p50_ms >= 150
    assert record.figures.frames_due == 20
    assert participant.screened_out == "connection"
    assert participant.progress == 1  # still on the check page, which is now the screen-out

    html = page_html(server, "checked", token)
    assert 'data-testid="screened-out"' in html and 'data-testid="check-failed"' in html
    value = f"{record.figures.rtt_p50_ms:.0f}"
    assert t("en", "check.failed_rtt", value=value, limit="100") in html
    assert "NOFIT42" in html  # the study's screen-out code
    with httpx.Client(base_url=server.url, timeout=30) as client:
        r = client.post(
            "/api/participant/pages/1",
            json={"answers": {}},
            headers={"Authorization": f"Bearer {token}"},
        )
    assert r.status_code == 409


def test_a_study_without_check_has_no_check_page(server: LiveServer) -> None:
    token, state = join_consented(server, "unchecked")
    assert state["page"]["kind"] == "demographics" and state["pages"] == 6
    assert stored(server, token).pre_check is None
    html = page_html(server, "unchecked", token)
    assert "check.js" not in html


def test_a_page_that_is_not_on_the_check_page_is_refused(server: LiveServer) -> None:
    token, _ = join_consented(server, "unchecked")
    assert check(server, token).result == {
        "type": "error",
        "code": "not_checking",
        "message": "the participant is on the demographics page",
    }


def test_the_figures_by_hand() -> None:
    assert percentile([10.0, 20.0, 30.0, 40.0], 50) == 25.0
    assert percentile([10.0, 20.0, 30.0, 40.0], 95) == pytest.approx(38.5)
    assert jitter([10.0, 14.0, 11.0]) == 3.5  # (4 + 3) / 2
    assert jitter([10.0]) is None
    # Frames due every 0.1 s; the page's clock 2 s ahead. Paints 0.03 s after due (the steady
    # delay), one 0.2 s after (late: 0.17 s beyond the steady delay, more than a step), one
    # never, and one reported before its frame was sent (impossible: not painted).
    frames = [SentFrame(k, 10.0 + 0.1 * k, 10.0 + 0.1 * k + 0.001) for k in range(5)]
    paints = {
        0: Paint(12.03, 10.2),
        1: Paint(12.13, 10.3),
        2: Paint(12.4, 10.5),
        4: Paint(11.0, 10.6),
    }
    assert late_frames(frames, paints, 2.0, 0.1, tolerance=0.5) == (3, 1)


def test_the_figures_are_on_the_dashboard_and_in_the_export(server: LiveServer) -> None:
    token, _ = join_consented(server, "checked")
    check(server, token, delay_s=0.15)
    participant = stored(server, token)
    figures = CheckRecord.from_json(participant.pre_check).figures
    assert figures is not None

    tables = server.db.call(tables_for_slug, "checked")
    row = next(r for r in tables["pre_session_checks"] if r["participant_id"] == participant.id)
    assert row["state"] == "failed" and row["passed"] is False and "rtt" in row["failed"]
    assert row["rtt_p50_ms"] == figures.rtt_p50_ms and row["frames_due"] == 20
    assert row["limit_max_rtt_ms"] == 100.0 and row["limit_seconds"] == 1.0
    assert isinstance(row["t_measured_unix"], float)
    assert abs(row["t_measured_unix"] - time.time()) < 60
    assert table_columns("pre_session_checks", []) == list(row)
    assert tables_for_slug_has_no_checks(server)

    server.db.call(create_admin, USERNAME, PASSWORD)
    with httpx.Client(base_url=server.url, timeout=30) as client:
        assert log_in(client).status_code == 303
        html = client.get(f"/admin/participants/{participant.id}").text
        detail = client.get(f"/api/admin/participants/{participant.id}").json()
    assert "Pre-session check" in html
    assert f"RTT p50 {figures.rtt_p50_ms:.1f} ms" in html and "(rtt" in html
    assert detail["check"]["figures"]["rtt_p50_ms"] == figures.rtt_p50_ms


def tables_for_slug_has_no_checks(server: LiveServer) -> bool:
    """A study without the check exports an empty table of checks."""
    return server.db.call(tables_for_slug, "unchecked")["pre_session_checks"] == []


def test_the_study_file_section_round_trips_and_names_a_wrong_field() -> None:
    text = """
slug = "s"
name = "S"

[check]
enabled = true
max_rtt_ms = 150
seconds = 2

[[conditions]]
name = "Advice"
env = "mountain_car"
algorithm = "advice"
interaction = "advice"
"""
    spec = spec_from_toml(text)
    assert spec.check.enabled and spec.check.max_rtt_ms == 150 and spec.check.seconds == 2
    assert spec.check.min_refresh_hz == 50  # the default
    assert spec_from_toml(spec_to_toml(spec)) == spec
    unchecked = spec.model_copy(update={"check": CheckSpec()})
    assert "check" not in spec_to_toml(unchecked)  # a study without it reads as before
    with pytest.raises(SpecError) as refused:
        spec_from_toml(text.replace("max_rtt_ms = 150", "max_rtt = 150"))
    assert "check.max_rtt" in str(refused.value)


def test_a_pilot_takes_the_check_and_the_rest_of_the_study(server: LiveServer) -> None:
    target = PilotTarget(server.url, server.db.run)
    code = asyncio.run(pilot_participant(target, "checked", "oracle", seed=1))

    def load(session: Any) -> Participant:
        found = session.scalar(select(Participant).where(Participant.code == code))
        session.expunge(found)
        return found

    participant = server.db.call(load)
    assert participant.pilot and participant.finished_at is not None
    record = CheckRecord.from_json(participant.pre_check)
    assert record.state == "passed" and record.figures is not None
    assert record.figures.frames_painted == 20 and record.figures.refresh_hz == 60.0
    assert record.figures.page_rtt_p50_ms is not None


def test_a_second_page_of_a_participant_being_checked_is_refused_by_any_process(
    server: LiveServer, db_path: Path
) -> None:
    # A second server on the same database: behind a proxy, a participant's second tab may
    # reach either process (the check needs nothing of the live sessions: none are started).
    other = start_server(db_path, lifespan="off")
    try:
        token, _ = join_consented(server, "checked")
        here = f"ws://127.0.0.1:{server.port}/ws/check"
        there = f"ws://127.0.0.1:{other.port}/ws/check"

        async def pages() -> tuple[CheckVisit, CheckVisit, CheckVisit]:
            first = asyncio.create_task(take_check(here, token))
            await asyncio.sleep(0.5)  # the first page is being pinged
            second, third = await asyncio.gather(take_check(there, token), take_check(here, token))
            return await first, second, third

        first, second, third = asyncio.run(pages())
        assert second.result is not None and second.result["code"] == "check_running"
        assert third.result is not None and third.result["code"] == "check_running"
        assert first.result is not None and first.result["passed"] is True
        # The check is decided and its claim released: the other process now says so.
        later = asyncio.run(take_check(there, token))
        assert later.result is not None and later.result["code"] == "not_checking"
        assert not server.db.call(lambda s: s.get(CheckClaim, stored(server, token).id))
    finally:
        other.stop()


def test_a_claim_lapses_and_only_its_holder_releases_it(server: LiveServer) -> None:
    token, _ = join_consented(server, "checked")
    pid = stored(server, token).id
    db = server.db
    assert db.call(claim_check, pid, "first", 100.0, 10.0)
    assert not db.call(claim_check, pid, "second", 109.0, 10.0)
    db.call(release_check, pid, "second")  # not the holder: nothing changes
    assert not db.call(claim_check, pid, "second", 109.5, 10.0)
    # A process killed mid-check never releases: its claim lapses after the time it took.
    assert db.call(claim_check, pid, "second", 110.5, 10.0)
    db.call(release_check, pid, "second")
    assert db.call(claim_check, pid, "third", 111.0, 10.0)
    db.call(release_check, pid, "third")
