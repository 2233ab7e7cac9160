"""``choicelfd teach``: one server per session file, a one-line error for a file it cannot use."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("httpx")
pytest.importorskip("uvicorn")

from web_helpers import Server

from choicelfd.cli import main
from choicelfd.web.session import SessionStore


def _teach(session: Path, *extra: str) -> list[str]:
    return ["teach", "--no-browser", "--port", "0", "--session", str(session), *extra]


@pytest.fixture
def never_serve(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make a server that starts anyway fail the test instead of serving for ever."""
    import uvicorn

    def run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the server started")

    monkeypatch.setattr(uvicorn.Server, "run", run)


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code != 0 and "serving" not in out
    assert "Traceback" not in err
    (line,) = err.splitlines()
    assert line.startswith("choicelfd teach: error: ")
    return line


def _session(path: Path) -> Path:
    with SessionStore(path, seed=0) as store:
        store.begin_trial(seed=1)
    return path


@pytest.mark.usefixtures("never_serve")
def test_start_up_failures_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no-such-dir" / "s.sqlite"
    assert "does not exist" in _one_line_error(capsys, _teach(missing))

    damaged = _session(tmp_path / "damaged.sqlite")
    data = bytearray(damaged.read_bytes())
    data[2 * 4096] = 0xFF  # the page-type byte of page 3
    damaged.write_bytes(bytes(data))
    assert "is damaged" in _one_line_error(capsys, _teach(damaged))

    noise = tmp_path / "noise.sqlite"
    noise.write_bytes(b"\x00\x01 not a database " * 500)
    assert "not a choicelfd session file" in _one_line_error(capsys, _teach(noise))

    held = _session(tmp_path / "held.sqlite")
    with SessionStore(held):
        line = _one_line_error(capsys, _teach(held))
        assert "already open" in line
        line = _one_line_error(capsys, _teach(held, "--export", str(tmp_path / "x.jsonl")))
        assert "already open" in line
    assert main(_teach(held, "--export", str(tmp_path / "x.jsonl"))) == 0  # free again

    line = _one_line_error(capsys, _teach(held, "--export", str(tmp_path / "no" / "x.jsonl")))
    assert "No such file or directory" in line


@pytest.mark.usefixtures("never_serve")
def test_a_read_only_or_immutable_session_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = _session(tmp_path / "session.sqlite")
    ran = 0
    session.chmod(0o444)
    try:
        if not _writable(session):
            assert "is read-only" in _one_line_error(capsys, _teach(session))
            ran += 1
    finally:
        session.chmod(0o644)
    if shutil.which("chattr") and subprocess.run(["chattr", "+i", str(session)]).returncode == 0:
        try:
            assert "is read-only" in _one_line_error(capsys, _teach(session))
            ran += 1
        finally:
            subprocess.run(["chattr", "-i", str(session)], check=True)
    if not ran:
        pytest.skip("this user can write a read-only file and cannot make one immutable")


def _writable(path: Path) -> bool:
    import os

    return os.access(path, os.W_OK)


@pytest.mark.usefixtures("never_serve")
def test_a_second_server_on_the_same_session_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = tmp_path / "session.sqlite"
    first = Server(session)  # a real server, in its own process
    try:
        first.post("/api/reset", {})
        line = _one_line_error(capsys, _teach(session))
        assert line.startswith("choicelfd teach: error: session file")
        assert f"already open in another choicelfd teach (process {first.proc.pid})" in line
        link = tmp_path / "link.sqlite"  # the same file by another name is the same session
        link.symlink_to(session)
        line = _one_line_error(capsys, _teach(link))
        assert f"already open in another choicelfd teach (process {first.proc.pid})" in line
        # The first one is untouched: its trial still runs, and it still answers.
        assert first.http.get("/api/state").json()["phase"] == "ready"
    finally:
        first.kill()  # SIGKILL: the lock goes with the process
    with SessionStore(session) as store:
        assert [t.outcome for t in store.trials()] == [None]
