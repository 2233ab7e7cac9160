"""A task's recorded library: d-dimensional states, the task's actions, the oracle's sets."""

from __future__ import annotations

from enum import IntEnum

import numpy as np
import pytest

from choicelfd.data import TaskLibrary


class Move(IntEnum):
    UP = 0
    DOWN = 1
    STAY = 2


def _trial(n: int, d: int = 4, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    actions = [Move(int(a)) for a in rng.integers(0, 3, n)]
    valid = [frozenset({a}) if i % 2 else frozenset({a, Move.STAY}) for i, a in enumerate(actions)]
    return {
        "states": rng.normal(size=(n, d)),
        "actions": actions,
        "valid": valid,
        "tolerated": valid,
        "seed": seed,
        "success": seed % 2 == 0,
        "truncated": False,
    }


def test_a_library_gives_back_its_trials_as_recorded() -> None:
    raw = [_trial(5, seed=0), _trial(3, seed=1)]
    lib = TaskLibrary(tuple(Move), raw, {"task": "toy"})
    assert len(lib) == 2 and lib.n_steps == 8 and lib.n_features == 4
    t = lib[1]
    assert np.array_equal(t.states, raw[1]["states"]) and t.actions == tuple(raw[1]["actions"])
    assert all(isinstance(a, Move) for a in t.actions)
    assert t.valid_actions == tuple(raw[1]["valid"]) and t.seed == 1 and not t.success
    assert list(t.n_valid) == [len(v) for v in raw[1]["valid"]]
    several = sum(len(v) > 1 for r in raw for v in r["valid"])
    assert lib.multi_valid_fraction == several / 8 and lib.success_rate == 0.5
    assert lib.n_invalid_actions == 0 and lib[-1].index == 1
    assert lib == TaskLibrary(tuple(Move), raw, {"task": "toy"}) != TaskLibrary(tuple(Move), raw)


def test_bad_trials_are_refused_with_the_trial_named() -> None:
    bad = _trial(3)
    bad["states"] = bad["states"][:2]
    with pytest.raises(ValueError, match="trial 0: states must have shape"):
        TaskLibrary(tuple(Move), [bad])
    other = _trial(3, d=2, seed=1)
    with pytest.raises(ValueError, match="trial 1: 2 features, the first trial has 4"):
        TaskLibrary(tuple(Move), [_trial(3), other])
    odd = _trial(2)
    odd["actions"] = ["JUMP", Move.UP]
    with pytest.raises(ValueError, match="'JUMP' is not among the task's actions"):
        TaskLibrary(tuple(Move), [odd])
    with pytest.raises(IndexError, match="out of range"):
        TaskLibrary(tuple(Move), [_trial(2)])[3]
