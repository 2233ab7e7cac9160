"""What ``choicelfd teach`` writes to its log: its own lines, not a third party's noise."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

pytest.importorskip("httpx")
pytest.importorskip("uvicorn")
pytest.importorskip("highway_env")

from web_helpers import Server


def test_a_highway_session_without_a_display_logs_no_sdl_noise(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("XDG_RUNTIME_DIR", "DISPLAY")}
    env.pop("SDL_VIDEODRIVER", None)
    server = Server(tmp_path / "highway.sqlite", "--domain", "highway", env=env)
    try:
        st = server.post("/api/reset", {})
        frames = [server.http.get(st["frame"]["url"]).content]
        for _ in range(3):
            st = server.post("/api/step", {})
            if st["phase"] == "asking":
                body = {"action": "IDLE", "request": st["request"]["id"]}
                st = server.post("/api/demonstrate", body)
            frames.append(server.http.get(st["frame"]["url"]).content)
        assert len(set(frames)) > 1  # the frames are drawn (SDL's dummy driver would not)
        server.proc.send_signal(signal.SIGINT)
        _, err = server.proc.communicate(timeout=30)
    finally:
        if server.proc.poll() is None:
            server.kill()
        server.http.close()
    assert server.proc.returncode == 0
    assert "XDG_RUNTIME_DIR" not in err and "error:" not in err.lower(), err
