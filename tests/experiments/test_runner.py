"""Running tasks: the progress report with and without tqdm, and the serial run without joblib."""

from __future__ import annotations

import logging
import sys

import pytest

from choicelfd.experiments import runner
from choicelfd.experiments.runner import progress_bar, run_tasks


def _square(x: int) -> int:
    return x * x


def test_progress_lines_without_a_terminal(monkeypatch, capsys) -> None:
    monkeypatch.setattr(runner, "PROGRESS_INTERVAL", 0.0)
    with progress_bar(3, "work", True) as bar:
        for _ in range(3):
            bar.update()
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "work: 0/3 done, 0 s elapsed"
    assert lines[1].startswith("work: 1/3 done, 0 s elapsed, about ")
    assert lines[-1] == "work: 3/3 done, 0 s elapsed"


def test_progress_is_quiet_by_default_without_a_terminal(capsys) -> None:
    with progress_bar(2, "work", None) as bar:
        bar.update(2)
    with progress_bar(2, "work", False) as bar:
        bar.update(2)
    assert capsys.readouterr().err == ""


def test_progress_on_a_terminal_without_tqdm_falls_back_to_lines(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    with progress_bar(1, "work", None) as bar:
        bar.update()
    assert "work: 1/1 done" in capsys.readouterr().err


def test_no_joblib_runs_in_this_process(monkeypatch, caplog) -> None:
    monkeypatch.setitem(sys.modules, "joblib", None)
    with caplog.at_level(logging.WARNING, logger="choicelfd.experiments.runner"):
        out = run_tasks(_square, [1, 2, 3], jobs=2, progress=False)
    assert out == [1, 4, 9]
    assert "choicelfd[experiments]" in caplog.text and "in this process" in caplog.text


def test_dask_without_the_extra_names_it(monkeypatch) -> None:
    from choicelfd._extras import MissingExtraError

    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(MissingExtraError, match=r"choicelfd\[dask\]"):
        run_tasks(_square, [1], backend="dask", scheduler="tcp://127.0.0.1:1", progress=False)
