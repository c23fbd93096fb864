"""The server's settings: environment variables (``COACHABLE_*``, ``DATABASE_URL``), ``.env``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

from pydantic import AliasChoices, Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Everything a deployment may change; the defaults run a lab machine."""

    model_config = SettingsConfigDict(env_prefix="COACHABLE_", env_file=".env", extra="ignore")

    database_url: str | None = Field(
        default=None, validation_alias=AliasChoices("DATABASE_URL", "COACHABLE_DATABASE_URL")
    )
    """Another database (e.g. PostgreSQL); None uses the embedded SQLite file ``db_path``."""
    db_path: Path = Path("coachable.db")
    """The embedded default: a SQLite file, created and migrated on first start."""
    db_busy_timeout_s: float = Field(default=10.0, gt=0)
    """Seconds SQLite waits for a lock another process holds before a write fails as busy."""
    db_retries: int = Field(default=2, ge=0)
    """Times a transaction rolled back by a lock or a conflict is run again (with backoff)."""
    host: str = "127.0.0.1"
    port: int = 8000
    public_url: str | None = None
    """The address participants use (behind a proxy); default ``http://host:port``. The study
    links and the pages' WebSocket origin are built from it, never from a request's ``Host``."""
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1)
    """Worker processes for env stepping, learning and frames (default: one per core)."""
    frame_pipeline: Literal["palette", "baseline"] = "palette"
    """``palette``: the env's index image as a fast palette PNG; ``baseline``: gymnasium's
    ``render()`` and Pillow's PNG encoder at default settings (kept for the benchmark)."""
    grace_period: float = Field(default=120.0, ge=0)
    """Seconds a disconnected session keeps its agent in memory, waiting for the page to return."""
    writer_interval: float = Field(default=0.5, gt=0, le=1.0)
    """Seconds between two batch writes of steps (at most one second)."""
    evaluation_poll: float = Field(default=30.0, gt=0)
    """Seconds between two looks for pending evaluations queued by another server process on the
    same database (this process's own run ends and retries start their evaluation at once)."""
    ping_interval: float = Field(default=1.0, gt=0)
    """Seconds between two clock-sync pings on a live connection."""
    ping_burst: int = Field(default=8, ge=1)
    """Pings sent in quick succession when a page connects, before the first frame."""
    hello_timeout: float = Field(default=10.0, gt=0)
    """Seconds a new WebSocket has to send its hello."""
    ws_max_size: int = 65536
    """Largest message a browser may send, in bytes (larger: the socket is closed with 1009)."""
    ws_keepalive: float = Field(default=5.0, gt=0)
    """Seconds between two WebSocket pings (answered by the browser itself, even in a background
    tab); a page that has not answered one this long after it was sent is gone, though no close
    came (a network that went silent, a frozen page), and its session pauses."""
    ws_compression: bool = False
    """Compress WebSocket messages (permessage-deflate) when the browser offers it. Off: the
    frames are PNGs already, and deflating them again took 17-20 % of the event loop's time at
    40-50 sessions for 7 % fewer bytes on Mountain Car (docs/performance.md)."""
    ws_event_rate: float = Field(default=30.0, gt=0)
    """Events (feedback, advice, veto, reset, finish) per second a page may send, sustained.
    A person presses a few keys a second at most and the page ignores a held key's repeats, so
    only a script or a broken page goes faster; its excess events are refused (``rate_limited``)."""
    ws_event_burst: int = Field(default=60, ge=1)
    """Events a page may send at once before the sustained rate applies (the bucket's size)."""
    ws_abuse_limit: int = Field(default=120, ge=1)
    """Refused messages a page may pile up (they drain at ``ws_event_rate`` per second) before
    its socket is closed with 1008, "too many refused messages": a flood costs the server no
    more than this many answers per connection."""
    ws_time_tolerance: float = Field(default=1.0, ge=0)
    """Seconds by which an event's or a paint's time, mapped onto the server's clock, may lie
    after its arrival or before its frame was sent (the clock estimate's error) before it is
    refused as ``bad_time``."""
    seed_demo: bool = True
    """Create the demo study when the database holds no study."""
    behind_tls: bool = False
    """The server is reached over HTTPS (directly or through a proxy): cookies get ``Secure``."""
    admin_session_hours: float = Field(default=12.0, gt=0)
    """Hours a dashboard login lasts."""
    login_attempts: int = Field(default=5, ge=1)
    """Failed dashboard logins allowed per address, and per account, within ``login_window_s``
    (counted in the database, shared by every server process)."""
    login_window_s: float = Field(default=300.0, gt=0)
    """Seconds over which failed logins are counted."""
    login_hash_threads: int = Field(default=2, ge=1)
    """Threads that hash dashboard passwords (argon2), apart from the database thread."""
    login_hash_queue: int = Field(default=8, ge=0)
    """Logins that may wait for a hashing thread; more at once are refused at once (429)."""
    api_docs: bool = False
    """Serve FastAPI's interactive API documentation at ``/docs`` and ``/redoc``; its pages load
    their scripts from a CDN (blank on a machine without internet access). The schema,
    ``/openapi.json``, is served either way."""
    joins_per_address: int = Field(default=5, ge=1)
    """Participants one client address may create within ``join_window_s`` (each of a lab's
    computers has its own address); a script that joins faster is answered 429."""
    joins_per_study: int = Field(default=60, ge=1)
    """Participants all addresses together may create in one study within ``join_window_s``."""
    join_window_s: float = Field(default=60.0, gt=0)
    """Seconds over which joins are counted."""
    attention_idle_s: float = Field(default=10.0, gt=0)
    """Seconds without any input after which the training page reports an idle span."""
    max_body_bytes: int = Field(default=1_048_576, ge=1024)
    """Largest request body, in bytes, on every route: a larger one is answered 413 before any
    route reads it (a page's answers are at most 200 000 characters)."""
    max_header_bytes: int = Field(default=16_384, ge=1024)
    """Largest request line and headers together, in bytes (h11's limit; larger: 400, closed)."""
    body_timeout_s: float = Field(default=30.0, gt=0)
    """Seconds a request body has to arrive in full once its headers have (larger: 408)."""
    header_timeout_s: float = Field(default=10.0, gt=0)
    """Seconds a connection has to send a complete request line and headers, from when it
    opens or its previous response ended; a slower one is closed (slowloris)."""
    keep_alive_s: float = Field(default=5.0, gt=0)
    """Seconds an idle keep-alive connection stays open between two requests."""
    max_connections: int = Field(default=1000, ge=1)
    """Open connections and WebSockets at most; more are answered 503 at once. Each live
    session holds one WebSocket, so this is far above what a machine trains at once."""
    internal_url: str | None = None
    """Where the other server processes on the database reach this one (the live view's
    relay), e.g. ``http://10.0.0.5:8001``; default ``http://host:port`` (loopback when the
    process listens on every interface)."""
    internal_secret: SecretStr | None = Field(default=None, min_length=32)
    """A secret shared by every server process on one database (32 characters or more): it
    signs the short-lived tokens with which one process opens another's live view. None: a
    live view shows the sessions of its own process only."""
    presence_interval_s: float = Field(default=1.0, gt=0, le=5.0)
    """Seconds between two heartbeats of this process and its live sessions in the database."""
    presence_stale_s: float = Field(default=5.0, gt=0)
    """Seconds after its last heartbeat at which another process counts as gone (killed)."""
    significance_level: float = Field(default=0.01, gt=0, lt=1)
    """The level of the results' Wilcoxon tests (thesis 5.3.1: 0.01)."""
    confidence_level: float = Field(default=0.8, gt=0, lt=1)
    """The default confidence of the learning curves' bands (thesis 5.3.1: 80 %)."""

    @property
    def embedded(self) -> bool:
        """True when the database is the embedded SQLite file (migrated automatically)."""
        return self.database_url is None

    @property
    def url(self) -> str:
        """The SQLAlchemy URL of the database in use."""
        if self.database_url is not None:
            return self.database_url
        return f"sqlite:///{self.db_path.expanduser().resolve()}"

    @property
    def base_url(self) -> str:
        """Where participants reach the server."""
        if self.public_url:
            return self.public_url.rstrip("/")
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}"

    @property
    def websocket_options(self) -> dict[str, Any]:
        """uvicorn's WebSocket settings: message size, the keep-alive that finds silent pages,
        compression."""
        return {
            # The server refuses messages over ws_max_size itself, with a closing handshake;
            # the WebSocket layer cuts only what is far beyond (server/live/connection.py).
            "ws_max_size": 16 * self.ws_max_size,
            "ws_ping_interval": self.ws_keepalive,
            "ws_ping_timeout": self.ws_keepalive,
            "ws_per_message_deflate": self.ws_compression,
        }
