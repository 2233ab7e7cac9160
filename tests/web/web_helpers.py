"""Helpers of the teaching-console tests: a teacher that reads the world, a live server."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from choicelfd.envs.domain import CONTACT_X, SAFE_CLEARANCE

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def plan(state: dict[str, Any]) -> str:
    """What a sensible person would press, looking at the robot (the console's state)."""
    x, y = state["robot"]["true"]
    side = state["robot"]["side"]
    if abs(y) >= SAFE_CLEARANCE or x < -CONTACT_X or x > 750:
        return "F"
    return side or ("L" if y >= 0 else "R")


def other(action: str) -> str:
    """An action different from ``action``."""
    return {"F": "L", "L": "R", "R": "L"}[action]


class LiveServer:
    """The console's app served by uvicorn in a thread, on a free port of 127.0.0.1."""

    def __init__(self, console: Any) -> None:
        import uvicorn

        from choicelfd.web.app import _bind, create_app, server_config

        self.console = console
        self._sock: socket.socket = _bind(0)
        self.url = f"http://127.0.0.1:{self._sock.getsockname()[1]}/"
        self._server = uvicorn.Server(server_config(create_app(console)))
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": [self._sock]}, daemon=True
        )

    def __enter__(self) -> LiveServer:
        self._thread.start()
        deadline = time.monotonic() + 20
        while not self._server.started:
            if time.monotonic() > deadline:
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        return self

    def __exit__(self, *exc: object) -> None:
        self._server.should_exit = True
        self._thread.join(10)
        self._sock.close()


class Server:
    """``choicelfd teach`` in a subprocess, on a free port."""

    def __init__(
        self,
        session: Path | None,
        *extra: str,
        env: dict[str, str] | None = None,
        cwd: Path | None = None,
    ) -> None:
        where = [] if session is None else ["--session", str(session)]
        command = [sys.executable, "-m", "choicelfd.cli", "teach", "--no-browser", "--port", "0"]
        self.proc = subprocess.Popen(
            [*command, *where, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**(os.environ if env is None else env), "PYTHONUNBUFFERED": "1"},
            cwd=cwd,
        )
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if "serving http://" not in line:
            self.proc.kill()
            raise RuntimeError(f"server did not start: {line!r} {self.proc.stderr.read()!r}")
        self.line = line
        self.url = line.split("serving ")[1].split()[0].rstrip("/")
        import httpx

        self.http = httpx.Client(base_url=self.url, timeout=30)

    def post(self, path: str, body: dict[str, Any]) -> dict[str, Any]:
        r = self.http.post(path, json=body)
        assert r.status_code == 200, r.text
        return r.json()

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)
        self.http.close()
        for f in (self.proc.stdout, self.proc.stderr):
            if f:
                f.close()
