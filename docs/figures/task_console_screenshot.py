"""Make docs/figures/console-minigrid.png: the console of the MiniGrid wall room, robot asking.

Run from the repository root: ``.venv/bin/python docs/figures/task_console_screenshot.py``. Needs
the ``web`` and ``domains`` extras and Debian's ``chromium``. A scripted teacher (one of the
optimal moves, as the task's breadth-first-search teacher picks them) answers the robot's requests
and corrects the autonomous steps that are not optimal, through the console the page uses; then
the page is opened in headless Chromium and photographed while the robot asks.
"""

from __future__ import annotations

import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "web"))
from web_helpers import CHROMIUM, CHROMIUM_ARGS, LiveServer

from choicelfd.web import TaskConsole, open_console

OUT = Path(__file__).with_name("console-minigrid.png")


def main() -> None:
    from playwright.sync_api import sync_playwright

    warnings.simplefilter("ignore", UserWarning)  # the GMM's note on integer grid states
    rng = np.random.default_rng(2)
    with tempfile.TemporaryDirectory() as tmp:
        console = open_console(Path(tmp) / "grid.sqlite", domain="minigrid", seed=0)
        assert isinstance(console, TaskConsole)
        task = console.task
        st = console.reset()
        for _ in range(400):
            if st["phase"] == "done":
                st = console.reset()
            best = sorted(task.valid(console.env))
            st = console.step()
            if st["phase"] == "asking":
                if st["counts"]["demonstrations"] >= 40:
                    break  # leave the robot asking, for the picture
                pick = best[int(rng.integers(len(best)))]
                st = console.demonstrate(task.name_of(pick), st["request"]["id"])
            elif st["last_step"]["action"] not in {task.name_of(a) for a in best}:
                st = console.correct(task.name_of(best[0]), st["last_step"]["id"])
        with LiveServer(console) as server, sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800}, device_scale_factor=1)
            page.goto(server.url)
            page.wait_for_selector("body[data-ready='1']")
            page.wait_for_function("() => document.getElementById('frame').complete")
            page.wait_for_timeout(300)
            page.screenshot(path=str(OUT), full_page=True)
            browser.close()
        print(console.state()["counts"], console.state()["policy"])
        console.close()
        console.store.close()
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
