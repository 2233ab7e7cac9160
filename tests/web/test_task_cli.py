"""``choicelfd teach --domain``: one line for a missing extra or a session of another domain."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("uvicorn")

from choicelfd.cli import main
from choicelfd.web.session import SessionStore


@pytest.fixture(autouse=True)
def never_serve(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make a server that starts anyway fail the test instead of serving for ever."""
    import uvicorn

    def run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the server started")

    monkeypatch.setattr(uvicorn.Server, "run", run)


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    code = main(["teach", "--no-browser", "--port", "0", *argv])
    out, err = capsys.readouterr()
    assert code == 2 and "serving" not in out and "Traceback" not in err
    (line,) = err.splitlines()
    assert line.startswith("choicelfd teach: error: ")
    return line


def test_a_missing_domain_extra_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "highway_env", None)  # as if highway-env were not installed
    session = tmp_path / "s.sqlite"
    line = _error(capsys, "--domain", "highway", "--session", str(session))
    assert line == (
        "choicelfd teach: error: the highway task needs highway_env, which is not installed: "
        "pip install 'choicelfd[domains]'"
    )
    assert not session.exists()


def test_a_session_of_another_domain_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = tmp_path / "obstacle.sqlite"
    SessionStore(session).close()
    line = _error(capsys, "--domain", "minigrid", "--session", str(session))
    assert "holds a session of the domain 'obstacle', not 'minigrid'" in line
    assert "--domain obstacle" in line


def test_export_of_a_task_session_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from choicelfd.web import TaskSessionStore

    session = tmp_path / "grid.sqlite"
    TaskSessionStore(session, domain="minigrid", actions=["LEFT", "RIGHT", "FORWARD"]).close()
    line = _error(capsys, "--session", str(session), "--export", str(tmp_path / "x.jsonl"))
    assert "--export writes a trial library of the obstacle domain" in line
    assert not (tmp_path / "x.jsonl").exists()


def test_the_domains_of_the_command_line_are_the_consoles() -> None:
    from choicelfd.cli import build_parser
    from choicelfd.web.task_console import DOMAINS

    parser, _ = build_parser()
    for domain in DOMAINS:
        assert parser.parse_args(["teach", "--domain", domain]).domain == domain
    assert parser.parse_args(["teach"]).domain is None  # a resumed session keeps its own
    with pytest.raises(SystemExit):
        parser.parse_args(["teach", "--domain", "chess"])
