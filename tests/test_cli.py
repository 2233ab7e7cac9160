"""The command line: help and defaults, --version, extras, and the demo's explanations."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pytest

import choicelfd
from choicelfd.cli import _HelpFormatter, build_parser, main

SRC = Path(choicelfd.__file__).resolve().parent


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no subcommands")


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"choicelfd {choicelfd.__version__}"


def test_every_subcommand_and_option_has_help_and_its_default() -> None:
    parser, runners = build_parser()
    subs = _subparsers(parser)
    assert set(subs) == set(runners)
    helps = {a.dest: a.help for a in parser._actions if isinstance(a, argparse._SubParsersAction)}
    assert helps
    formatter = _HelpFormatter("choicelfd")
    for name, sub in subs.items():
        assert sub.format_help()  # renders
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.option_strings} has no help"
            shown = formatter._get_help_string(action) or ""
            default = action.default
            if default is not None and not isinstance(default, bool):
                assert "%(default)s" in shown, f"{name} {action.option_strings} hides {default!r}"
            # the defaults are not written twice
            assert not re.search(r"\(default \S", action.help), (name, action.help)


def test_subcommands_have_help_lines(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    parser, _ = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    listed = {a.dest: a.help for a in action._choices_actions}
    assert set(listed) == {
        "demo",
        "record",
        "teach",
        "reproduce",
        "sweep",
        "benchmark",
        "study-options",
    }
    for name, text in listed.items():
        assert text and name in out and text.split()[0] in out, name
    assert "choicelfd[experiments]" in out and "choicelfd[web]" in out


def test_no_tracker_references_in_the_source() -> None:
    pattern = re.compile(r"\bissues?\s*#?\d+", re.IGNORECASE)
    hits = [
        f"{path.relative_to(SRC)}:{n}: {line.strip()}"
        for path in sorted(SRC.rglob("*"))
        if path.suffix in {".py", ".js", ".html", ".css"}
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == []


def test_demo_says_why_it_asks(capsys) -> None:
    assert main(["demo", "--points", "30"]) == 0
    out = capsys.readouterr().out
    decisions = [ln for ln in out.splitlines() if ln.startswith("CE-Opt at")]
    assert len(decisions) == 3
    for line in decisions:
        assert re.search(r"; (acts alone|asks the teacher): \S", line), line
    far = decisions[-1]
    assert re.search(r"asks the teacher: the state is novel \(distance [\d.]+ .* > threshold", far)
    assert "acts alone: confidence" in decisions[0]


def test_record_works_without_matplotlib(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["record", "--trials", "2", "--out", str(tmp_path / "lib.jsonl")]) == 0
    assert (tmp_path / "lib.jsonl").exists()
    assert "recorded 2 trials" in capsys.readouterr().out


def test_record_plot_without_matplotlib_names_the_extra(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    out = tmp_path / "lib.jsonl"
    status = main(["record", "--trials", "2", "--out", str(out), "--plot", str(tmp_path / "f.png")])
    assert status == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--plot needs matplotlib" in err
    assert "pip install 'choicelfd[plot]'" in err
    assert not out.exists()  # refused before recording anything


@pytest.mark.parametrize("missing", ["uvicorn", "fastapi"])
def test_teach_without_the_web_extra_says_so_in_the_librarys_words(
    missing: str, tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, missing, None)
    session = tmp_path / "s.sqlite"
    assert main(["teach", "--no-browser", "--session", str(session)]) == 2
    err = capsys.readouterr().err
    assert err == (
        "choicelfd teach: the teaching console needs the web extra: pip install 'choicelfd[web]'\n"
    )
    assert not session.exists()


def test_help_imports_no_scientific_library() -> None:
    import subprocess

    code = (
        "import contextlib, io, sys\n"
        "from choicelfd.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    main(['--help'])\n"
        "print(sorted(m for m in ('numpy', 'scipy', 'sklearn', 'gymnasium') if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout == "[]\n", done.stderr


def test_the_help_lines_listed_are_the_commands_own() -> None:
    full, _ = build_parser()
    light, _ = build_parser("demo")

    def listed(parser):
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return {a.dest: a.help for a in action._choices_actions}

    assert listed(light) == listed(full)


_SEEDED = ("benchmark", "study-options", "reproduce")


@pytest.mark.parametrize("command", _SEEDED)
def test_seeds_mean_the_same_in_every_command(command: str) -> None:
    parser, _ = build_parser(command)
    extra = ["--domain", "minigrid"] if command == "reproduce" else []
    for text, seeds in (("0-4", [0, 1, 2, 3, 4]), ("1,3", [1, 3]), ("0-2,7", [0, 1, 2, 7])):
        assert parser.parse_args([command, *extra, "--seeds", text]).seeds == seeds
    with pytest.raises(SystemExit):
        parser.parse_args([command, "--seeds", "4-1"])


def test_one_jobs_default_and_defaults_shown_as_typed(capsys) -> None:
    parser, _ = build_parser()
    subs = _subparsers(parser)
    jobs = {
        name: a.default
        for name, sub in subs.items()
        for a in sub._actions
        if "--jobs" in a.option_strings
    }
    assert set(jobs) >= {"reproduce", "sweep", "benchmark", "study-options"}
    assert set(jobs.values()) == {-1}, jobs
    for name, sub in subs.items():
        text = sub.format_help()
        assert "(default: [" not in text and "(default: (" not in text, name
    assert "(default: 0-4)" in " ".join(subs["benchmark"].format_help().split())
