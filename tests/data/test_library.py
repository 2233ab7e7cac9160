"""Recorded trial libraries: the Done-when figures, storage, determinism, errors, export."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from choicelfd.cli import main
from choicelfd.data import FORMAT_VERSION, Step, Trial, TrialLibrary, record_library
from choicelfd.envs import Action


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


def test_arrays_line_up(small: TrialLibrary) -> None:
    n = small.n_steps
    assert small.states.shape == small.true_states.shape == (n, 2)
    assert small.actions.shape == small.trial_indices.shape == (n,)
    assert small.valid_masks.shape == (n, 3)
    assert np.array_equal(small.states[: len(small[0])], small[0].states)
    assert isinstance(small[1:3], TrialLibrary) and len(small[1:3]) == 2


def test_trial_i_is_the_same_whatever_n_trials(small: TrialLibrary) -> None:
    bigger = record_library(n_trials=9, seed=11)
    assert bigger.trials[:6] == small.trials


def test_different_seeds_differ(small: TrialLibrary) -> None:
    assert record_library(n_trials=6, seed=12).trials != small.trials


def test_save_load_round_trip(small: TrialLibrary, tmp_path: Path) -> None:
    path = small.save(tmp_path / "lib.jsonl")
    assert TrialLibrary.load(path) == small


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    a = record_library(n_trials=4, seed=3).save(tmp_path / "a.jsonl")
    b = record_library(n_trials=4, seed=3).save(tmp_path / "b.jsonl")
    assert a.read_bytes() == b.read_bytes()


def test_file_format_is_documented_json_lines(small: TrialLibrary, tmp_path: Path) -> None:
    lines = small.save(tmp_path / "lib.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    assert header["format"] == "choicelfd-trials" and header["version"] == FORMAT_VERSION
    assert header["n_trials"] == len(lines) - 1 == 6
    trial = json.loads(lines[1])
    assert set(trial["steps"]) == {"state", "true_state", "action", "valid"}
    assert set(trial["steps"]["action"]) <= set("FLR")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.jsonl"
    path.write_text(text)
    return path


def test_truncated_file(small: TrialLibrary, tmp_path: Path) -> None:
    text = small.dumps()
    cut = _write(tmp_path, text[: len(text) // 2])
    with pytest.raises(ValueError, match=r"bad\.jsonl.*line \d+.*truncated"):
        TrialLibrary.load(cut)
    missing_lines = _write(tmp_path, "".join(text.splitlines(keepends=True)[:3]))
    with pytest.raises(ValueError, match=r"bad\.jsonl.*announces 6 trials.*has 2"):
        TrialLibrary.load(missing_lines)


def test_corrupted_line(small: TrialLibrary, tmp_path: Path) -> None:
    lines = small.dumps().splitlines(keepends=True)
    lines[2] = "#" + lines[2][1:]
    with pytest.raises(ValueError, match=r"bad\.jsonl: line 3: not valid JSON"):
        TrialLibrary.load(_write(tmp_path, "".join(lines)))


def test_missing_field(small: TrialLibrary, tmp_path: Path) -> None:
    lines = small.dumps().splitlines(keepends=True)
    obj = json.loads(lines[4])
    del obj["collided"]
    lines[4] = json.dumps(obj) + "\n"
    with pytest.raises(ValueError, match=r"bad\.jsonl: line 5: missing field 'collided'"):
        TrialLibrary.load(_write(tmp_path, "".join(lines)))


def test_bad_action_letter(small: TrialLibrary, tmp_path: Path) -> None:
    lines = small.dumps().splitlines(keepends=True)
    obj = json.loads(lines[1])
    obj["steps"]["action"] = "X" + obj["steps"]["action"][1:]
    lines[1] = json.dumps(obj) + "\n"
    with pytest.raises(ValueError, match=r"line 2: unknown action 'X'"):
        TrialLibrary.load(_write(tmp_path, "".join(lines)))


def test_wrong_version_and_format(small: TrialLibrary, tmp_path: Path) -> None:
    lines = small.dumps().splitlines(keepends=True)
    header = json.loads(lines[0])
    with pytest.raises(ValueError, match=r"line 1: format version 99 is not supported"):
        TrialLibrary.load(_write(tmp_path, json.dumps({**header, "version": 99}) + "\n"))
    with pytest.raises(ValueError, match=r"line 1: format is 'other'"):
        TrialLibrary.load(_write(tmp_path, json.dumps({**header, "format": "other"}) + "\n"))
    with pytest.raises(ValueError, match="empty"):
        TrialLibrary.load(_write(tmp_path, ""))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        TrialLibrary.load(tmp_path / "nope.jsonl")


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


def test_records_check_their_fields() -> None:
    with pytest.raises(ValueError, match="state"):
        Step((1.0,), (0.0, 0.0), Action.F, frozenset({Action.F}))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="valid_actions must not be empty"):
        Step((1.0, 0.0), (0.0, 0.0), Action.F, frozenset())
    with pytest.raises(ValueError, match="side"):
        Trial(steps=(), side=Action.F, collided=False)
    with pytest.raises(TypeError, match="trials"):
        TrialLibrary(("not a trial",))  # type: ignore[arg-type]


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


@pytest.mark.filterwarnings("ignore:`(code_permalink|author_email)` is set to None:UserWarning")
def test_minari_export(
    small: TrialLibrary, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    minari = pytest.importorskip("minari")
    pytest.importorskip("h5py")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = small.to_minari("choicelfd/obstacle/test-v0")
    assert dataset.total_episodes == len(small)
    assert dataset.total_steps == small.n_steps
    loaded = minari.load_dataset("choicelfd/obstacle/test-v0")
    episode = next(iter(loaded.iterate_episodes()))
    assert np.array_equal(episode.actions, small[0].actions)
    np.testing.assert_allclose(episode.observations[:-1], small[0].states)
    assert episode.rewards[-1] == 1.0 and episode.terminations[-1]
    assert episode.infos["valid_actions"].shape == (len(small[0]) + 1, 3)
    env = loaded.recover_environment()
    assert env.spec.id == "choicelfd/ObstacleAvoidance-v0"
