"""The live server's shape: small files, no import cycle, one set of error codes."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from agents.refusal import Refusal
from server.live.protocol import Closing, ErrorCode, ErrorMessage, Fatal

ROOT = Path(__file__).resolve().parents[2]
LIVE = ROOT / "server" / "live"
MAX_LINES = 400


def imports_of(path: Path) -> set[str]:
    """The ``server.live`` modules a file imports, at run time or for type checking."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == "server.live":
                found.update(f"server.live.{a.name}" for a in node.names)
            elif node.module.startswith("server.live."):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("server.live."))
    return found


def test_no_file_of_the_live_server_is_over_400_lines():
    sizes = {p.name: len(p.read_text().splitlines()) for p in LIVE.glob("*.py")}
    assert {name: n for name, n in sizes.items() if n > MAX_LINES} == {}


def test_the_live_modules_import_each_other_without_a_cycle():
    graph = {f"server.live.{p.stem}": imports_of(p) for p in LIVE.glob("*.py")}
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        for child in sorted(graph.get(module, ())):
            if child in path:
                cycles.append(path[path.index(child) :] + [child])
            elif child in graph:
                visit(child, [*path, child])

    for module in sorted(graph):
        visit(module, [module])
    assert cycles == []


def test_the_page_stops_on_exactly_the_fatal_codes():
    script = (ROOT / "web" / "static" / "training.js").read_text()
    listed = re.search(r"const FATAL = new Set\(\[(.*?)\]\);", script, re.S).group(1)
    assert set(re.findall(r'"(\w+)"', listed)) == {code.value for code in Fatal}


def test_every_code_the_server_sends_has_a_message_in_both_languages():
    codes = {c.value for enum in (Refusal, Fatal, Closing) for c in enum}
    for language in ("en", "de"):
        messages = tomllib.loads((ROOT / "web" / "i18n" / f"{language}.toml").read_text())
        assert codes - set(messages["errors"]) == set(), language


def test_an_error_message_takes_only_a_known_code():
    assert ErrorMessage(code=Refusal.DUPLICATE, message="m").code == "duplicate"
    assert ErrorMessage(code=Fatal.REPLACED, message="m").model_dump()["code"] == "replaced"
    try:
        ErrorMessage(code="no_such_code", message="m")
    except ValueError:
        pass
    else:
        raise AssertionError("an unknown code was taken")
    assert set(ErrorCode.__args__) == {Refusal, Fatal, Closing}


def test_the_servers_process_imports_no_learner_statistics_or_charts():
    # The event loop never trains, tests or draws: torch, scipy and matplotlib load where
    # they are used (the workers, the results page).
    code = (
        "import sys, server.app, server.live.endpoint;"
        "print(sorted(m for m in ('torch', 'scipy', 'matplotlib') if m in sys.modules))"
    )
    loaded = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert loaded.stdout.strip() == "[]"
