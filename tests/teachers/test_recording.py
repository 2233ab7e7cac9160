"""Recording a trial library with the simulated teacher: the Done-when figures, seeds, errors."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

import choicelfd.data
from choicelfd.cli import main
from choicelfd.data import TrialLibrary
from choicelfd.envs import Action
from choicelfd.teachers import record_library

V1_FILE = Path(__file__).parents[1] / "data" / "v1_library.jsonl"


@pytest.fixture(scope="module")
def lib200() -> TrialLibrary:
    return record_library(n_trials=200, seed=0)


@pytest.fixture(scope="module")
def small() -> TrialLibrary:
    return record_library(n_trials=6, seed=11)


def test_teacher_never_collides_and_passes_every_trial(lib200: TrialLibrary) -> None:
    assert len(lib200) == 200
    assert not any(t.collided for t in lib200)
    assert all(t.passed and not t.truncated for t in lib200)


def test_teacher_never_demonstrates_an_invalid_action(lib200: TrialLibrary) -> None:
    masks = lib200.valid_masks
    assert masks[np.arange(len(masks)), lib200.actions].all()
    assert lib200.n_invalid_actions == 0


def test_left_and_right_about_equally_often(lib200: TrialLibrary) -> None:
    n_left = sum(t.side is Action.L for t in lib200)
    assert sum(t.side is not None for t in lib200) == 200
    # seed 0 happens to be a lopsided draw (77 left); a fair coin still gives p > 0.001
    assert binomtest(n_left, 200, 0.5).pvalue > 1e-3


def test_left_right_balance_over_many_trials() -> None:
    lib = record_library(n_trials=600, seed=1)
    n_left = sum(t.side is Action.L for t in lib)
    assert abs(n_left / 600 - 0.5) < 0.06


def test_conflicts_exist_but_do_not_dominate(lib200: TrialLibrary) -> None:
    assert 0.10 <= lib200.multi_valid_fraction <= 0.70
    keys = {"".join(n for n, b in zip("FLR", m, strict=True) if b) for m in lib200.valid_masks}
    assert {"FLR", "LR", "FL", "FR"} <= keys  # every option region of the paper's Fig. 6


def test_trial_i_is_the_same_whatever_n_trials(small: TrialLibrary) -> None:
    bigger = record_library(n_trials=9, seed=11)
    assert bigger.trials[:6] == small.trials


def test_different_seeds_differ(small: TrialLibrary) -> None:
    assert record_library(n_trials=6, seed=12).trials != small.trials


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    a = record_library(n_trials=4, seed=3).save(tmp_path / "a.jsonl")
    b = record_library(n_trials=4, seed=3).save(tmp_path / "b.jsonl")
    assert a.read_bytes() == b.read_bytes()


def test_recording_is_unchanged_since_version_1(small: TrialLibrary) -> None:
    # the committed file was recorded by choicelfd 0.1 (record_library(6, seed=11)); today's
    # recording is the same library, step for step and number for number (the file it saves
    # is version 4 now, which spells the actions by position: tests/data/test_storage.py)
    assert TrialLibrary.load(V1_FILE) == small
    assert TrialLibrary.loads(small.dumps()) == small


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_trials": 0}, ValueError, "n_trials must be >= 1, got 0"),
        ({"n_trials": 2.5}, TypeError, "n_trials must be an int"),
        ({"seed": -1}, ValueError, "seed must be >= 0"),
        ({"strictness": "harsh"}, ValueError, "strictness"),
        ({"sensor_noise": -1.0}, ValueError, "sensor_noise"),
        ({"inconsistency": 2.0}, ValueError, "inconsistency"),
    ],
)
def test_record_bad_arguments(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        record_library(**{"n_trials": 1, **kwargs})


def test_cli_record(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lib.jsonl"
    png = tmp_path / "lib.png"
    assert (
        main(["record", "--trials", "3", "--seed", "0", "--out", str(out), "--plot", str(png)]) == 0
    )
    assert "recorded 3 trials" in capsys.readouterr().out
    assert TrialLibrary.load(out) == record_library(3, seed=0)
    assert png.stat().st_size > 1000
    assert main(["record", "--trials", "0", "--out", str(out)]) == 2
    assert "n_trials must be >= 1" in capsys.readouterr().err


def test_data_does_not_import_the_teachers() -> None:
    for path in Path(choicelfd.data.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n.startswith("choicelfd.teachers") for n in names), path.name


def test_the_old_import_says_where_recording_lives() -> None:
    with pytest.raises(ImportError, match=r"from choicelfd\.teachers import record_library"):
        from choicelfd.data import record_library  # noqa: F401


def test_a_task_library_is_recorded_with_the_tasks_teacher_and_oracle() -> None:
    pytest.importorskip("minigrid")
    from choicelfd.tasks.minigrid import minigrid_task
    from choicelfd.teachers import record_task_library

    task = minigrid_task("wall")
    lib = record_task_library(task, 3, seed=4)
    assert len(lib) == 3 and lib.n_features == 3 and lib.success_rate == 1.0
    assert lib.n_invalid_actions == 0  # the teacher picks among the optimal actions
    assert lib.config["task"] == "minigrid" and lib.config["action_names"][2] == "FORWARD"
    # trial i depends on (seed, i) alone: a longer library starts with the shorter one
    longer = record_task_library(task, 4, seed=4)
    assert all(np.array_equal(a.states, b.states) for a, b in zip(lib, longer, strict=False))
    assert [t.actions for t in lib] == [t.actions for t in longer][:3]
    with pytest.raises(ValueError, match="n_trials must be >= 1"):
        record_task_library(task, 0)
