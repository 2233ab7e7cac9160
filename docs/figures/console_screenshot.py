"""Make docs/figures/console.png: the teaching console after a short session, robot asking.

Run from the repository root: ``.venv/bin/python docs/figures/console_screenshot.py``. Needs the
``web`` extra and Debian's ``chromium``. A scripted teacher (walk on, sidestep a side drawn per
trial, walk past) answers the robot's requests and corrects the odd autonomous step through the
same API the page uses; then the page is opened in headless Chromium and photographed.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "web"))
from web_helpers import CHROMIUM, CHROMIUM_ARGS, LiveServer

from choicelfd.envs import Action, valid_actions
from choicelfd.web import SessionStore, TeachingConsole

OUT = Path(__file__).with_name("console.png")


def main() -> None:
    from playwright.sync_api import sync_playwright

    rng = np.random.default_rng(4)
    with tempfile.TemporaryDirectory() as tmp:
        store = SessionStore(Path(tmp) / "teach-session.sqlite", seed=0)
        console = TeachingConsole(store)
        side = "L"
        avoid = 750.0

        def teacher(st: dict) -> str:
            x, y = st["robot"]["true"]
            if abs(y) >= 235 or x < -145 or x > avoid:
                return "F"
            return st["robot"]["side"] or side

        asking = False
        for trial in range(40):
            st = console.reset()
            side = str(rng.choice(["L", "R"]))
            avoid = float(rng.uniform(550, 950))
            while st["phase"] != "done":
                st = console.step()
                if st["phase"] == "asking":
                    if trial >= 8 and st["robot"]["true"][0] < 900:
                        asking = True  # leave the robot asking, for the picture
                        break
                    st = console.demonstrate(teacher(st), st["request"]["id"])
                elif st["last_step"]["source"] == "autonomous":
                    last = console.store.steps()[-1]
                    side_now = Action[st["robot"]["side"]] if st["robot"]["side"] else None
                    if last.action not in valid_actions(last.true_state, side_now):
                        robot = {"true": last.true_state, "side": st["robot"]["side"]}
                        want = teacher({"robot": robot})
                        if want != last.action.name:
                            st = console.correct(want, last.id)
            if asking:
                break
        with LiveServer(console) as server, sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 860}, device_scale_factor=1)
            page.goto(server.url)
            page.wait_for_selector("body[data-ready='1']")
            page.wait_for_timeout(300)
            page.screenshot(path=str(OUT), full_page=True)
            browser.close()
        print(console.state()["counts"], console.state()["policy"])
        store.close()
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
