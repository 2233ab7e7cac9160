"""The Python examples of the README and the user guide run as written, and print what they say."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The pages whose ``python`` blocks are examples: the README and the user guide's pages.
PAGES = (ROOT / "README.md", ROOT / "docs" / "quickstart.md", ROOT / "docs" / "policies.md")
BLOCKS = [
    (page, i, block)
    for page in PAGES
    for i, block in enumerate(
        re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.S)
    )
]


def _expected(block: str) -> list[tuple[str, str]]:
    """(expression, value) pairs of lines written ``expr   # value``."""
    out = []
    for line in block.splitlines():
        m = re.match(r"^(\S[^#]*?)\s+#\s+(.+)$", line)
        if m:
            try:
                ast.literal_eval(m.group(2))
            except (ValueError, SyntaxError):
                continue
            out.append((m.group(1), m.group(2)))
    return out


@pytest.mark.parametrize(
    ("page", "index", "block"),
    BLOCKS,
    ids=[f"{page.stem}-block{i}" for page, i, _ in BLOCKS],
)
def test_example_runs_and_matches(page: Path, index: int, block: str) -> None:
    namespace: dict = {}
    exec(compile(block, f"{page}:python block {index}", "exec"), namespace)
    for expr, value in _expected(block):
        assert repr(eval(expr, namespace)) == repr(ast.literal_eval(value)), expr


@pytest.mark.parametrize("page", PAGES, ids=[p.stem for p in PAGES])
def test_page_has_examples(page: Path) -> None:
    assert any(p == page for p, _, _ in BLOCKS)


def test_your_own_task_shows_the_success_rule_choices_and_ones_own_policy() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("<!-- own-task:start -->") : text.index("<!-- own-task:end -->")]
    code = "".join(re.findall(r"```python\n(.*?)```", section, flags=re.S))
    for shown in ("success=", ".choices_", "options=None", "run_cba(task, ConfidencePolicy("):
        assert shown in code, shown
    assert len(re.findall(r"```python\n", section)) == 2  # both run in the test above
