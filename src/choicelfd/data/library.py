"""Recorded demonstration trials of any task: steps, trials, libraries, their storage and export.

The paper's experiment (section VI) replays "50 complete demonstration trials" in random orders,
"providing a consistent library of training points". A :class:`TrialLibrary` holds such trials
for any :class:`~choicelfd.tasks.Task`: at each step the state the robot saw (a vector of any
length), where it truly was (when the domain knows it), the action the teacher demonstrated and
the oracle's valid actions there (and, when recorded, the ones a lenient teacher lets pass). The
obstacle domain's libraries (:func:`choicelfd.teachers.record_library`), a task's
(:func:`choicelfd.teachers.record_task_library`) and a teaching session's export
(:meth:`choicelfd.web.session.SessionStore.to_library`) are all this one kind.

:meth:`TrialLibrary.save` and :meth:`TrialLibrary.load` store a library as JSON Lines. A library
keeps its steps as compact arrays; :class:`Trial` and :class:`Step` objects are made when asked
for.

File format ``choicelfd-trials``, version 4
-------------------------------------------
UTF-8 JSON Lines, one JSON object per line, keys sorted, no spaces, ``\\n`` line ends:

* line 1, the header: ``{"actions": [...], "config": {...}, "format": "choicelfd-trials",
  "n_features": d, "n_invalid_actions": K, "n_steps": M, "n_trials": N, "n_true_features": e,
  "sha256": "...", "tolerated": false, "trials_sha256": "...", "version": 4}``. ``actions``
  names the library's actions (1 to 64 distinct strings), in the task's order; ``config`` holds
  how the library was recorded; ``n_features`` is the length of a state, ``n_true_features``
  that of a true state (0 when the library has none) and ``tolerated`` whether the steps say
  which actions a lenient teacher lets pass. ``n_steps`` counts the steps of all trials and
  ``n_invalid_actions`` those whose action is not among their valid actions. ``sha256`` is the
  hex SHA-256 of the header written without its ``sha256`` key (same rules), and
  ``trials_sha256`` the SHA-256 of the trial lines' ``sha256`` values, their 64 hex characters
  one after the other.
* lines 2 to N + 1, one trial each, exactly ``{"sha256":"<64 hex>","trial":T}`` where ``T`` is
  the trial's JSON object and ``sha256`` the SHA-256 of ``T``'s bytes as written. ``T`` holds
  ``index`` (an int >= 0, unique in the library), ``seed`` (the int the environment was reset
  with, or null), ``side`` (the name of the binding action the trial committed to, or null),
  ``passed`` (the trial succeeded), ``collided`` (it ended in a failure), ``truncated`` (bools;
  never both passed and collided), ``avoid_distance`` (the obstacle teacher's own draw, mm, or
  null), ``final_state`` and ``final_true_state`` (the state after the last step, or null),
  ``invalid_steps`` (the increasing indices of the trial's steps whose action is not among
  their valid actions) and ``steps``, an object of equal-length columns: ``state`` (lists of
  ``n_features`` finite numbers), ``true_state`` (only when ``n_true_features`` > 0), ``action``
  (each step's action as its position in ``actions``), ``valid`` (each step's valid actions as
  a bitmask: bit ``i`` for ``actions[i]``) and ``tolerated`` (only when the header says so; a
  bitmask holding ``valid``'s bits).

Floats are written with Python's shortest round-trip repr, so a reloaded library is equal to the
saved one, and the same recording gives the same bytes. Loading checks every checksum and every
rule above, and refuses a file that breaks one with a :class:`ValueError` naming the file, the line
and the problem: a changed byte anywhere in a version 2, 3 or 4 file is caught.

Versions 1 to 3 (choicelfd 0.1 and the obstacle domain's libraries since) still load, with every
rule their version checked, as libraries of the actions F, L, R (:mod:`choicelfd.data._legacy`;
a version 1 file cannot declare a step whose action is not valid, and loads such steps with a
``UserWarning`` naming the first). :meth:`TrialLibrary.save` writes version 4.
"""

from __future__ import annotations

import io
import json
import logging
import operator
import os
from collections.abc import Hashable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsIndex, overload

import numpy as np
from numpy.typing import NDArray

from choicelfd.data import _storage
from choicelfd.data._columns import columns_of, same, take
from choicelfd.data._jsonl import FORMAT_NAME, FORMAT_VERSION, MAX_ACTIONS, READ_VERSIONS
from choicelfd.data._legacy import NAMES as OBSTACLE_NAMES
from choicelfd.envs.domain import Action

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "READ_VERSIONS", "Step", "Trial", "TrialLibrary"]

logger = logging.getLogger(__name__)

_MAX_INDEX = 2**63 - 1
#: The obstacle domain's actions: the default of a library whose steps name no others.
OBSTACLE_ACTIONS: tuple[Action, ...] = tuple(Action)


def _vector(value: Any, name: str) -> tuple[float, ...]:
    """``value`` as a non-empty tuple of finite floats (not strings, not bools)."""
    if isinstance(value, (str, bytes)) or (
        isinstance(value, (list, tuple))
        and any(isinstance(v, (bool, np.bool_, str)) for v in value)
    ):
        raise TypeError(f"{name} must be a vector of numbers, got {value!r}")
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iuf":
            raise TypeError
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a vector of numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a non-empty vector of finite numbers, got {value!r}")
    return tuple(float(v) for v in arr)


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {value!r} ({type(value).__name__})")
    return bool(value)


def _int_or_none(value: Any, name: str, minimum: int | None = None) -> int | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r} ({type(value).__name__})")
    if minimum is not None and not minimum <= value <= _MAX_INDEX:
        raise ValueError(f"{name} must be an int in {minimum}..2**63-1, got {value!r}")
    return int(value)


def _finite_or_none(value: Any, name: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


def _actions(values: Any, name: str) -> frozenset[Hashable]:
    try:
        out = frozenset(values)
    except TypeError:
        raise TypeError(f"{name} must be a set of actions, got {values!r}") from None
    if any(isinstance(a, (bool, np.bool_)) for a in out):
        raise TypeError(f"{name} must be actions, not bools: got {values!r}")
    return out


@dataclass(frozen=True)
class Step:
    """One recorded decision: what the robot saw, where it was, what the teacher did.

    Parameters
    ----------
    state : sequence of float
        What the robot saw (the learner's input): the obstacle domain's noisy ``(x, y)`` in mm,
        or a task's features.
    true_state : sequence of float or None
        Where the robot truly was, when the domain knows it (the obstacle domain's true
        ``(x, y)``).
    action : hashable
        The action executed: the teacher's demonstration (or, in a teaching session, the robot's
        own action that the teacher let stand).
    valid_actions : frozenset
        The oracle's valid actions at the true state (:func:`~choicelfd.envs.valid_actions`).
    tolerated_actions : frozenset, optional
        The actions a lenient teacher lets pass there (a superset of ``valid_actions``), when
        recorded.
    """

    state: tuple[float, ...]
    true_state: tuple[float, ...] | None
    action: Any  # one of the task's actions (an ``Action`` in the obstacle domain)
    valid_actions: frozenset[Hashable]
    tolerated_actions: frozenset[Hashable] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "state", _vector(self.state, "state"))
        if self.true_state is not None:
            object.__setattr__(self, "true_state", _vector(self.true_state, "true_state"))
        if isinstance(self.action, (bool, np.bool_)) or not isinstance(self.action, Hashable):
            raise ValueError(f"action must be one of the task's actions, got {self.action!r}")
        valid = _actions(self.valid_actions, "valid_actions")
        if not valid:
            raise ValueError("valid_actions must not be empty")
        object.__setattr__(self, "valid_actions", valid)
        if self.tolerated_actions is not None:
            tolerated = _actions(self.tolerated_actions, "tolerated_actions")
            if not valid <= tolerated:
                raise ValueError("tolerated_actions must hold every valid action")
            object.__setattr__(self, "tolerated_actions", tolerated)

    @classmethod
    def _trusted(cls, *fields: Any) -> Step:
        # Fields already checked (a library's own columns): skip __post_init__.
        step = object.__new__(cls)
        names = ("state", "true_state", "action", "valid_actions", "tolerated_actions")
        step.__dict__.update(zip(names, fields, strict=True))
        return step

    @property
    def n_valid(self) -> int:
        """How many actions are valid here; more than one is an equivalent choice."""
        return len(self.valid_actions)

    @property
    def action_is_valid(self) -> bool:
        """Whether :attr:`action` is one of :attr:`valid_actions`."""
        return self.action in self.valid_actions


@dataclass(frozen=True)
class Trial:
    """One demonstration trial: the steps from the start to its end.

    Parameters
    ----------
    steps : tuple of Step
        The decisions, in order.
    side : hashable or None
        The binding action the trial committed to (the obstacle domain's side, ``Action.L`` or
        ``Action.R``); ``None`` if it never took one.
    collided, passed, truncated : bool
        How the trial ended: in a failure (the obstacle domain: hitting the post), a success,
        or cut off; a trial cannot both pass and collide.
    index : int
        The trial's position in its library (>= 0; unique within a library).
    seed : int or None
        The seed the environment was reset with.
    avoid_distance : float or None
        The obstacle teacher's avoidance distance for this trial, mm.
    final_state, final_true_state : sequence of float or None
        The state and the true state after the last step.
    """

    steps: tuple[Step, ...]
    side: Any = None  # one of the task's actions, or None (``Action.L``/``R`` for the obstacle)
    collided: bool = False
    passed: bool = True
    truncated: bool = False
    index: int = 0
    seed: int | None = None
    avoid_distance: float | None = None
    final_state: tuple[float, ...] | None = None
    final_true_state: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        steps = tuple(self.steps)
        if not all(isinstance(s, Step) for s in steps):
            raise TypeError("steps must be a sequence of choicelfd.data.Step")
        object.__setattr__(self, "steps", steps)
        if isinstance(self.side, (bool, np.bool_)):
            raise ValueError(f"side must be an action or None, got {self.side!r}")
        for name in ("collided", "passed", "truncated"):
            object.__setattr__(self, name, _flag(getattr(self, name), name))
        if self.passed and self.collided:
            raise ValueError("a trial cannot both pass and collide: passed and collided are True")
        if self.index is None:
            raise TypeError("index must be an int, got None")
        object.__setattr__(self, "index", _int_or_none(self.index, "index", 0))
        object.__setattr__(self, "seed", _int_or_none(self.seed, "seed"))
        avoid = _finite_or_none(self.avoid_distance, "avoid_distance")
        object.__setattr__(self, "avoid_distance", avoid)
        for name in ("final_state", "final_true_state"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _vector(value, name))

    @classmethod
    def _trusted(cls, **fields: Any) -> Trial:
        trial = object.__new__(cls)
        trial.__dict__.update(fields)
        return trial

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def success(self) -> bool:
        """Whether the trial succeeded (:attr:`passed`)."""
        return self.passed

    @property
    def states(self) -> NDArray[np.float64]:
        """The states the robot saw, shape ``(n_steps, n_features)``."""
        width = len(self.steps[0].state) if self.steps else 2
        return np.array([s.state for s in self.steps], dtype=float).reshape(-1, width)

    @property
    def actions(self) -> NDArray[Any]:
        """The demonstrated actions, shape ``(n_steps,)`` (ints where the actions are ints)."""
        values = [s.action for s in self.steps]
        if all(isinstance(a, (int, np.integer)) for a in values):
            return np.array(values, dtype=np.int64)
        return np.array(values, dtype=object)

    @property
    def valid_actions(self) -> tuple[frozenset[Hashable], ...]:
        """The valid actions of each step."""
        return tuple(s.valid_actions for s in self.steps)


def _json_config(config: Any) -> dict[str, Any]:
    if not isinstance(config, Mapping):
        raise TypeError(f"config must be a mapping, got {type(config).__name__}")
    try:
        text = json.dumps(dict(config), sort_keys=True, allow_nan=False)
        out: dict[str, Any] = json.loads(text)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ValueError(
            f"config must be JSON data (str keys; str, finite numbers, bools, None, lists and "
            f"mappings of them): {exc}"
        ) from None
    return out


def _vocabulary(
    trials: Sequence[Trial], actions: Sequence[Hashable] | None, names: Sequence[str] | None
) -> tuple[tuple[Hashable, ...], tuple[str, ...]]:
    """The library's actions and their names (default: the obstacle domain's F, L, R)."""
    values = OBSTACLE_ACTIONS if actions is None else tuple(actions)
    if not values or len(set(values)) != len(values) or len(values) > MAX_ACTIONS:
        raise ValueError(
            f"actions must be 1 to {MAX_ACTIONS} distinct actions; got {list(values)!r}"
        )
    if names is None:
        names = tuple(str(getattr(a, "name", a)) for a in values)
    names = tuple(names)
    if (
        len(names) != len(values)
        or not all(isinstance(n, str) and n for n in names)
        or len(set(names)) != len(names)
    ):
        raise ValueError(f"action_names must be distinct names, one per action; got {names!r}")
    if actions is None:
        unknown = {s.action for t in trials for s in t.steps} - set(values)
        if unknown:
            raise ValueError(
                f"the steps hold actions {sorted(map(repr, unknown))} that are not the obstacle "
                "domain's F, L, R: pass the task's actions (TrialLibrary(trials, actions=...))"
            )
    return values, names


class TrialLibrary(Sequence[Trial]):
    """A sequence of recorded trials of one task, with all the steps as arrays.

    Parameters
    ----------
    trials : sequence of Trial
        Their ``index`` values must differ; every state has the same length, and every step a
        true state, or none does (likewise tolerated actions).
    config : mapping
        How the library was recorded (the keyword arguments of
        :func:`~choicelfd.teachers.record_library`); JSON data, stored as its JSON round trip
        (tuples become lists).
    actions : sequence of hashable, optional
        The task's actions, in its order (``Task.actions``). Default: the obstacle domain's
        ``Action.F``, ``Action.L``, ``Action.R``.
    action_names : sequence of str, optional
        Their names, as the file stores them (default: each action's ``name``, or its ``str``).

    Notes
    -----
    The steps are kept as arrays; ``library[i]`` and iteration build :class:`Trial` objects on
    demand, so a library of millions of steps stays small in memory. Actions are kept as their
    positions in :attr:`action_values` (:attr:`actions`); for the obstacle domain those are the
    ``Action`` values.
    """

    __hash__ = None  # type: ignore[assignment]  # the config is a dict

    def __init__(
        self,
        trials: Iterable[Trial] = (),
        config: Mapping[str, Any] | None = None,
        *,
        actions: Sequence[Hashable] | None = None,
        action_names: Sequence[str] | None = None,
    ) -> None:
        trials = tuple(trials)
        if not all(isinstance(t, Trial) for t in trials):
            raise TypeError("trials must be a sequence of choicelfd.data.Trial")
        seen: dict[int, int] = {}
        for pos, t in enumerate(trials):
            if t.index in seen:
                raise ValueError(
                    f"trials {seen[t.index]} and {pos} have the same index {t.index}; a "
                    "library's trial indices must differ"
                )
            seen[t.index] = pos
        values, names = _vocabulary(trials, actions, action_names)
        cols = columns_of(trials, values)
        self._set(cols, values, names, _json_config({} if config is None else config))

    def _set(
        self,
        cols: dict[str, Any],
        values: tuple[Hashable, ...],
        names: tuple[str, ...],
        config: dict[str, Any],
    ) -> None:
        self._cols = cols
        self._values = values
        self._names = names
        self._config = config

    @classmethod
    def _from_columns(
        cls,
        cols: dict[str, Any],
        config: dict[str, Any],
        values: tuple[Hashable, ...] = OBSTACLE_ACTIONS,
        names: tuple[str, ...] = OBSTACLE_NAMES,
    ) -> TrialLibrary:
        # Columns already checked (a parsed file, a slice): skip the conversion.
        lib = cls.__new__(cls)
        lib._set(cols, values, names, config)
        return lib

    # -- what it holds -----------------------------------------------------------------------

    @property
    def config(self) -> dict[str, Any]:
        """How the library was recorded (JSON data)."""
        return self._config

    @property
    def action_values(self) -> tuple[Hashable, ...]:
        """The task's actions, in its order."""
        return self._values

    @property
    def action_names(self) -> tuple[str, ...]:
        """The names of :attr:`action_values`, as the file stores them."""
        return self._names

    @property
    def trials(self) -> tuple[Trial, ...]:
        """Every trial, in order (built on each access; prefer iteration or indexing)."""
        return tuple(self)

    def _actions_of(self, mask: int) -> frozenset[Hashable]:
        return frozenset(a for b, a in enumerate(self._values) if mask >> b & 1)

    def _trial(self, i: int) -> Trial:
        c = self._cols
        a, b = int(c["offsets"][i]), int(c["offsets"][i + 1])
        values, sets = self._values, {}
        trues = c["true_states"][a:b].tolist() if c["true_states"] is not None else [None] * (b - a)
        tolerated = c["tolerated"][a:b].tolist() if c["tolerated"] is not None else [0] * (b - a)
        steps = []
        for s, t, act, v, tol in zip(
            c["states"][a:b].tolist(),
            trues,
            c["actions"][a:b].tolist(),
            c["valid"][a:b].tolist(),
            tolerated,
            strict=True,
        ):
            if v not in sets:
                sets[v] = self._actions_of(v)
            if tol and tol not in sets:
                sets[tol] = self._actions_of(tol)
            steps.append(
                Step._trusted(
                    tuple(s), None if t is None else tuple(t), values[act], sets[v], sets.get(tol)
                )
            )
        return Trial._trusted(steps=tuple(steps), **self._trial_fields(i))

    def _trial_fields(self, i: int) -> dict[str, Any]:
        c = self._cols
        side = int(c["side"][i])
        avoid = float(c["avoid_distance"][i])
        final = c["final_state"][i].tolist()
        final_true = None if c["final_true_state"] is None else c["final_true_state"][i].tolist()
        return {
            "side": None if side < 0 else self._values[side],
            "collided": bool(c["collided"][i]),
            "passed": bool(c["passed"][i]),
            "truncated": bool(c["truncated"][i]),
            "index": int(c["index"][i]),
            "seed": c["seed"][i],
            "avoid_distance": None if np.isnan(avoid) else avoid,
            "final_state": None if not final or np.isnan(final[0]) else tuple(final),
            "final_true_state": None
            if not final_true or np.isnan(final_true[0])
            else tuple(final_true),
        }

    @overload
    def __getitem__(self, i: SupportsIndex) -> Trial: ...
    @overload
    def __getitem__(self, i: slice) -> TrialLibrary: ...
    def __getitem__(self, i: SupportsIndex | slice) -> Trial | TrialLibrary:
        n = len(self)
        if isinstance(i, slice):
            return self._take(np.arange(n)[i])
        k = operator.index(i)
        if not -n <= k < n:
            raise IndexError(f"trial index {k} out of range for a library of {n} trials")
        return self._trial(k % n)

    def _take(self, rows: NDArray[np.intp]) -> TrialLibrary:
        lib = TrialLibrary.__new__(type(self))
        lib._set(take(self._cols, rows), self._values, self._names, self._config)
        return lib

    def __len__(self) -> int:
        return len(self._cols["index"])

    def __iter__(self) -> Iterator[Trial]:
        return (self._trial(i) for i in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TrialLibrary):
            return NotImplemented
        return (
            self._config == other._config
            and self._names == other._names
            and tuple(self._values) == tuple(other._values)
            and same(self._cols, other._cols)
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({len(self)} trials, {self.n_steps} steps, actions "
            f"{list(self._names)}, config={self._config!r})"
        )

    # -- the steps as arrays -----------------------------------------------------------------

    @property
    def n_steps(self) -> int:
        """The number of steps over all trials."""
        return int(self._cols["offsets"][-1])

    @property
    def n_features(self) -> int:
        """The length of a state."""
        return int(self._cols["states"].shape[1])

    @property
    def states(self) -> NDArray[np.float64]:
        """Every state the robot saw, trial after trial, shape ``(n_steps, n_features)`` (a
        copy)."""
        return np.array(self._cols["states"], dtype=float)

    @property
    def true_states(self) -> NDArray[np.float64]:
        """Every true state, shape ``(n_steps, n_true_features)`` (a copy).

        Raises
        ------
        ValueError
            If the library holds no true states (a task's domain that does not know them).
        """
        if self._cols["true_states"] is None:
            raise ValueError("this library holds no true states (its domain does not give them)")
        return np.array(self._cols["true_states"], dtype=float)

    @property
    def actions(self) -> NDArray[np.int64]:
        """Every demonstrated action as its position in :attr:`action_values`, shape
        ``(n_steps,)`` (for the obstacle domain, the ``Action`` value)."""
        return self._cols["actions"].astype(np.int64)

    def _masks(self, key: str) -> NDArray[np.bool_]:
        codes = self._cols[key]
        bits = np.arange(len(self._values), dtype=codes.dtype)
        return (codes[:, None] >> bits) & 1 == 1

    @property
    def valid_masks(self) -> NDArray[np.bool_]:
        """Which actions are valid at each step, shape ``(n_steps, n_actions)``."""
        return self._masks("valid")

    @property
    def tolerated_masks(self) -> NDArray[np.bool_]:
        """Which actions a lenient teacher lets pass at each step (the valid ones where the
        library does not record it), shape ``(n_steps, n_actions)``."""
        return self._masks("valid" if self._cols["tolerated"] is None else "tolerated")

    @property
    def trial_indices(self) -> NDArray[np.int64]:
        """The position of each step's trial in the library, shape ``(n_steps,)``."""
        return np.repeat(np.arange(len(self), dtype=np.int64), np.diff(self._cols["offsets"]))

    @property
    def multi_valid_fraction(self) -> float:
        """The share of steps where more than one action is valid."""
        masks = self.valid_masks
        return float(np.mean(masks.sum(axis=1) > 1)) if len(masks) else 0.0

    @property
    def n_invalid_actions(self) -> int:
        """How many steps executed an action that is not among their valid actions."""
        c = self._cols
        valid = c["valid"]
        return int(np.count_nonzero((valid >> c["actions"].astype(valid.dtype)) & 1 == 0))

    @property
    def success_rate(self) -> float:
        """The share of the trials that succeeded."""
        return float(self._cols["passed"].mean()) if len(self) else 0.0

    # -- storage -----------------------------------------------------------------------------

    def _meta(self) -> dict[str, Any]:
        return {"config": self._config, "actions": self._names}

    def dumps(self) -> str:
        """Return the library in the ``choicelfd-trials`` format, version 4 (module docstring)."""
        buf = io.BytesIO()
        _storage.write(self._cols, self._meta(), buf)
        return buf.getvalue().decode("ascii")

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the library to ``path`` (format version 4, see the module docstring).

        The file is written next to ``path`` and moved into place, so a failed save leaves any
        file already at ``path`` unchanged. Return the path.
        """
        path = Path(path)
        _storage.save(self._cols, self._meta(), path)
        logger.info("saved %d trials (%d steps) to %s", len(self), self.n_steps, path)
        return path

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, actions: Sequence[Hashable] | None = None
    ) -> TrialLibrary:
        """Read a library written by :meth:`save` (format version 1, 2, 3 or 4).

        The file is read line by line into arrays: memory stays about the library's own size.
        A version 1 file with steps whose action is not among their valid actions, which its
        format cannot declare, loads with a ``UserWarning`` saying where the first is.

        Parameters
        ----------
        path : path
        actions : sequence of hashable, optional
            The task's actions, in the order of the file's action names (``Task.actions``).
            Default: the names themselves, or the ``Action`` members for the obstacle domain's
            F, L, R.

        Raises
        ------
        FileNotFoundError
            If there is no such file.
        ValueError
            If ``path`` is not a complete, intact ``choicelfd-trials`` file of a version this
            library reads (a directory, a changed byte, a broken rule); the message names the
            file, the line and what is wrong.
        """
        cols, meta = _storage.load(Path(path))
        return cls._loaded(cols, meta, actions, str(path))

    @classmethod
    def loads(
        cls, text: str, *, source: str = "<string>", actions: Sequence[Hashable] | None = None
    ) -> TrialLibrary:
        """Parse the text of a library file; ``source`` names it in error messages."""
        if not isinstance(text, str):
            raise TypeError(f"text must be a str, got {type(text).__name__}")
        data = text.encode("utf-8", errors="surrogateescape")
        cols, meta = _storage.read(io.BytesIO(data), source, len(data), stacklevel=3)
        return cls._loaded(cols, meta, actions, source)

    @classmethod
    def _loaded(
        cls,
        cols: dict[str, Any],
        meta: dict[str, Any],
        actions: Sequence[Hashable] | None,
        source: str,
    ) -> TrialLibrary:
        names = tuple(meta["actions"])
        if actions is not None:
            values = tuple(actions)
            if len(values) != len(names) or len(set(values)) != len(values):
                raise ValueError(
                    f"{source} names the actions {list(names)}: actions must be as many "
                    f"distinct actions, in that order; got {list(values)!r}"
                )
        elif names == OBSTACLE_NAMES:
            values = OBSTACLE_ACTIONS
        else:
            values = names
        return cls._from_columns(cols, meta["config"], values, names)

    # -- export ------------------------------------------------------------------------------

    def to_minari(self, dataset_id: str, **kwargs: Any) -> Any:
        """Export an obstacle domain's library as a Minari dataset (needs the ``minari`` extra).

        Each trial becomes an episode: observations are the noisy states plus the final one,
        actions the demonstrated ones, the reward +1 when passing and -1 on collision, and the
        infos hold ``true_state`` and ``valid_actions`` (a boolean mask, columns F, L, R). The
        environment spec is ``choicelfd/ObstacleAvoidance-v0`` with the library's env knobs, so
        ``dataset.recover_environment()`` rebuilds it.

        Parameters
        ----------
        dataset_id : str
            Minari's id, e.g. ``"choicelfd/obstacle/teacher-v0"``; stored under Minari's data path
            (``MINARI_DATASETS_PATH``).
        **kwargs
            Passed to :func:`minari.create_dataset_from_buffers` (``author``, ``description``...).

        Returns
        -------
        minari.MinariDataset
        """
        from choicelfd.data._minari import to_minari

        if self._names != OBSTACLE_NAMES or self._cols["true_states"] is None:
            raise ValueError(
                "to_minari exports the obstacle domain's libraries (actions F, L, R, with true "
                f"states); this one has the actions {list(self._names)}"
            )
        return to_minari(self, dataset_id, **kwargs)
