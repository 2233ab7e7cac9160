"""docs/console-api.md documents the console's API: every route of the app, every error code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest.importorskip("fastapi")

from starlette.routing import Mount

from choicelfd.web import app as web_app

PAGE = Path(__file__).resolve().parents[2] / "docs" / "console-api.md"
WEB = Path(web_app.__file__).parent


def _app_routes(page: str) -> set[tuple[str, str]]:
    def never() -> None:
        raise AssertionError("the console is not needed to list the routes")

    app = web_app.create_app(web_app._Starting(page, never))  # type: ignore[arg-type]
    out = set()
    for route in app.routes:
        if isinstance(route, Mount):
            out.add(("GET", f"{route.path}/{{file}}"))
            continue
        for method in getattr(route, "methods", ()):
            if method != "HEAD":
                out.add((method, route.path))
    return out


def _documented_routes() -> set[tuple[str, str]]:
    text = PAGE.read_text(encoding="utf-8")
    return set(re.findall(r"`(GET|POST|PUT|PATCH|DELETE) (/[^`\s]*)`", text))


def test_every_route_of_the_app_is_documented_and_every_documented_route_exists() -> None:
    served = _app_routes("index.html") | _app_routes("task.html")
    documented = _documented_routes()
    assert served - documented == set(), "routes the page does not document"
    assert documented - served == set(), "routes the page documents that the app does not have"


def test_each_consoles_routes_are_marked_as_its_own() -> None:
    rows = re.findall(
        r"^\| `(GET|POST) (/[^`]*)` \| (every|obstacle|task) \|",
        PAGE.read_text(encoding="utf-8"),
        re.M,
    )
    marked = {(m, p): who for m, p, who in rows}
    obstacle, task = _app_routes("index.html"), _app_routes("task.html")
    assert set(marked) == obstacle | task
    for route, who in marked.items():
        expected = (
            "every" if route in obstacle & task else "obstacle" if route in obstacle else "task"
        )
        assert who == expected, route


def test_every_error_code_the_console_answers_with_is_documented() -> None:
    source = "\n".join(p.read_text(encoding="utf-8") for p in sorted(WEB.glob("*.py")))
    raised = set(
        re.findall(r"(?:BadInput|OutOfTurn|ConsoleError|ConsoleStarting)\(\s*\"([a-z_]+)\"", source)
    )
    raised |= set(re.findall(r"(?:_error_response|error_body)\(\s*\d+,\s*\"([a-z_]+)\"", source))
    raised |= set(re.findall(r"\d{3}: \"([a-z_]+)\"", source))  # the HTTP statuses' own codes
    assert {"bad_origin", "bad_request", "unknown_action", "stale_request"} <= raised
    codes_table = PAGE.read_text(encoding="utf-8").split("## Errors", 1)[1]
    documented = set(re.findall(r"`([a-z_]+)`", codes_table))
    assert raised - documented == set()
