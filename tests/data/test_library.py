"""Trial libraries: steps, trials and their checks, the arrays, round trips, export."""

from __future__ import annotations

import copy
import io
import json
import pickle
from pathlib import Path

import joblib
import numpy as np
import pytest

from choicelfd.data import FORMAT_VERSION, Step, Trial, TrialLibrary
from choicelfd.envs import Action
from choicelfd.teachers import record_library

F, L, R = Action.F, Action.L, Action.R


@pytest.fixture(scope="module")
def small() -> TrialLibrary:
    return record_library(n_trials=6, seed=11)


def _session_like() -> TrialLibrary:
    # what a teaching session exports: no avoid distance, a mistake, an unfinished trial
    steps = (
        Step((1000.0, 3.5), (1001.0, 0.5), F, frozenset({F})),
        Step((900.0, 3.5), (901.0, 0.5), L, frozenset({F})),  # not valid: the teacher let it be
    )
    return TrialLibrary(
        (
            Trial(steps, L, collided=True, passed=False, index=0, seed=1),
            Trial(steps[:1], None, collided=False, passed=False, truncated=True, index=3),
        ),
        {"source": "test", "nested": {"a": [1, 2.5, None, True]}},
    )


def test_arrays_line_up(small: TrialLibrary) -> None:
    n = small.n_steps
    assert small.states.shape == small.true_states.shape == (n, 2)
    assert small.actions.shape == small.trial_indices.shape == (n,)
    assert small.valid_masks.shape == (n, 3)
    assert np.array_equal(small.states[: len(small[0])], small[0].states)
    assert np.array_equal(small.actions, np.concatenate([t.actions for t in small]))
    masks = np.array([[a in s.valid_actions for a in Action] for t in small for s in t.steps])
    assert np.array_equal(small.valid_masks, masks)
    assert np.array_equal(small.trial_indices, np.repeat(np.arange(6), [len(t) for t in small]))


def test_indexing_and_slicing(small: TrialLibrary) -> None:
    assert small[-1] == small.trials[5] and small[np.int64(2)] == small.trials[2]
    part = small[1:5:2]
    assert isinstance(part, TrialLibrary) and part.trials == (small[1], small[3])
    assert part.n_steps == len(small[1]) + len(small[3]) and part.config == small.config
    assert len(small[6:]) == 0 and small[6:].n_steps == 0
    with pytest.raises(IndexError, match="out of range"):
        small[6]
    assert list(small) == list(small.trials) and small[0] in small


def test_arrays_are_copies(small: TrialLibrary) -> None:
    states = small.states
    states[:] = 0.0
    assert small.states.any()


def test_rebuilding_from_trials_is_equal(small: TrialLibrary) -> None:
    assert TrialLibrary(small.trials, small.config) == small
    assert TrialLibrary(small.trials, {}) != small
    assert TrialLibrary(small.trials[:5], small.config) != small


def test_save_load_round_trip(small: TrialLibrary, tmp_path: Path) -> None:
    path = small.save(tmp_path / "lib.jsonl")
    assert TrialLibrary.load(path) == small
    assert TrialLibrary.loads(small.dumps()) == small
    assert path.read_text() == small.dumps()


def test_round_trip_of_a_session_like_library(tmp_path: Path) -> None:
    lib = _session_like()
    assert lib.n_invalid_actions == 1
    again = TrialLibrary.load(lib.save(tmp_path / "s.jsonl"))
    assert again == lib and again.trials == lib.trials
    assert again[1].index == 3 and again[1].avoid_distance is None and again[1].seed is None
    assert again.config == {"source": "test", "nested": {"a": [1, 2.5, None, True]}}


def test_empty_library_round_trip(tmp_path: Path) -> None:
    empty = TrialLibrary()
    again = TrialLibrary.load(empty.save(tmp_path / "e.jsonl"))
    assert again == empty and len(again) == 0 and again.states.shape == (0, 2)


def test_file_format_is_documented_json_lines(small: TrialLibrary, tmp_path: Path) -> None:
    lines = small.save(tmp_path / "lib.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    assert header["format"] == "choicelfd-trials" and header["version"] == FORMAT_VERSION == 4
    assert header["actions"] == ["F", "L", "R"] and header["tolerated"] is False
    assert header["n_features"] == header["n_true_features"] == 2
    assert header["n_trials"] == len(lines) - 1 == 6
    assert header["n_steps"] == small.n_steps and header["n_invalid_actions"] == 0
    line = json.loads(lines[1])
    assert set(line) == {"sha256", "trial"}
    trial = line["trial"]
    assert set(trial["steps"]) == {"state", "true_state", "action", "valid"}
    assert trial["invalid_steps"] == []  # the simulated teacher never errs
    assert set(trial["steps"]["action"]) <= {0, 1, 2}  # positions in the header's actions
    assert set(trial["steps"]["valid"]) <= set(range(1, 8))  # bitmasks of them
    assert trial["side"] in ("L", "R", None)


def test_config_must_be_json_data() -> None:
    with pytest.raises(ValueError, match="config must be JSON data"):
        TrialLibrary((), {"x": float("nan")})
    with pytest.raises(ValueError, match="config must be JSON data"):
        TrialLibrary((), {"x": object()})
    assert TrialLibrary((), {"t": (1, 2)}).config == {"t": [1, 2]}  # stored as its JSON


def test_records_check_their_fields() -> None:
    with pytest.raises(ValueError, match="state must be a non-empty vector"):
        Step((), (0.0, 0.0), F, frozenset({F}))
    with pytest.raises(ValueError, match="valid_actions must not be empty"):
        Step((1.0, 0.0), (0.0, 0.0), F, frozenset())
    with pytest.raises(ValueError, match="tolerated_actions must hold every valid action"):
        Step((1.0, 0.0), None, F, frozenset({F, L}), frozenset({F}))
    with pytest.raises(TypeError, match="trials"):
        TrialLibrary(("not a trial",))  # type: ignore[arg-type]
    # A library holds one task: states of one length, its actions, a side among them.
    one, two = Step((1.0, 0.0), None, F, {F}), Step((1.0,), None, F, {F})
    with pytest.raises(ValueError, match=r"same length; got lengths \[1, 2\]"):
        TrialLibrary([Trial((one, two))])
    with pytest.raises(ValueError, match="side 'up' is not among the library's actions"):
        TrialLibrary([Trial((one,), side="up")])
    with pytest.raises(ValueError, match="not the obstacle domain's F, L, R: pass the task's"):
        TrialLibrary([Trial((Step((1.0,), None, "up", {"up"}),))])


@pytest.mark.parametrize("state", [("1.5", "2.0"), (True, 1.0), "12", (1.0, False)])
def test_a_state_must_be_numbers(state: object) -> None:
    with pytest.raises(TypeError, match="state must be a vector of numbers"):
        Step(state, (0.0, 0.0), F, frozenset({F}))  # type: ignore[arg-type]


def test_a_trial_cannot_pass_and_collide() -> None:
    with pytest.raises(ValueError, match="cannot both pass and collide"):
        Trial(steps=(), side=None, collided=True, passed=True)
    with pytest.raises(TypeError, match="collided must be a bool"):
        Trial(steps=(), side=None, collided="no")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="index must be an int in 0"):
        Trial(steps=(), side=None, collided=False, index=-1)
    with pytest.raises(ValueError, match="avoid_distance must be finite"):
        Trial(steps=(), side=None, collided=False, avoid_distance=float("inf"))


def test_trial_indices_must_differ(small: TrialLibrary) -> None:
    with pytest.raises(ValueError, match="trials 0 and 6 have the same index 0"):
        TrialLibrary(small.trials + small.trials[:1])


@pytest.mark.parametrize("how", ["pickle", "deepcopy", "joblib"])
def test_records_survive_pickle_deepcopy_joblib(small: TrialLibrary, how: str) -> None:
    items = (small, _session_like(), small[0], small[0].steps[0])
    if how == "pickle":
        again = pickle.loads(pickle.dumps(items))
    elif how == "deepcopy":
        again = copy.deepcopy(items)
    else:
        buf = io.BytesIO()
        joblib.dump(items, buf)
        buf.seek(0)
        again = joblib.load(buf)
    assert again == items
    assert again[0].dumps() == small.dumps()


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
