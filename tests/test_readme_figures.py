"""Every table of figures in the README has one source: a committed result file.

The study tables are generated from docs/figures/frontier_*.json by docs/tables.py; the Table I
tables are those ``choicelfd reproduce`` wrote into docs/figures/table1.md (the paper's method)
and docs/figures/library/table1.md (``--method library``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _tables_module():
    spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "docs" / "tables.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["methods", "ablations", "fidelity", "whole library"])
def test_study_tables_are_generated_from_the_committed_rows(name: str) -> None:
    table = _tables_module().tables()[name]
    assert table in README, f"README's {name} table differs from `python docs/tables.py`"


@pytest.mark.parametrize("path", ["docs/figures/table1.md", "docs/figures/library/table1.md"])
def test_table1_is_the_committed_run(path: str) -> None:
    text = (ROOT / path).read_text(encoding="utf-8")
    rows = _markdown_tables(text)[0]  # Table I (the fidelity table may follow)
    assert rows.count("\n") == 6  # header, rule, 2 rows per arm, the tests
    assert rows in README, f"README's Table I differs from {path}"


def _markdown_tables(text: str) -> list[str]:
    """The Markdown tables of ``text``, each as its lines joined by newlines."""
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append("\n".join(current))
            current = []
    if current:
        tables.append("\n".join(current))
    return tables


@pytest.mark.parametrize("domain", ["obstacle", "highway", "minigrid"])
def test_benchmark_tables_are_the_committed_run(domain: str) -> None:
    text = (ROOT / "docs" / "figures" / "benchmark" / domain / "benchmark.md").read_text(
        encoding="utf-8"
    )
    effort, tests = _markdown_tables(text)
    assert effort.count("\n") == 9  # header, rule, one row per method
    assert effort in README, f"README's {domain} benchmark table differs from its benchmark.md"
    assert tests in README, f"README's {domain} paired tests differ from its benchmark.md"
    teacher = next(line for line in text.splitlines() if line.startswith("Teacher's own"))
    assert teacher.split(": ")[1].rstrip(".") in README
