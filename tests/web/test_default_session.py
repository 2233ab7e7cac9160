"""``choicelfd teach`` without ``--session``: one session file per domain, in the current folder."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("httpx")
pytest.importorskip("uvicorn")

from web_helpers import Server

from choicelfd.web.task_session import session_domain


def test_each_domain_gets_its_own_default_session_file(tmp_path: Path) -> None:
    pytest.importorskip("minigrid")
    obstacle = Server(None, cwd=tmp_path)
    try:
        assert "(session choicelfd-obstacle.sqlite)" in obstacle.line
        obstacle.post("/api/reset", {})
        # A second domain, also without --session, while the first is served: not refused.
        minigrid = Server(None, "--domain", "minigrid", cwd=tmp_path)
        try:
            assert "(session choicelfd-minigrid.sqlite)" in minigrid.line
            assert minigrid.post("/api/reset", {})["domain"] == "minigrid"
        finally:
            minigrid.kill()
    finally:
        obstacle.kill()
    assert session_domain(tmp_path / "choicelfd-obstacle.sqlite") == "obstacle"
    assert session_domain(tmp_path / "choicelfd-minigrid.sqlite") == "minigrid"
    assert not (tmp_path / "choicelfd-session.sqlite").exists()


def test_the_default_name_follows_the_domain(tmp_path: Path) -> None:
    from choicelfd.web.task_session import default_session

    assert default_session() == Path("choicelfd-obstacle.sqlite")
    assert default_session("highway", tmp_path) == tmp_path / "choicelfd-highway.sqlite"
    assert default_session("minigrid-empty").name == "choicelfd-minigrid-empty.sqlite"
    with pytest.raises(ValueError, match="a task's name"):
        default_session("../elsewhere")


def test_a_session_under_the_former_default_name_is_pointed_out(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from choicelfd.web.task_session import default_session

    (tmp_path / "choicelfd-session.sqlite").write_bytes(b"")
    with caplog.at_level("WARNING"):
        assert default_session("obstacle", tmp_path).name == "choicelfd-obstacle.sqlite"
    assert "--session" in caplog.text and "choicelfd-session.sqlite" in caplog.text
