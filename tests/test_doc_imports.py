"""Every import the README and the docs show works: each name they import, or name in full."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

_FROM = re.compile(r"(?:^|`)\s*from\s+(choicelfd[\w.]*)\s+import\s+(\([^)]*\)|[^\n#`]+)", re.M)
_IMPORT = re.compile(r"^\s*import\s+(choicelfd[\w.]*)", re.M)
_DOTTED = re.compile(r"`(choicelfd(?:\.\w+)+)")


def _names() -> set[str]:
    """``module:name`` for each ``from module import name``, and ``dotted`` for the rest."""
    found: set[str] = set()
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for module, names in _FROM.findall(text):
            for name in names.strip("()").replace("\n", " ").split(","):
                name = name.split(" as ")[0].strip()
                if name:
                    found.add(f"{module}:{name}")
        found.update(_IMPORT.findall(text))
        found.update(_DOTTED.findall(text))
    return found


def _resolve(ref: str) -> object:
    """Import ``module:name``, or the longest importable prefix of a dotted name, then its
    attributes."""
    if ":" in ref:
        module, name = ref.split(":")
        return getattr(importlib.import_module(module), name)
    parts = ref.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(ref)


NAMES = sorted(_names())


def test_the_docs_name_imports():
    assert "choicelfd.tasks:run_cba" in NAMES


@pytest.mark.parametrize("ref", NAMES)
def test_every_name_the_docs_import_exists(ref):
    assert _resolve(ref) is not None


def test_the_repositorys_tasks_are_reachable_from_choicelfd_tasks():
    import choicelfd.tasks as tasks

    for name in ("obstacle_task", "highway_task", "minigrid_task", "GridAction", "DriveAction"):
        assert name in tasks.__all__ and callable(getattr(tasks, name)), name
