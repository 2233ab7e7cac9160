"""The console of a task in a real browser (headless Chromium): buttons, keys and frames."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from web_helpers import CHROMIUM, CHROMIUM_ARGS, LiveServer

pytestmark = [pytest.mark.browser, pytest.mark.filterwarnings("ignore::UserWarning")]

if not os.access(CHROMIUM, os.X_OK):
    pytest.skip(
        f"{CHROMIUM} is missing (Debian: apt-get install chromium)", allow_module_level=True
    )
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is missing")
pytest.importorskip("minigrid")
pytest.importorskip("uvicorn")


@pytest.fixture
def grid_console(session_path: Path) -> Iterator[LiveServer]:
    from choicelfd.web import TaskConsole, open_console

    console = open_console(session_path, domain="minigrid-empty", seed=0)
    assert isinstance(console, TaskConsole)
    with LiveServer(console) as server:
        yield server
    console.close()
    console.store.close()


def _after(page: Any, path: str, do: Any) -> None:
    """Do something and wait until the page has its answer from ``path`` and has drawn it."""
    with page.expect_response(lambda r: r.url.endswith(path)):
        do()
    page.wait_for_function("() => !document.body.dataset.busy")
    page.wait_for_load_state("networkidle")


def test_teach_minigrid_with_its_own_buttons_and_keys(
    grid_console: LiveServer, tmp_path: Path
) -> None:
    console = grid_console.console
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(grid_console.url)
        page.wait_for_selector("body[data-ready='1']")
        buttons = page.locator("#keys button")
        assert buttons.all_inner_texts() == ["← 1\nLEFT", "→ 2\nRIGHT", "↑ 3\nFORWARD"]
        assert page.inner_text("#domain") == "minigrid-empty"

        _after(page, "/api/reset", lambda: page.click("#btn-step"))
        _after(page, "/api/step", lambda: page.click("#btn-step"))
        assert page.get_attribute("#status", "data-phase") == "asking"
        assert "FORWARD" in page.inner_text("#status")
        _after(page, "/api/demonstrate", lambda: page.keyboard.press("ArrowUp"))
        assert console.state()["last_step"]["action"] == "FORWARD"
        _after(page, "/api/step", lambda: page.click("#btn-step"))
        if console.state()["phase"] == "asking":
            _after(page, "/api/demonstrate", lambda: page.keyboard.press("1"))  # digit: LEFT
            assert console.state()["last_step"]["action"] == "LEFT"
        else:  # it acted alone: the button corrects it
            wrong = console.state()["last_step"]["action"]
            other = "RIGHT" if wrong != "RIGHT" else "LEFT"
            _after(page, "/api/correct", lambda: page.click(f"#keys button[data-action={other}]"))
            assert console.state()["last_step"]["source"] == "cd"
        page.wait_for_function("() => document.getElementById('frame').complete")
        size = page.evaluate(
            "() => [document.getElementById('frame').naturalWidth,"
            " document.getElementById('frame').naturalHeight]"
        )
        assert size == [192, 192]
        page.screenshot(path=str(tmp_path / "task-console.png"))

        page.reload()
        page.wait_for_selector("body[data-ready='1']")
        assert page.inner_text("#count-demos") == "2"
        assert errors == []
        browser.close()
