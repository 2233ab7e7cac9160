"""One library for any task: states of any length, any actions, saved as format version 4."""

from __future__ import annotations

import json
from enum import IntEnum
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from library_helpers import flip_bits

from choicelfd.data import Step, TaskLibrary, Trial, TrialLibrary


class Move(IntEnum):
    UP = 0
    DOWN = 1
    STAY = 2


NAMES = ("north", "south", "east", "west", "wait")


def _grid_library(n_trials: int = 3, d: int = 3, seed: int = 0) -> TrialLibrary:
    """A task with five named actions, 3-number states, no true state, tolerated sets."""
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(n_trials):
        steps = []
        for _ in range(int(rng.integers(1, 6))):
            a = NAMES[int(rng.integers(5))]
            valid = {a} if rng.random() < 0.5 else {a, "wait"}
            steps.append(Step(tuple(rng.normal(size=d)), None, a, valid, valid | {"east"}))
        trials.append(
            Trial(
                tuple(steps),
                side="east" if i % 2 else None,
                passed=i % 3 == 0,
                truncated=i % 3 == 2,
                index=i,
                seed=100 + i,
                final_state=tuple(rng.normal(size=d)),
            )
        )
    return TrialLibrary(trials, {"task": "grid"}, actions=NAMES)


def test_a_library_of_any_task_round_trips(tmp_path: Path) -> None:
    lib = _grid_library()
    assert lib.n_features == 3 and lib.action_names == NAMES
    assert lib.valid_masks.shape == lib.tolerated_masks.shape == (lib.n_steps, 5)
    assert (lib.tolerated_masks >= lib.valid_masks).all() and lib.tolerated_masks[:, 2].all()
    with pytest.raises(ValueError, match="no true states"):
        _ = lib.true_states
    path = lib.save(tmp_path / "grid.jsonl")
    again = TrialLibrary.load(path)
    assert again == lib and again.trials == lib.trials
    assert again[1].side == "east" and again[0].steps[0].tolerated_actions >= {"east"}
    assert again[0].final_true_state is None and len(again[0].final_state) == 3
    header = json.loads(path.read_text().splitlines()[0])
    assert (header["n_features"], header["n_true_features"], header["tolerated"]) == (3, 0, True)


def test_a_task_library_is_one_of_them(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    raw = [
        {
            "states": rng.normal(size=(4, 5)),
            "actions": [Move.UP, Move.STAY, Move.DOWN, Move.UP],
            "valid": [{Move.UP}, {Move.STAY, Move.UP}, {Move.DOWN}, {Move.UP}],
            "tolerated": [{Move.UP, Move.STAY}, {Move.STAY}, {Move.DOWN}, {Move.UP}],
            "seed": 7,
            "success": True,
            "truncated": False,
        }
    ]
    lib = TaskLibrary(tuple(Move), raw, {"task": "toy"})
    assert isinstance(lib.library, TrialLibrary) and lib.actions == tuple(Move)
    path = lib.save(tmp_path / "toy.jsonl")
    loaded = TrialLibrary.load(path, actions=tuple(Move))
    assert loaded == lib.library and TaskLibrary.of(loaded) == lib
    assert loaded[0].steps[1].action is Move.STAY
    assert TrialLibrary.load(path)[0].steps[1].action == "STAY"  # without the task: by name
    assert lib[0].tolerated_actions[1] == frozenset({Move.STAY, Move.UP})  # with the valid ones
    assert lib.n_steps == 4 and lib.n_features == 5 and lib.success_rate == 1.0
    with pytest.raises(ValueError, match=r"names the actions \['UP', 'DOWN', 'STAY'\]"):
        TrialLibrary.load(path, actions=("a", "b"))


def test_masks_stay_compact() -> None:
    lib = _grid_library()
    assert lib._cols["valid"].dtype == np.uint8 and lib._cols["actions"].dtype == np.int8
    many = tuple(f"a{i}" for i in range(40))
    wide = TrialLibrary([Trial((Step((0.0,), None, "a39", {"a39"}),))], actions=many)
    assert wide._cols["valid"].dtype == np.uint64 and wide.valid_masks[0, 39]
    with pytest.raises(ValueError, match="1 to 64 distinct actions"):
        TrialLibrary((), actions=tuple(range(65)))


def _v4(lib: TrialLibrary) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    header, *lines = (json.loads(line) for line in lib.dumps().splitlines())
    return header, [line["trial"] for line in lines]


def _signed(header: dict[str, Any], trials: list[dict[str, Any]]) -> str:
    """Sign edited trials again, as a writer would, so only the edit itself is wrong."""
    import hashlib

    def dump(obj: Any) -> str:
        return json.dumps(obj, sort_keys=True, separators=(",", ":"))

    payloads = [dump(t) for t in trials]
    digests = [hashlib.sha256(p.encode()).hexdigest() for p in payloads]
    head = {k: v for k, v in header.items() if k != "sha256"}
    head["trials_sha256"] = hashlib.sha256("".join(digests).encode()).hexdigest()
    head["sha256"] = hashlib.sha256(dump(head).encode()).hexdigest()
    lines = [dump(head)] + [
        f'{{"sha256":"{d}","trial":{p}}}' for d, p in zip(digests, payloads, strict=True)
    ]
    return "\n".join(lines) + "\n"


def test_the_test_signer_matches_the_writer() -> None:
    lib = _grid_library()
    assert _signed(*_v4(lib)) == lib.dumps()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda h, t: t[0]["steps"]["action"].__setitem__(0, 5), r"action of step 0 is 5"),
        (lambda h, t: t[0]["steps"]["action"].__setitem__(0, "north"), r"action of step 0"),
        (lambda h, t: t[0]["steps"]["valid"].__setitem__(0, 0), r"valid actions of step 0 are 0"),
        (lambda h, t: t[0]["steps"]["valid"].__setitem__(0, 32), r"valid actions of step 0 are 32"),
        (
            lambda h, t: t[0]["steps"]["tolerated"].__setitem__(0, 0),
            r"tolerated actions of step 0 are 0",
        ),
        (lambda h, t: t[0]["steps"]["state"].__setitem__(0, [1.0]), r"state of step 0 is \[1.0\]"),
        (lambda h, t: t[0]["steps"]["state"].__setitem__(0, ["1", 2, 3]), r"state of step 0"),
        (lambda h, t: t[0].__setitem__("side", "up"), r"field 'side' is 'up', expected 'north'"),
        (lambda h, t: t[0].__setitem__("final_state", [1.0]), r"'final_state' is \[1.0\]"),
        (lambda h, t: t[0]["steps"].pop("tolerated"), r"missing field 'tolerated' in steps"),
        (lambda h, t: t[0]["steps"].__setitem__("true_state", []), r"unknown field 'true_state'"),
        (lambda h, t: h.__setitem__("actions", ["a", "a", "b", "c", "d"]), r"field 'actions'"),
        (lambda h, t: h.__setitem__("n_features", 0), r"'n_features' is 0"),
        (lambda h, t: h.__setitem__("tolerated", "yes"), r"field 'tolerated' is 'yes'"),
    ],
)
def test_a_broken_rule_of_version_4_is_refused(tmp_path: Path, edit: Any, match: str) -> None:
    header, trials = _v4(_grid_library())
    edit(header, trials)
    path = tmp_path / "bad.jsonl"
    path.write_text(_signed(header, trials))
    with pytest.raises(ValueError, match=match) as info:
        TrialLibrary.load(path)
    assert str(info.value).startswith(f"{path}: line ")


def test_a_step_not_valid_must_be_declared_in_version_4(tmp_path: Path) -> None:
    header, trials = _v4(_grid_library())
    steps = trials[0]["steps"]
    steps["valid"][0] = 1 << ((steps["action"][0] + 1) % 5)  # the action is no longer valid
    steps["tolerated"][0] |= steps["valid"][0]
    path = tmp_path / "bad.jsonl"
    path.write_text(_signed(header, trials))
    with pytest.raises(ValueError, match=r"line 2: step 0's action '\w+' is not among its valid"):
        TrialLibrary.load(path)
    trials[0]["invalid_steps"] = [0]
    header["n_invalid_actions"] = 1
    path.write_text(_signed(header, trials))
    assert TrialLibrary.load(path).n_invalid_actions == 1


def test_single_bit_flips_of_version_4_never_load_different_data(tmp_path: Path) -> None:
    data = _grid_library(n_trials=2).dumps().encode()
    assert flip_bits(tmp_path / "flip.jsonl", data) == {"same": 0, "refused": 400}
