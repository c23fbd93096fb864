"""The Python examples in the docs run as written."""

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"


def python_blocks(path: Path) -> str:
    """All ```python blocks of a Markdown file, joined in order (they build on each other)."""
    return "\n".join(re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S))


@pytest.mark.parametrize("name", ["agents.md"])
def test_examples_run(name):
    from agents.registry import ALGORITHMS

    before = set(ALGORITHMS)
    try:
        exec(compile(python_blocks(DOCS / name), name, "exec"), {})
    finally:
        for added in set(ALGORITHMS) - before:
            del ALGORITHMS[added]
