"""The README's Python examples run as written, and print what the README says they print."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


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


@pytest.mark.parametrize("block", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs_and_matches(block):
    namespace: dict = {}
    exec(compile(block, str(README), "exec"), namespace)
    for expr, value in _expected(block):
        assert repr(eval(expr, namespace)) == repr(ast.literal_eval(value)), expr


def test_readme_has_examples():
    assert len(BLOCKS) >= 2


def test_your_own_task_shows_the_success_rule_choices_and_ones_own_policy():
    text = README.read_text(encoding="utf-8")
    section = text[text.index("### Your own task") : text.index("### The command line")]
    code = "".join(re.findall(r"```python\n(.*?)```", section, flags=re.S))
    for shown in ("success=", ".choices_", "options=None", "run_cba(task, ConfidencePolicy("):
        assert shown in code, shown
    assert len(re.findall(r"```python\n", section)) == 2  # both run in the test above
