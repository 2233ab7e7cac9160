"""Recorded demonstration trials in the obstacle domain: steps, trials, libraries, storage, export.

The paper's experiment (section VI) replays "50 complete demonstration trials" in random orders,
"providing a consistent library of training points". :func:`choicelfd.teachers.record_library`
records such a library from the :class:`~choicelfd.teachers.SimulatedTeacher`;
:meth:`TrialLibrary.save` and :meth:`TrialLibrary.load` store it as JSON Lines. A library keeps its
steps as compact arrays (about 34 bytes a step); :class:`Trial` and :class:`Step` objects are made
when asked for.

File format ``choicelfd-trials``, version 3
-------------------------------------------
UTF-8 JSON Lines, one JSON object per line, keys sorted, no spaces, ``\\n`` line ends:

* line 1, the header: ``{"config": {...}, "format": "choicelfd-trials", "n_invalid_actions": K,
  "n_steps": M, "n_trials": N, "sha256": "...", "trials_sha256": "...", "version": 3}``.
  ``config`` holds how the library was recorded, ``n_steps`` counts the steps of all trials and
  ``n_invalid_actions`` those whose action is not among their valid actions (a teacher's mistake,
  or an action the teacher let stand; 0 for a teacher that never errs). ``sha256`` is the hex
  SHA-256 of the header written without its ``sha256`` key (same rules), and ``trials_sha256`` the
  SHA-256 of the trial lines' ``sha256`` values, their 64 hex characters one after the other.
* lines 2 to N + 1, one trial each, exactly ``{"sha256":"<64 hex>","trial":T}`` where ``T`` is the
  trial's JSON object and ``sha256`` the SHA-256 of ``T``'s bytes as written. ``T`` holds
  ``index`` (an int >= 0, unique in the library), ``seed`` (the int the env was reset with, or
  null), ``side`` (``"L"``, ``"R"`` or null), ``passed``, ``collided``, ``truncated`` (bools;
  never both passed and collided), ``avoid_distance`` (mm, the teacher's draw, or null),
  ``final_state`` and ``final_true_state`` (``[x, y]`` after the last step, or null),
  ``invalid_steps`` (the indices, increasing, of the trial's steps whose action is not among
  their valid actions: each such step is declared, usually none) and ``steps``, an object of
  equal-length columns: ``state`` and ``true_state`` (lists of ``[x, y]``
  in mm, finite numbers), ``action`` (a string, one letter per step, ``F``/``L``/``R``) and
  ``valid`` (a list of strings, each the step's valid actions as letters in the order F, L, R,
  e.g. ``"FL"``).

Floats are written with Python's shortest round-trip repr, so a reloaded library is equal to the
saved one, and the same recording gives the same bytes. Loading checks every checksum and every
rule above, and refuses a file that breaks one with a :class:`ValueError` naming the file, the line
and the problem: a changed byte anywhere in a version 2 or 3 file is caught, and so is a step whose
action is not valid but is not declared in ``invalid_steps`` (or one declared that is valid).

Version 2 is version 3 without ``invalid_steps``: such steps are declared only by the header's
count, which loading checks. Version 1 (choicelfd 0.1) is version 2 without checksums and counts:
the header is ``{"config", "format", "n_trials", "version": 1}`` and each trial line is ``T``
itself. Both still load, with every rule their format has checked; a version 1 file that holds
steps whose action is not valid, which it cannot declare, loads with a ``UserWarning`` naming the
first. :meth:`TrialLibrary.save` writes version 3.
"""

from __future__ import annotations

import io
import json
import logging
import operator
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsIndex, overload

import numpy as np
from numpy.typing import NDArray

from choicelfd.envs.domain import Action

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "READ_VERSIONS", "Step", "Trial", "TrialLibrary"]

logger = logging.getLogger(__name__)

#: The ``format`` field of a library file's header.
FORMAT_NAME = "choicelfd-trials"
#: The version of the file format :meth:`TrialLibrary.save` writes.
FORMAT_VERSION = 3
#: The versions :meth:`TrialLibrary.load` reads.
READ_VERSIONS = (1, 2, 3)

_SIDES = (Action.L, Action.R)
_ACTIONS = tuple(Action)
#: A step's valid actions as a bitmask, bit ``a`` for ``Action(a)``, and back.
_VALID_SETS = tuple(frozenset(a for a in Action if code >> a & 1) for code in range(8))
_MAX_INDEX = 2**63 - 1


def _pair(value: Any, name: str) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or (
        isinstance(value, (list, tuple))
        and any(isinstance(v, (bool, np.bool_, str)) for v in value)
    ):
        raise TypeError(f"{name} must be an (x, y) pair of numbers, got {value!r}")
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iuf":
            raise TypeError
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an (x, y) pair of numbers, got {value!r}") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (x, y) pair in mm, got {value!r}")
    return float(arr[0]), float(arr[1])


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


def _valid_code(actions: frozenset[Action]) -> int:
    return sum(1 << int(a) for a in actions)


@dataclass(frozen=True)
class Step:
    """One recorded decision: what the robot saw, where it was, what the teacher did.

    Parameters
    ----------
    state : (float, float)
        The robot's noisy ``(x, y)`` estimate in mm: the learner's input.
    true_state : (float, float)
        The true ``(x, y)`` in mm.
    action : Action
        The action executed: the teacher's demonstration (or, in a teaching session, the robot's
        own action that the teacher let stand).
    valid_actions : frozenset of Action
        The oracle's valid actions at the true state (:func:`~choicelfd.envs.valid_actions`).
    """

    state: tuple[float, float]
    true_state: tuple[float, float]
    action: Action
    valid_actions: frozenset[Action]

    def __post_init__(self) -> None:
        object.__setattr__(self, "state", _pair(self.state, "state"))
        object.__setattr__(self, "true_state", _pair(self.true_state, "true_state"))
        try:
            if isinstance(self.action, (bool, np.bool_)):
                raise TypeError
            object.__setattr__(self, "action", Action(self.action))
            if any(isinstance(a, (bool, np.bool_)) for a in self.valid_actions):
                raise TypeError
            valid = frozenset(Action(a) for a in self.valid_actions)
        except (ValueError, TypeError):
            raise ValueError(
                f"action and valid_actions must be Actions (F=0, L=1, R=2), got "
                f"{self.action!r} and {self.valid_actions!r}"
            ) from None
        if not valid:
            raise ValueError("valid_actions must not be empty")
        object.__setattr__(self, "valid_actions", valid)

    @classmethod
    def _trusted(
        cls,
        state: tuple[float, float],
        true_state: tuple[float, float],
        action: Action,
        valid_actions: frozenset[Action],
    ) -> Step:
        # Fields already checked (a library's own columns): skip __post_init__.
        step = object.__new__(cls)
        step.__dict__.update(
            state=state, true_state=true_state, action=action, valid_actions=valid_actions
        )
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
    """One demonstration trial: the steps from the start to past the post (or a collision).

    Parameters
    ----------
    steps : tuple of Step
        The decisions, in order.
    side : Action.L, Action.R or None
        The side the robot passed on (its committed side); ``None`` if it never sidestepped.
    collided, passed, truncated : bool
        How the trial ended; a trial cannot both pass and collide.
    index : int
        The trial's position in its library (>= 0; unique within a library).
    seed : int or None
        The seed the environment was reset with.
    avoid_distance : float or None
        The teacher's avoidance distance for this trial, mm.
    final_state, final_true_state : (float, float) or None
        The noisy and true position after the last step.
    """

    steps: tuple[Step, ...]
    side: Action | None
    collided: bool
    passed: bool = True
    truncated: bool = False
    index: int = 0
    seed: int | None = None
    avoid_distance: float | None = None
    final_state: tuple[float, float] | None = None
    final_true_state: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        steps = tuple(self.steps)
        if not all(isinstance(s, Step) for s in steps):
            raise TypeError("steps must be a sequence of choicelfd.data.Step")
        object.__setattr__(self, "steps", steps)
        if self.side is not None:
            if isinstance(self.side, (bool, np.bool_)) or self.side not in _SIDES:
                raise ValueError(f"side must be Action.L, Action.R or None, got {self.side!r}")
            object.__setattr__(self, "side", Action(self.side))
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
                object.__setattr__(self, name, _pair(value, name))

    @classmethod
    def _trusted(cls, **fields: Any) -> Trial:
        trial = object.__new__(cls)
        trial.__dict__.update(fields)
        return trial

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def states(self) -> NDArray[np.float64]:
        """The noisy states, shape ``(n_steps, 2)``."""
        return np.array([s.state for s in self.steps], dtype=float).reshape(-1, 2)

    @property
    def actions(self) -> NDArray[np.int64]:
        """The demonstrated actions as ints, shape ``(n_steps,)``."""
        return np.array([int(s.action) for s in self.steps], dtype=np.int64)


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


class TrialLibrary(Sequence[Trial]):
    """A sequence of recorded trials, with the whole library's points as arrays.

    Parameters
    ----------
    trials : sequence of Trial
        Their ``index`` values must differ.
    config : mapping
        How the library was recorded (the keyword arguments of
        :func:`~choicelfd.teachers.record_library`); JSON data, stored as its JSON round trip
        (tuples become lists).

    Notes
    -----
    The steps are kept as arrays; ``library[i]`` and iteration build :class:`Trial` objects on
    demand, so a library of millions of steps stays small in memory.
    """

    __hash__ = None  # type: ignore[assignment]  # the config is a dict

    def __init__(self, trials: Iterable[Trial] = (), config: Mapping[str, Any] | None = None):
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
        steps = [s for t in trials for s in t.steps]
        n = len(trials)
        cols = {
            "offsets": np.concatenate([[0], np.cumsum([len(t) for t in trials], dtype=np.int64)]),
            "states": np.array([s.state for s in steps], dtype=float).reshape(-1, 2),
            "true_states": np.array([s.true_state for s in steps], dtype=float).reshape(-1, 2),
            "actions": np.array([int(s.action) for s in steps], dtype=np.int8),
            "valid": np.array([_valid_code(s.valid_actions) for s in steps], dtype=np.uint8),
            "index": np.array([t.index for t in trials], dtype=np.int64),
            "seed": [t.seed for t in trials],
            "side": np.array([-1 if t.side is None else int(t.side) for t in trials], np.int8),
            "passed": np.array([t.passed for t in trials], dtype=bool),
            "collided": np.array([t.collided for t in trials], dtype=bool),
            "truncated": np.array([t.truncated for t in trials], dtype=bool),
            "avoid_distance": np.array(
                [np.nan if t.avoid_distance is None else t.avoid_distance for t in trials], float
            ),
            "final_state": np.array(
                [(np.nan, np.nan) if t.final_state is None else t.final_state for t in trials],
                dtype=float,
            ).reshape(n, 2),
            "final_true_state": np.array(
                [
                    (np.nan, np.nan) if t.final_true_state is None else t.final_true_state
                    for t in trials
                ],
                dtype=float,
            ).reshape(n, 2),
        }
        self._set(cols, _json_config({} if config is None else config))

    def _set(self, cols: dict[str, Any], config: dict[str, Any]) -> None:
        self._cols = cols
        self._config = config

    @classmethod
    def _from_columns(cls, cols: dict[str, Any], config: dict[str, Any]) -> TrialLibrary:
        # Columns already checked (a parsed file, a slice): skip the conversion.
        lib = cls.__new__(cls)
        lib._set(cols, config)
        return lib

    @property
    def config(self) -> dict[str, Any]:
        """How the library was recorded (JSON data)."""
        return self._config

    @property
    def trials(self) -> tuple[Trial, ...]:
        """Every trial, in order (built on each access; prefer iteration or indexing)."""
        return tuple(self)

    def _trial(self, i: int) -> Trial:
        c = self._cols
        a, b = int(c["offsets"][i]), int(c["offsets"][i + 1])
        steps = tuple(
            Step._trusted((s[0], s[1]), (t[0], t[1]), _ACTIONS[act], _VALID_SETS[v])
            for s, t, act, v in zip(
                c["states"][a:b].tolist(),
                c["true_states"][a:b].tolist(),
                c["actions"][a:b].tolist(),
                c["valid"][a:b].tolist(),
                strict=True,
            )
        )
        side = int(c["side"][i])
        avoid = float(c["avoid_distance"][i])
        final = c["final_state"][i].tolist()
        final_true = c["final_true_state"][i].tolist()
        return Trial._trusted(
            steps=steps,
            side=None if side < 0 else _ACTIONS[side],
            collided=bool(c["collided"][i]),
            passed=bool(c["passed"][i]),
            truncated=bool(c["truncated"][i]),
            index=int(c["index"][i]),
            seed=c["seed"][i],
            avoid_distance=None if np.isnan(avoid) else avoid,
            final_state=None if np.isnan(final[0]) else (final[0], final[1]),
            final_true_state=None if np.isnan(final_true[0]) else (final_true[0], final_true[1]),
        )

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
        c = self._cols
        starts, ends = c["offsets"][rows], c["offsets"][rows + 1]
        steps = (
            np.concatenate([np.arange(a, b) for a, b in zip(starts, ends, strict=True)])
            if len(rows)
            else np.zeros(0, dtype=np.intp)
        )
        cols: dict[str, Any] = {
            "offsets": np.concatenate([[0], np.cumsum(ends - starts)]).astype(np.int64)
        }
        for key in ("states", "true_states", "actions", "valid"):
            cols[key] = c[key][steps]
        for key, value in c.items():
            if key not in cols:
                cols[key] = [value[r] for r in rows] if key == "seed" else value[rows]
        return TrialLibrary._from_columns(cols, self._config)

    def __len__(self) -> int:
        return len(self._cols["index"])

    def __iter__(self) -> Iterator[Trial]:
        return (self._trial(i) for i in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TrialLibrary):
            return NotImplemented
        a, b = self._cols, other._cols
        return self._config == other._config and all(
            a[k] == b[k]
            if k == "seed"
            else np.array_equal(a[k], b[k], equal_nan=a[k].dtype == float)
            for k in a
        )

    def __repr__(self) -> str:
        return f"TrialLibrary({len(self)} trials, {self.n_steps} steps, config={self._config!r})"

    @property
    def n_steps(self) -> int:
        """The number of steps over all trials."""
        return int(self._cols["offsets"][-1])

    @property
    def states(self) -> NDArray[np.float64]:
        """Every noisy state, trial after trial, shape ``(n_steps, 2)`` (a copy)."""
        return np.array(self._cols["states"], dtype=float)

    @property
    def true_states(self) -> NDArray[np.float64]:
        """Every true state, shape ``(n_steps, 2)`` (a copy)."""
        return np.array(self._cols["true_states"], dtype=float)

    @property
    def actions(self) -> NDArray[np.int64]:
        """Every demonstrated action as an int (``Action`` value), shape ``(n_steps,)``."""
        return self._cols["actions"].astype(np.int64)

    @property
    def valid_masks(self) -> NDArray[np.bool_]:
        """Which actions are valid at each step, shape ``(n_steps, 3)``, columns F, L, R."""
        return (self._cols["valid"][:, None] >> np.arange(len(Action), dtype=np.uint8)) & 1 == 1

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
        return int(np.count_nonzero((c["valid"] >> c["actions"].astype(np.uint8)) & 1 == 0))

    # -- storage ----------------------------------------------------------------------------------

    def dumps(self) -> str:
        """Return the library in the ``choicelfd-trials`` format, version 3 (module docstring)."""
        from choicelfd.data._storage import write

        buf = io.BytesIO()
        write(self, buf)
        return buf.getvalue().decode("ascii")

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the library to ``path`` (format version 3, see the module docstring).

        The file is written next to ``path`` and moved into place, so a failed save leaves any
        file already at ``path`` unchanged. Return the path.
        """
        from choicelfd.data._storage import save

        path = Path(path)
        save(self, path)
        logger.info("saved %d trials (%d steps) to %s", len(self), self.n_steps, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TrialLibrary:
        """Read a library written by :meth:`save` (format version 1, 2 or 3).

        The file is read line by line into arrays: memory stays about the library's own size.
        A version 1 file with steps whose action is not among their valid actions, which its
        format cannot declare, loads with a ``UserWarning`` saying where the first is.

        Raises
        ------
        FileNotFoundError
            If there is no such file.
        ValueError
            If ``path`` is not a complete, intact ``choicelfd-trials`` file of a version this
            library reads (a directory, a changed byte, a broken rule); the message names the
            file, the line and what is wrong.
        """
        from choicelfd.data._storage import load

        cols, config = load(Path(path))
        return cls._from_columns(cols, config)

    @classmethod
    def loads(cls, text: str, *, source: str = "<string>") -> TrialLibrary:
        """Parse the text of a library file; ``source`` names it in error messages."""
        from choicelfd.data._storage import read

        if not isinstance(text, str):
            raise TypeError(f"text must be a str, got {type(text).__name__}")
        data = text.encode("utf-8", errors="surrogateescape")
        cols, config = read(io.BytesIO(data), source, len(data), stacklevel=3)
        return cls._from_columns(cols, config)

    # -- export -----------------------------------------------------------------------------------

    def to_minari(self, dataset_id: str, **kwargs: Any) -> Any:
        """Export the library as a Minari dataset (needs the ``minari`` extra).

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

        return to_minari(self, dataset_id, **kwargs)
