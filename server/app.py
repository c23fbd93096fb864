"""The study server as an ASGI app: ``create_app(settings)``.

Creating the app checks the database: the embedded SQLite file is created and migrated, any
other database must already be at the latest revision (``coachable db upgrade``), and an
empty database gets the demo study. Starting it (the lifespan) starts the worker processes,
the step writer and the live sessions' hub; stopping it stops them in reverse order.
"""

from __future__ import annotations

import gc
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request, Response, WebSocket
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError

from server.admin.monitor import local_figures
from server.admin.routes import router as admin_router
from server.db.engine import Database
from server.db.migrate import prepare
from server.evaluation.worker import EvaluationWorker
from server.limits import BodyLimit
from server.live.clock import ServerClock
from server.live.endpoint import live_endpoint
from server.live.hub import LiveHub
from server.live.presence import Presence
from server.live.workers import WorkerPool
from server.live.writer import StepWriter
from server.participants.check_routes import router as check_router
from server.participants.routes import router as participants_router
from server.security import SecurityMiddleware
from server.settings import Settings
from server.studies.routes import router as studies_router
from server.studies.service import seed_demo
from server.web import mount_web


def freeze_heap() -> None:
    """Exempt everything imported so far from garbage collection.

    torch, numpy and the rest leave a few hundred thousand long-lived objects; a full collection
    walks them all and stops the event loop for over 100 ms, which a participant sees as a
    stalled frame. Frozen, a collection only walks what the sessions allocate.
    """
    gc.collect()
    gc.freeze()


async def validation_error(request: Request, err: RequestValidationError) -> Response:
    """422 with the problems, ASCII-escaped: FastAPI's own answer quotes the input back and
    fails to encode text that is not valid Unicode (a lone surrogate in the JSON), a 500."""
    detail = json.dumps({"detail": jsonable_encoder(err.errors())}, ensure_ascii=True)
    return Response(detail, status_code=422, media_type="application/json")


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for ``settings``; raises ``SchemaNotCurrent`` if the database needs upgrading."""
    settings = settings or Settings()
    revision = prepare(settings.url, settings.embedded)
    db = Database(settings.url, settings.db_busy_timeout_s, settings.db_retries)
    if settings.seed_demo:
        db.call(seed_demo)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = WorkerPool(settings.workers)
        await pool.start()
        writer = StepWriter(db, settings.writer_interval)
        writer.start()
        evaluations = app.state.evaluations = EvaluationWorker(db, settings.evaluation_poll)
        await evaluations.start()
        hub = app.state.hub = LiveHub(settings, db, pool, writer, app.state.clock, evaluations.wake)
        # The heartbeat that shows this process's live sessions to the others on the database.
        presence = app.state.presence = Presence.of(
            settings, db, app.state.clock.now, lambda: local_figures(hub), lambda: hub.sessions
        )
        await presence.start()
        freeze_heap()
        try:
            yield
        finally:
            await presence.close()
            await app.state.hub.close()
            await writer.close()
            await pool.close()
            await app.state.evaluations.close()
            db.close()

    # /docs and /redoc load Swagger UI and ReDoc from a CDN: off unless asked for (api_docs).
    docs = settings.api_docs
    app = FastAPI(
        title="Coachable",
        version="0.1.0",
        lifespan=lifespan,
        docs_url="/docs" if docs else None,
        redoc_url="/redoc" if docs else None,
    )
    app.add_exception_handler(RequestValidationError, validation_error)
    app.state.settings = settings
    app.state.db = db
    app.state.clock = ServerClock()
    app.state.revision = revision
    app.include_router(studies_router)
    app.include_router(participants_router)
    app.include_router(check_router)
    app.include_router(admin_router)

    @app.get("/api/health", tags=["server"])
    async def health() -> dict[str, Any]:
        """The server is up; the schema revision it runs on."""
        return {"status": "ok", "schema": revision}

    @app.websocket("/ws/live")
    async def live(websocket: WebSocket) -> None:
        await live_endpoint(websocket, websocket.app.state.hub)

    mount_web(app)
    # Inside the security middleware, so that a 413 carries its headers too.
    app.add_middleware(
        BodyLimit, max_bytes=settings.max_body_bytes, timeout_s=settings.body_timeout_s
    )
    app.add_middleware(SecurityMiddleware, settings=settings)
    return app
