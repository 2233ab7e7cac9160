"""The README and the docs pages link only to files that exist, and the API reference lists every
public subpackage."""

from __future__ import annotations

import pkgutil
import re
from pathlib import Path

import pytest

import choicelfd

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)]
#: Result files written by the commands, included or linked by the pages, not pages themselves.
RESULTS = (DOCS / "figures", DOCS / "measurements")
PAGES = [p for p in PAGES if not any(r in p.parents for r in RESULTS)]


def _targets(text: str) -> list[str]:
    """Relative link and image targets of Markdown ``[..](x)`` and MyST ``{download}`` roles."""
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    targets += re.findall(r"\{download\}`[^`<]*<([^>]+)>`", text)
    targets += re.findall(r"```\{include\} (\S+)", text)
    return [t.split("#")[0] for t in targets if not re.match(r"[a-z]+:|#", t)]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_relative_links_resolve(page: Path) -> None:
    missing = [
        t for t in _targets(page.read_text(encoding="utf-8")) if not (page.parent / t).exists()
    ]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


def test_api_reference_lists_every_public_subpackage() -> None:
    listed = set(
        re.findall(r"^   (choicelfd[\w.]*)$", (DOCS / "api" / "index.md").read_text(), re.M)
    )
    packages = {
        f"choicelfd.{m.name}"
        for m in pkgutil.iter_modules(choicelfd.__path__)
        if m.ispkg and not m.name.startswith("_")
    }
    assert packages <= listed, f"docs/api/index.md misses {sorted(packages - listed)}"
    assert "choicelfd" in listed
