"""The page in a real browser (Debian's headless Chromium): ask, answer, correct, reload."""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from web_helpers import CHROMIUM, CHROMIUM_ARGS, LiveServer, other, plan

pytestmark = pytest.mark.browser

if not os.access(CHROMIUM, os.X_OK):
    pytest.skip(
        f"{CHROMIUM} is missing (Debian: apt-get install chromium)", allow_module_level=True
    )
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is missing")

KEY = {"F": "ArrowUp", "L": "ArrowLeft", "R": "ArrowRight"}


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def _text(page: Any, selector: str) -> str:
    return page.inner_text(selector).strip()


def _after(page: Any, path: str, do: Any) -> None:
    """Do something and wait until the page has its answer from ``path`` and has drawn it."""
    with page.expect_response(lambda r: r.url.endswith(path)):
        do()
    page.wait_for_function("() => !document.body.dataset.busy")
    page.wait_for_load_state("networkidle")


def test_teach_in_the_browser_then_reload(
    browser: Any, live_console: LiveServer, tmp_path: Path
) -> None:
    console = live_console.console
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(live_console.url)
    page.wait_for_selector("body[data-ready='1']")
    assert "Start" in _text(page, "#status")

    _after(page, "/api/reset", lambda: page.click("#btn-step"))  # puts the robot down
    _after(page, "/api/step", lambda: page.click("#btn-step"))
    assert page.get_attribute("#status", "data-phase") == "asking"  # no data yet: it asks
    assert "asks" in _text(page, "#status")

    answered = corrected = 0
    for _ in range(80):
        st = console.state()
        if st["phase"] == "asking":
            # The teacher looks at the robot and presses the arrow key.
            _after(page, "/api/demonstrate", lambda st=st: page.keyboard.press(KEY[plan(st)]))
            answered += 1
        elif st["phase"] == "done":
            _after(page, "/api/reset", lambda: page.click("#btn-reset"))
        elif answered >= 3 and st["last_step"] and st["last_step"]["source"] == "autonomous":
            wrong = st["last_step"]["action"]
            assert "on its own" in _text(page, "#status")
            _after(page, "/api/correct", lambda w=wrong: page.keyboard.press(KEY[other(w)]))
            corrected += 1
            break
        else:
            _after(page, "/api/step", lambda: page.click("#btn-step"))
    assert answered >= 3 and corrected == 1
    st = console.state()
    assert _text(page, "#count-ce") == str(st["counts"]["ce"]) == str(answered)
    assert _text(page, "#count-cd") == "1"
    assert st["last_step"]["source"] == "cd"
    trials = st["trials"]  # trials passed / collided, as the page counts them
    assert _text(page, "#count-trials") == f"{trials['succeeded']} / {trials['failed']}"
    page.screenshot(path=str(tmp_path / "console.png"))

    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_load_state("networkidle")
    assert _text(page, "#count-ce") == str(answered)
    assert _text(page, "#count-cd") == "1"
    assert _text(page, "#count-demos") == str(answered + 1)

    # What the session file holds, read through the page's own origin and from the file.
    records = page.evaluate("() => fetch('/api/records').then(r => r.json())")
    demos = records["demonstrations"]
    assert [d["source"] for d in demos] == ["ce"] * answered + ["cd"]
    steps = {s["id"]: s for s in records["steps"]}
    fix = steps[demos[-1]["step"]]
    assert fix["source"] == "cd" and fix["policy_action"] != fix["action"] == demos[-1]["action"]
    # (the console holds the session's lock: read the file itself, read-only, beside it)
    with contextlib.closing(sqlite3.connect(f"file:{console.store.path}?mode=ro", uri=True)) as db:
        rows = db.execute("SELECT id, step, state, action, source FROM demonstrations ORDER BY id")
        stored = [
            {"id": i, "step": st, "state": json.loads(xy), "action": a, "source": src}
            for i, st, xy, a, src in rows
        ]
    assert stored == demos
    assert errors == []
    page.close()


def test_a_storage_failure_stops_the_robot_and_says_why(
    browser: Any, live_console: LiveServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sqlite3

    def full(*args: object, **kwargs: object) -> None:
        raise sqlite3.OperationalError("database or disk is full")

    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.goto(live_console.url)
    page.wait_for_selector("body[data-ready='1']")
    monkeypatch.setattr(live_console.console.store, "begin_trial", full)
    with page.expect_response(lambda r: r.url.endswith("/api/reset") and r.status == 503):
        page.click("#btn-start")
    page.wait_for_selector("#error:not([hidden])")
    assert "could not be written (database or disk is full)" in _text(page, "#error")
    page.wait_for_function("() => document.getElementById('btn-start').textContent === 'Start'")
    assert live_console.console.state()["phase"] == "idle"
    page.close()
