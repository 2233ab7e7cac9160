"""reproduce, sweep and study-options on the command line: core install, method names, progress."""

from __future__ import annotations

import json
import sys
from functools import partial
from pathlib import Path

import pytest

from choicelfd.cli import main

TINY = ["--evaluations", "1", "--trials", "2", "--closed-loop-episodes", "1", "--jobs", "1"]


@pytest.fixture
def core_install(monkeypatch: pytest.MonkeyPatch) -> None:
    """As after ``pip install -e .``: no tqdm, no matplotlib, no joblib."""
    for name in ("tqdm", "tqdm.auto", "matplotlib", "matplotlib.pyplot", "joblib"):
        monkeypatch.setitem(sys.modules, name, None)


def test_reproduce_on_the_core_install(tmp_path: Path, core_install, capsys) -> None:
    out = tmp_path / "res"
    assert main(["reproduce", *TINY, "--jobs", "2", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "figures skipped, matplotlib is not installed (pip install 'choicelfd[plot]')" in err
    assert "Table I: 2/2 done" in err  # progress as plain lines: no tqdm, no terminal
    assert (out / "table1.json").exists() and not list(out.glob("*.png"))


def test_reproduce_no_progress_no_figures_on_the_core_install(
    tmp_path: Path, core_install, capsys
) -> None:
    out = tmp_path / "res"
    assert main(["reproduce", *TINY, "--no-progress", "--no-figures", "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""


def test_sweep_on_the_core_install_writes_the_csv(tmp_path: Path, core_install, capsys) -> None:
    out = tmp_path / "sweep"
    args = ["sweep", *TINY, "--parameters", "strictness", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "sweep.png skipped" in captured.err and "choicelfd[plot]" in captured.err
    assert (out / "sweep.csv").exists() and not (out / "sweep.png").exists()
    assert "method paper" in captured.out


def test_methods_write_apart_and_name_themselves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    common = [*TINY, "--no-progress", "--no-figures"]
    assert main(["reproduce", *common]) == 0
    paper_out = capsys.readouterr().out
    assert main(["reproduce", "--method", "library", *common]) == 0
    library_out = capsys.readouterr().out
    assert paper_out.startswith("Method paper: the paper's Algorithm 1")
    assert library_out.startswith("Method library: the library's default option classes")

    paper = json.loads(Path("results/table1.json").read_text())
    library = json.loads(Path("results/library/table1.json").read_text())
    assert paper["method"] == "paper" and library["method"] == "library"
    assert paper["config"]["policy_params"] == {}
    assert library["config"]["policy_params"]["options"].startswith("InseparableOptions(")
    assert library["config"]["policy_params"]["thresholds"].startswith("RiskThresholds(")
    assert Path("results/table1.md").read_text().startswith("Table I, method `paper`:")
    assert Path("results/library/table1.md").read_text().startswith("Table I, method `library`:")

    # Flags that override parts of a method name it and its directory.
    assert main(["reproduce", "--option-weights", "local", *common]) == 0
    assert "Method paper-option-weights-local:" in capsys.readouterr().out
    assert json.loads(Path("results/paper-option-weights-local/table1.json").read_text())[
        "method"
    ] == ("paper-option-weights-local")

    # Another method's directory is refused before anything runs, and left as it was.
    before = Path("results/table1.json").read_bytes()
    assert main(["reproduce", "--method", "library", "--out", "results", *common]) == 2
    err = capsys.readouterr().err
    assert "holds method 'paper', not 'library'" in err and "results/library" in err
    assert Path("results/table1.json").read_bytes() == before
    # The same method may rerun into its own directory.
    assert main(["reproduce", "--method", "library", *common]) == 0


def test_a_table_without_a_method_key_is_the_papers(tmp_path: Path, capsys) -> None:
    out = tmp_path / "old"
    out.mkdir()
    (out / "table1.json").write_text(json.dumps({"config": {"policy_params": {}}}))
    common = [*TINY, "--no-progress", "--no-figures", "--out", str(out)]
    assert main(["reproduce", "--method", "library", *common]) == 2
    assert "holds method 'paper'" in capsys.readouterr().err
    assert main(["reproduce", *common]) == 0


def test_study_options_reports_progress(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    from choicelfd.experiments import research

    monkeypatch.setattr(research, "Table1Config", partial(research.Table1Config, trials=3))
    args = ["study-options", "--methods", "literal", "--seeds", "0", "--evaluations", "1"]
    args += ["--closed-loop-episodes", "1", "--jobs", "1", "--out", str(tmp_path / "rows.json")]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "study-options (method x seed): 0/1 done" in captured.err
    assert "study-options (method x seed): 1/1 done" in captured.err
    assert captured.out.startswith("| method |")


def test_study_options_plot_without_matplotlib_fails_first(core_install, capsys) -> None:
    assert main(["study-options", "--seeds", "1,2,3", "--plot", "frontier.png"]) == 2
    err = capsys.readouterr().err
    assert "--plot needs matplotlib" in err and "choicelfd[plot]" in err


def test_study_options_bad_seeds_are_named(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["study-options", "--seeds", "1,two"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert (
        "argument --seeds: expected seeds as comma-separated integers" in err and "'1,two'" in err
    )


def test_reproduce_on_a_third_party_domain(tmp_path: Path, monkeypatch, capsys) -> None:
    pytest.importorskip("minigrid")
    monkeypatch.chdir(tmp_path)
    args = ["reproduce", "--domain", "minigrid", "--protocol", "live", "--seeds", "0"]
    args += ["--episodes", "2"]
    assert main([*args, "--alone", "1", "--heldout", "1", "--arms", "default", "--no-figures"]) == 0
    report = json.loads(Path("results/minigrid/minigrid-default.json").read_text())
    assert "minigrid CE-Opt seed 0" in capsys.readouterr().out
    assert report and not list(Path("results/minigrid").glob("*.png"))


def test_reproduce_domain_names_its_extra(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "minigrid", None)
    assert main(["reproduce", "--domain", "minigrid"]) != 0
    assert "choicelfd[domains]" in capsys.readouterr().err
