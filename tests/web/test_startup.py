"""Start-up: the page is served as soon as the session file is open, before the console is built.

The console's environment and its policy (refitted on every stored demonstration) are built
while the page already loads; a request of the API waits for them. The time to the first page is
measured in benchmarks/console_startup.py; this test checks the order, with an environment that
cannot be built until the test says so.
"""

from __future__ import annotations

import contextlib
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("uvicorn")

_SERVE = """
import sys, time
from pathlib import Path
import gymnasium as gym
import numpy as np
from choicelfd.tasks import Task
from choicelfd.web.app import serve

release = Path(sys.argv[2])

class Corridor(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}
    render_mode = "rgb_array"
    observation_space = gym.spaces.Box(0.0, 10.0, (1,))
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0.0
        return np.array([self.x]), {}

    def step(self, action):
        self.x += 1.0 if action else -1.0
        return np.array([self.x]), 0.0, self.x >= 3, False, {}

    def render(self):
        return np.full((4, 4, 3), int(self.x * 20) % 256, dtype=np.uint8)

def make_env():
    while not release.exists():  # a slow simulator: built only once the test releases it
        time.sleep(0.05)
    if release.read_text() == "fail":
        raise RuntimeError("the simulator is broken")
    return Corridor()

class Teacher:
    def __init__(self, env, rng): pass
    def reset(self): pass
    def demonstrate(self, state): return 1
    def correct(self, state, action): return None

task = Task(name="corridor", make_env=make_env, make_teacher=Teacher, actions=(0, 1),
            action_names=("BACK", "ON"))
try:
    serve(sys.argv[1], task=task, port=0, open_browser=False,
          announce=lambda url: print("serving", url, flush=True))
except KeyboardInterrupt:  # SIGTERM stops it as Ctrl-C does
    pass
"""


def _line(proc: subprocess.Popen[str], timeout: float) -> str:
    lines: queue.Queue[str] = queue.Queue()
    assert proc.stdout is not None
    threading.Thread(target=lambda: lines.put(proc.stdout.readline()), daemon=True).start()
    try:
        return lines.get(timeout=timeout)
    except queue.Empty:
        return ""


@contextlib.contextmanager
def _server(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], Path]]:
    """The console server of _SERVE, and the file that lets it build its console; stopped after."""
    release = tmp_path / "release"
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVE, str(tmp_path / "corridor.sqlite"), str(release)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc, release
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        for f in (proc.stdout, proc.stderr):
            if f is not None:
                f.close()


def test_the_page_is_served_before_the_console_is_built(tmp_path: Path) -> None:
    with _server(tmp_path) as (proc, release):
        line = _line(proc, timeout=60)
        assert line.startswith("serving http://"), (line, proc.poll())
        url = line.split()[1]
        with httpx.Client(base_url=url, timeout=60) as http:
            page = http.get("/")  # the environment is not built yet: it waits for `release`
            assert page.status_code == 200 and "task.js" in page.text
            assert http.get("/static/task.js").status_code == 200
            assert not release.exists()
            release.touch()
            state = http.get("/api/state")  # waits for the console, then answers
            assert state.status_code == 200 and state.json()["domain"] == "corridor"
            assert http.post("/api/reset", json={}).json()["phase"] == "ready"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0


def test_a_console_that_fails_to_start_stops_the_server_with_its_error(tmp_path: Path) -> None:
    with _server(tmp_path) as (proc, release):
        line = _line(proc, timeout=60)
        assert line.startswith("serving http://"), (line, proc.poll())
        release.write_text("fail")
        assert proc.wait(60) != 0  # the server stopped by itself, with the error
        assert proc.stderr is not None
        err = proc.stderr.read()
        assert "the console could not start: the simulator is broken" in err
        assert "RuntimeError: the simulator is broken" in err
