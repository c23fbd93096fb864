"""The participant pages' entry: the study list, ``/s/{slug}`` and ``/static``, from ``web/``.

The pages of the flow are ``server.participants.pages``, rendered from ``web/templates``; their
scripts and styles are ``web/static``.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, Response
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from jinja2 import Environment, select_autoescape

from server.deps import DbDep, SettingsDep
from server.participants.pages import router as pages_router
from server.studies.service import describe_study, list_studies

WEB = Path(__file__).resolve().parents[1] / "web"

_PLAIN = Environment(autoescape=select_autoescape(default=True)).from_string(
    """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title></head>
<body>
<h1>{{ title }}</h1>
{% for study in studies %}
<section>
  <h2><a href="{{ study.link }}">{{ study.name }}</a></h2>
  {% set d = study.description %}<p>{{ d if d is string else d.values()|first }}</p>
  <ul>
  {% for c in study.conditions %}
    <li>{{ c.name }}: {{ c.env }}, {{ c.algorithm }}, {{ c.interaction }};
        {{ c.runs }} runs of {{ c.episodes_per_run }} episodes, {{ c.step_wait_ms }} ms steps</li>
  {% endfor %}
  </ul>
</section>
{% endfor %}
</body></html>
"""
)


def mount_web(app: FastAPI) -> None:
    """Add the study link, the study list and the static files to ``app``."""
    if (WEB / "static").is_dir():
        app.mount("/static", StaticFiles(directory=WEB / "static"), name="static")

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    async def index(db: DbDep, settings: SettingsDep) -> Response:
        studies = [
            describe_study(s, settings.base_url) for s in await db.run(list_studies) if s.is_open
        ]
        return HTMLResponse(_PLAIN.render(title="Coachable studies", studies=studies))

    app.include_router(pages_router)
    answer_head(app)


def answer_head(app: FastAPI) -> None:
    """Let every route that answers GET answer HEAD too (a link checker's or a proxy's probe
    is not a 405); called last, once every router is in."""
    routes = list(app.routes)
    while routes:
        route = routes.pop()
        if isinstance(route, APIRoute) and "GET" in route.methods:
            route.methods.add("HEAD")
        included = getattr(route, "original_router", None)  # an included router's own routes
        if included is not None:
            routes.extend(included.routes)
