"""Recorded teacher trials of any :class:`~choicelfd.tasks.Task`: d-dimensional states, any actions.

:class:`~choicelfd.data.TrialLibrary` is the obstacle domain's library (2-D states in mm, the
actions F/L/R, the side passed on) and its file format says so. A :class:`TaskLibrary` holds the
same kind of record for any task: at each step the state the robot saw (a feature vector of any
length), the action the teacher demonstrated, and the oracle's valid and tolerated actions at the
true state (for evaluation only). It is what the Table I protocol replays on a third-party domain;
:func:`choicelfd.teachers.record_task_library` records one.

Actions are stored as positions in the task's ``actions``; :class:`TaskTrial` gives them back as
the task's own values (``IntEnum`` members, say).
"""

from __future__ import annotations

from collections.abc import Hashable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, SupportsIndex, overload

import numpy as np
from numpy.typing import NDArray

__all__ = ["TaskLibrary", "TaskTrial"]


@dataclass(frozen=True, eq=False)
class TaskTrial:
    """One recorded trial of a task (built on demand by :class:`TaskLibrary`).

    Attributes
    ----------
    index : int
        The trial's position in the recording (its seed stream).
    seed : int
        The seed the environment was reset with.
    states : ndarray of shape (n_steps, n_features)
        The states the robot saw (the learner's input).
    actions : tuple
        The teacher's action at each step (the task's action values).
    valid_actions, tolerated_actions : tuple of frozenset
        The oracle's valid actions at each step's true state, and those a lenient teacher lets
        pass (a superset).
    success : bool
        Whether the teacher's episode succeeded (the task's ``success``).
    truncated : bool
        Whether it was cut off (time limit or the task's ``max_steps``).
    """

    index: int
    seed: int
    states: NDArray[np.float64]
    actions: tuple[Hashable, ...]
    valid_actions: tuple[frozenset[Hashable], ...]
    tolerated_actions: tuple[frozenset[Hashable], ...]
    success: bool
    truncated: bool

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def n_valid(self) -> NDArray[np.int64]:
        """How many actions are valid at each step; more than one is an equivalent choice."""
        return np.array([len(v) for v in self.valid_actions], dtype=np.int64)


def _mask(actions: Sequence[Hashable], chosen: frozenset[Hashable], what: str) -> list[bool]:
    unknown = set(chosen) - set(actions)
    if unknown:
        raise ValueError(f"{what} {sorted(map(str, unknown))} are not among the task's actions")
    return [a in chosen for a in actions]


class TaskLibrary(Sequence[TaskTrial]):
    """A sequence of recorded trials of one task, kept as arrays.

    Parameters
    ----------
    actions : sequence of hashable
        The task's actions, in its order (``Task.actions``).
    trials : sequence of mapping
        Each with ``states`` (``(n, d)`` numbers, ``n >= 1``, the same ``d`` for every trial),
        ``actions`` (``n`` of ``actions``), ``valid`` and ``tolerated`` (``n`` sets of
        ``actions``), ``seed`` (int), ``success`` and ``truncated`` (bools).
    config : mapping, optional
        How the library was recorded (task name, seed, number of trials...).
    """

    __hash__ = None  # type: ignore[assignment]

    def __init__(
        self,
        actions: Sequence[Hashable],
        trials: Sequence[Mapping[str, Any]],
        config: Mapping[str, Any] | None = None,
    ) -> None:
        self.actions: tuple[Hashable, ...] = tuple(actions)
        if not self.actions or len(set(self.actions)) != len(self.actions):
            raise ValueError(f"actions must be distinct and non-empty; got {actions!r}")
        index = {a: i for i, a in enumerate(self.actions)}
        states, acts, valid, tolerated, lengths = [], [], [], [], []
        width: int | None = None
        for t, trial in enumerate(trials):
            x = np.asarray(trial["states"], dtype=np.float64)
            n = len(trial["actions"])
            if x.ndim != 2 or x.shape[0] != n or n < 1:
                raise ValueError(
                    f"trial {t}: states must have shape (n_steps, n_features) with one row per "
                    f"action and at least one step; got {x.shape} for {n} actions"
                )
            if width is None:
                width = x.shape[1]
            elif x.shape[1] != width:
                raise ValueError(f"trial {t}: {x.shape[1]} features, the first trial has {width}")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"trial {t}: states must be finite")
            if len(trial["valid"]) != n or len(trial["tolerated"]) != n:
                raise ValueError(f"trial {t}: valid and tolerated need one set per step")
            for a in trial["actions"]:
                if a not in index:
                    raise ValueError(f"trial {t}: action {a!r} is not among the task's actions")
            states.append(x)
            acts += [index[a] for a in trial["actions"]]
            valid += [_mask(self.actions, frozenset(v), "valid actions") for v in trial["valid"]]
            tolerated += [
                _mask(self.actions, frozenset(v) | frozenset(w), "tolerated actions")
                for v, w in zip(trial["tolerated"], trial["valid"], strict=True)
            ]
            lengths.append(n)
        k = len(self.actions)
        self._states = np.concatenate(states) if states else np.zeros((0, 0))
        self._actions = np.array(acts, dtype=np.int64)
        self._valid = np.array(valid, dtype=bool).reshape(-1, k)
        self._tolerated = np.array(tolerated, dtype=bool).reshape(-1, k)
        self._offsets = np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]).astype(np.int64)
        self._seeds = tuple(int(t["seed"]) for t in trials)
        self._success = np.array([bool(t["success"]) for t in trials], dtype=bool)
        self._truncated = np.array([bool(t["truncated"]) for t in trials], dtype=bool)
        self.config: dict[str, Any] = dict(config or {})

    def __len__(self) -> int:
        return len(self._seeds)

    @overload
    def __getitem__(self, i: SupportsIndex) -> TaskTrial: ...
    @overload
    def __getitem__(self, i: slice) -> Sequence[TaskTrial]: ...
    def __getitem__(self, i: SupportsIndex | slice) -> TaskTrial | Sequence[TaskTrial]:
        if isinstance(i, slice):
            return [self[j] for j in range(len(self))[i]]
        n = len(self)
        k = int(i)
        if not -n <= k < n:
            raise IndexError(f"trial index {k} out of range for a library of {n} trials")
        k %= n
        a, b = int(self._offsets[k]), int(self._offsets[k + 1])
        acts = self.actions
        return TaskTrial(
            index=k,
            seed=self._seeds[k],
            states=self._states[a:b].copy(),
            actions=tuple(acts[j] for j in self._actions[a:b]),
            valid_actions=tuple(
                frozenset(acts[j] for j in np.flatnonzero(m)) for m in self._valid[a:b]
            ),
            tolerated_actions=tuple(
                frozenset(acts[j] for j in np.flatnonzero(m)) for m in self._tolerated[a:b]
            ),
            success=bool(self._success[k]),
            truncated=bool(self._truncated[k]),
        )

    def __iter__(self) -> Iterator[TaskTrial]:
        return (self[i] for i in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TaskLibrary):
            return NotImplemented
        return (
            self.actions == other.actions
            and self.config == other.config
            and self._seeds == other._seeds
            and all(
                np.array_equal(getattr(self, k), getattr(other, k))
                for k in ("_states", "_actions", "_valid", "_tolerated", "_offsets")
            )
            and np.array_equal(self._success, other._success)
            and np.array_equal(self._truncated, other._truncated)
        )

    def __repr__(self) -> str:
        return f"TaskLibrary({len(self)} trials, {self.n_steps} steps, config={self.config!r})"

    @property
    def n_steps(self) -> int:
        """The number of steps over all trials."""
        return int(self._offsets[-1])

    @property
    def n_features(self) -> int:
        """The length of a state vector."""
        return int(self._states.shape[1])

    @property
    def states(self) -> NDArray[np.float64]:
        """Every state, trial after trial, shape ``(n_steps, n_features)`` (a copy)."""
        return self._states.copy()

    @property
    def valid_masks(self) -> NDArray[np.bool_]:
        """Which actions are valid at each step, shape ``(n_steps, n_actions)``."""
        return self._valid.copy()

    @property
    def multi_valid_fraction(self) -> float:
        """The share of steps where more than one action is valid."""
        return float(np.mean(self._valid.sum(axis=1) > 1)) if self.n_steps else 0.0

    @property
    def n_invalid_actions(self) -> int:
        """How many steps executed an action that is not among their valid actions."""
        rows = np.arange(self.n_steps)
        return int(np.count_nonzero(~self._valid[rows, self._actions]))

    @property
    def success_rate(self) -> float:
        """The share of the teacher's trials that succeeded."""
        return float(self._success.mean()) if len(self) else 0.0
