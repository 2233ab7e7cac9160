"""A task's trials read as records: :class:`TaskLibrary`, a view of the one library.

There is one library of recorded trials, :class:`~choicelfd.data.TrialLibrary`, for any task.
:class:`TaskLibrary` holds one, built from plain mappings (one per trial), and gives its trials
back as :class:`TaskTrial` records: the interface :func:`choicelfd.teachers.record_task_library`
and the Table I protocol on a task (:class:`~choicelfd.experiments.Table1Config`) were
written against. It adds no storage of its own: its :attr:`~TaskLibrary.library` saves and loads
as any library does.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, SupportsIndex, overload

import numpy as np
from numpy.typing import NDArray

from choicelfd.data.library import Step, Trial, TrialLibrary

__all__ = ["TaskLibrary", "TaskTrial"]


@dataclass(frozen=True, eq=False)
class TaskTrial:
    """One recorded trial of a task, as :class:`TaskLibrary` gives it back.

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


def _trial(
    t: int, trial: Mapping[str, Any], index: dict[Hashable, int], width: int | None
) -> Trial:
    x = np.asarray(trial["states"], dtype=np.float64)
    n = len(trial["actions"])
    if x.ndim != 2 or x.shape[0] != n or n < 1:
        raise ValueError(
            f"trial {t}: states must have shape (n_steps, n_features) with one row per action "
            f"and at least one step; got {x.shape} for {n} actions"
        )
    if width is not None and x.shape[1] != width:
        raise ValueError(f"trial {t}: {x.shape[1]} features, the first trial has {width}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"trial {t}: states must be finite")
    if len(trial["valid"]) != n or len(trial["tolerated"]) != n:
        raise ValueError(f"trial {t}: valid and tolerated need one set per step")
    for a in trial["actions"]:
        if a not in index:
            raise ValueError(f"trial {t}: action {a!r} is not among the task's actions")
    steps = tuple(
        Step(tuple(s), None, a, frozenset(v), frozenset(v) | frozenset(w))
        for s, a, v, w in zip(x, trial["actions"], trial["valid"], trial["tolerated"], strict=True)
    )
    success, truncated = bool(trial["success"]), bool(trial["truncated"])
    return Trial(
        steps,
        passed=success,
        collided=not (success or truncated),
        truncated=truncated,
        index=t,
        seed=int(trial["seed"]),
    )


class TaskLibrary(Sequence[TaskTrial]):
    """A task's :class:`~choicelfd.data.TrialLibrary`, built from mappings, read as
    :class:`TaskTrial` records.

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

    Notes
    -----
    The trials are held by :attr:`library`, the one kind of library; this class only reads
    them back in the form above. :meth:`save` writes that library; load it again with
    ``TaskLibrary.of(TrialLibrary.load(path, actions=task.actions))``.
    """

    __hash__ = None  # type: ignore[assignment]

    def __init__(
        self,
        actions: Sequence[Hashable],
        trials: Sequence[Mapping[str, Any]],
        config: Mapping[str, Any] | None = None,
    ) -> None:
        values = tuple(actions)
        if not values or len(set(values)) != len(values):
            raise ValueError(f"actions must be distinct and non-empty; got {actions!r}")
        index = {a: i for i, a in enumerate(values)}
        built: list[Trial] = []
        for t, trial in enumerate(trials):
            width = len(built[0].steps[0].state) if built else None
            built.append(_trial(t, trial, index, width))
        self._library = TrialLibrary(built, config, actions=values)

    @classmethod
    def of(cls, library: TrialLibrary) -> TaskLibrary:
        """``library`` read as :class:`TaskTrial` records."""
        if not isinstance(library, TrialLibrary):
            raise TypeError(f"library must be a TrialLibrary; got {type(library).__name__}")
        out = cls.__new__(cls)
        out._library = library
        return out

    @property
    def library(self) -> TrialLibrary:
        """The trials, as the one kind of library."""
        return self._library

    @property
    def actions(self) -> tuple[Hashable, ...]:
        """The task's actions, in its order."""
        return self._library.action_values

    @property
    def config(self) -> dict[str, Any]:
        """How the library was recorded (JSON data)."""
        return self._library.config

    def __getattr__(self, name: str) -> Any:
        # the arrays and counts of the library: n_steps, n_features, states, valid_masks,
        # multi_valid_fraction, n_invalid_actions, success_rate, save, dumps...
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._library, name)

    def _task_trial(self, k: int) -> TaskTrial:
        trial = self._library[k]
        return TaskTrial(
            index=trial.index,
            seed=int(trial.seed or 0),
            states=trial.states,
            actions=tuple(s.action for s in trial.steps),
            valid_actions=trial.valid_actions,
            tolerated_actions=tuple(s.tolerated_actions or s.valid_actions for s in trial.steps),
            success=trial.passed,
            truncated=trial.truncated,
        )

    def __len__(self) -> int:
        return len(self._library)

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
        return self._task_trial(k % n)

    def __iter__(self) -> Iterator[TaskTrial]:
        return (self._task_trial(i) for i in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, TaskLibrary):
            return self._library == other._library
        if isinstance(other, TrialLibrary):
            return self._library == other
        return NotImplemented

    def __repr__(self) -> str:
        n = self._library.n_steps
        return f"TaskLibrary({len(self)} trials, {n} steps, config={self.config!r})"
