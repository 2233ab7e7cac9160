"""The quick start's two commands install and run what the README says they do."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXTRAS = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"][
    "optional-dependencies"
]
MAKEFILE = (ROOT / "Makefile").read_text(encoding="utf-8")


def _names(requirements: list[str]) -> set[str]:
    return {re.split(r"[\[<>=~! ]", r, maxsplit=1)[0].lower() for r in requirements}


def _recipe(target: str) -> str:
    """The commands of a Makefile target (its tab-indented lines, continuations joined)."""
    m = re.search(rf"^{re.escape(target)}:.*\n((?:\t.*\n)+)", MAKEFILE, flags=re.M)
    assert m, f"no target {target!r} in the Makefile"
    return m.group(1).replace("\\\n", " ")


def test_make_test_runs_the_suite_in_worker_processes_with_one_blas_thread_each():
    assert "pytest-xdist" in _names(EXTRAS["dev"])
    recipe = _recipe("test")
    assert re.search(r"pytest .*-n ", recipe), recipe
    assert "OPENBLAS_NUM_THREADS=1" in recipe and "OMP_NUM_THREADS=1" in recipe
