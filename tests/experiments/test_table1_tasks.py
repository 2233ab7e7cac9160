"""The Table I protocol on a third-party task: a recorded MiniGrid library replayed by both arms."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("minigrid")

from choicelfd.cli import main
from choicelfd.data import TaskLibrary
from choicelfd.experiments import Table1Config, TaskTable1Config, run_table1
from choicelfd.tasks import Task
from choicelfd.tasks.minigrid import minigrid_task

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def small() -> TaskTable1Config:
    return TaskTable1Config(
        minigrid_task("wall"), seed=2, evaluations=2, trials=3, closed_loop_episodes=2,
        heldout_episodes=1,
    )  # fmt: skip


@pytest.fixture(scope="module")
def library(small: TaskTable1Config) -> TaskLibrary:
    return small.record()


@pytest.fixture(scope="module")
def result(small: TaskTable1Config, library: TaskLibrary):
    return run_table1(small, library=library, jobs=1, progress=False)


def test_the_protocol_runs_on_a_task_and_its_counts_add_up(result, library) -> None:
    assert len(result.evaluations) == 4
    for e in result.evaluations:
        assert e.total == e.ce + e.cd == sum(e.demos_per_trial) == len(e.actions) > 0
        assert 0 <= e.or_ <= e.total
        assert sorted(e.order) == list(range(len(library)))
        assert e.closed_loop["episodes"] == 2 and e.closed_loop_success is not None
        assert 0.0 <= e.closed_loop_wrong <= 1.0
        assert set(e.actions) <= set(library.actions)
        assert e.fidelity and set(e.fidelity) >= {"precision", "recall"}
    ce, opt = result.arm("CE"), result.arm("CE-Opt")
    assert [e.order for e in ce] == [e.order for e in opt]  # paired
    assert all(not e.option_classes for e in ce)
    doc = result.to_json()
    assert "paper" not in doc and doc["config"]["task"] == "minigrid"
    assert doc["config"]["library"]["teacher_success"] == library.success_rate
    assert "closed_loop_wrong" in doc["arms"]["CE"] and "closed_loop_wrong" in doc["tests"]
    json.dumps(doc)
    text = result.format_table()
    assert "| CE | ours |" in text and "| paper |" not in text and "wrong actions alone" in text


@pytest.mark.slow
def test_the_same_seed_gives_the_same_table_whatever_the_jobs(small, library, result) -> None:
    again = run_table1(small, library=library, jobs=2, progress=False)
    assert [e.row() for e in again.evaluations] == [e.row() for e in result.evaluations]
    assert small.record() == library


def _relabelled(library: TaskLibrary, valid: str) -> TaskLibrary:
    """The same trials with every step's valid set all actions, or the recorded one alone."""
    trials = []
    for t in library:
        sets = [frozenset(library.actions) if valid == "all" else frozenset([a]) for a in t.actions]
        trials.append(
            {"states": t.states, "actions": t.actions, "valid": sets, "tolerated": sets,
             "seed": t.seed, "success": t.success, "truncated": t.truncated}
        )  # fmt: skip
    return TaskLibrary(library.actions, trials, library.config)


@pytest.mark.parametrize("valid", ["all", "one"])
def test_or_counts_only_demonstrations_where_several_actions_are_valid(small, library, valid):
    config = replace(small, closed_loop_episodes=0, heldout_episodes=0, evaluations=1)
    res = run_table1(config, library=_relabelled(library, valid), progress=False)
    for e in res.evaluations:
        assert e.or_ == (e.total if valid == "all" else 0)
        if valid == "all":  # nothing is ever wrong, so nothing is corrected
            assert e.cd == 0 and e.final_wrong == 0.0
    assert res.evaluations[0].closed_loop == {} and res.evaluations[0].closed_loop_wrong is None


def test_the_real_library_has_or_below_total_and_some_choices(library, result) -> None:
    # The wall room has an equivalent choice (either side of the wall), so some steps are
    # multi-valid and OR counts only the demonstrations given there.
    n_valid = np.concatenate([t.n_valid for t in library])
    assert 0 < np.count_nonzero(n_valid > 1) < len(n_valid)
    assert all(e.or_ < e.total for e in result.evaluations)


def test_bad_configurations_are_refused(small, library) -> None:
    with pytest.raises(TypeError, match=r"task must be a choicelfd\.tasks\.Task"):
        TaskTable1Config("minigrid")  # type: ignore[arg-type]
    blind = Task(
        name="blind",
        make_env=small.task.make_env,
        make_teacher=small.task.make_teacher,
        actions=small.task.actions,
    )
    with pytest.raises(ValueError, match="no oracle"):
        TaskTable1Config(blind)
    with pytest.raises(ValueError, match="evaluations must be an int >= 1"):
        TaskTable1Config(small.task, evaluations=0)
    with pytest.raises(TypeError, match="library must be a TrialLibrary"):
        run_table1(Table1Config(evaluations=1, trials=1), library=library)
    other = TaskTable1Config(minigrid_task("empty"), evaluations=1, trials=1)
    with pytest.raises(ValueError, match="recorded on task 'minigrid'"):
        run_table1(other, library=library)


def test_reproduce_domain_writes_its_table_and_refuses_another_domains(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    small = ["--trials", "2", "--evaluations", "1", "--closed-loop-episodes", "1"]
    small += ["--heldout-episodes", "0", "--jobs", "1", "--no-figures", "--no-progress"]
    assert main(["reproduce", "--domain", "minigrid-empty", *small]) == 0
    out = Path("results/minigrid-empty")
    doc = json.loads((out / "table1.json").read_text())
    assert doc["method"] == "library" and doc["domain"] == "minigrid-empty"
    assert doc["command"].startswith("choicelfd reproduce --domain minigrid-empty --seed 0")
    assert "| CE-Opt | ours |" in (out / "table1.md").read_text()
    assert "Table I protocol on minigrid-empty" in capsys.readouterr().out
    before = (out / "table1.json").read_bytes()
    # another domain, or the paper's obstacle domain, into the same directory: refused
    assert main(["reproduce", "--domain", "minigrid", *small, "--out", str(out)]) == 2
    assert "holds method 'library on minigrid-empty'" in capsys.readouterr().err
    assert main(["reproduce", "--method", "library", "--out", str(out), "--evaluations", "1"]) == 2
    assert (out / "table1.json").read_bytes() == before
    assert main(["reproduce", "--domain", "minigrid", *small, "--option-weights", "local"]) == 2
    assert "do not apply to --domain" in capsys.readouterr().err
