"""The Python examples in the docs run as written; the README's each on its own, as a newcomer
pastes them, printing what their comments say."""

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
README = ROOT / "README.md"


def python_block_list(path: Path) -> list[str]:
    """The ```python blocks of a Markdown file, in order."""
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def python_blocks(path: Path) -> str:
    """All ```python blocks of a Markdown file, joined in order (they build on each other)."""
    return "\n".join(python_block_list(path))


@pytest.mark.parametrize("name", ["agents.md"])
def test_examples_run(name):
    from agents.registry import ALGORITHMS

    before = set(ALGORITHMS)
    try:
        exec(compile(python_blocks(DOCS / name), name, "exec"), {})
    finally:
        for added in set(ALGORITHMS) - before:
            del ALGORITHMS[added]


def printed_in_comments(block: str) -> list[str]:
    """What ``print(...)  # VALUE`` lines of ``block`` say they print."""
    return re.findall(r"^print\(.*\)\s+#\s*(\S+)$", block, flags=re.M)


README_BLOCKS = python_block_list(README)


def test_the_readme_has_its_examples():
    assert len(README_BLOCKS) == 3


@pytest.mark.parametrize("index", range(len(README_BLOCKS)))
def test_each_readme_example_runs_on_its_own(index):
    block = README_BLOCKS[index]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(block, f"README.md python block {index + 1}", "exec"), {})
    expected = printed_in_comments(block)
    if expected:
        assert [float(x) for x in out.getvalue().split()] == [float(x) for x in expected]


@pytest.mark.parametrize("extra", ["ray", "minari", "postgres"])
def test_the_readme_and_the_hints_install_an_extra_the_same_way(extra):
    from coachable.failures import install_hint

    command = f".venv/bin/pip install -e '.[{extra}]'"
    assert f"| `{extra}` | `{command}` |" in README.read_text()
    assert install_hint(extra).endswith(command)
