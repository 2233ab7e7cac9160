"""Recorded demonstration trials in the obstacle domain: records, recording, storage, export.

The paper's experiment (section VI) replays "50 complete demonstration trials" in random orders,
"providing a consistent library of training points". :func:`record_library` records such a library
from the :class:`~choicelfd.teachers.SimulatedTeacher`; :meth:`TrialLibrary.save` and
:meth:`TrialLibrary.load` store it as JSON Lines.

File format ``choicelfd-trials``, version 1
-------------------------------------------
UTF-8 JSON Lines, one JSON object per line, keys sorted, no spaces, ``\\n`` line ends:

* line 1, the header: ``{"config": {...}, "format": "choicelfd-trials", "n_trials": N,
  "version": 1}``; ``config`` holds the keyword arguments the library was recorded with.
* lines 2 to N + 1, one trial each: ``index`` (int), ``seed`` (the int the env was reset with),
  ``side`` (``"L"``, ``"R"`` or null), ``passed``, ``collided``, ``truncated`` (bools),
  ``avoid_distance`` (mm, the teacher's draw, or null), ``final_state`` and ``final_true_state``
  (``[x, y]`` after the last step) and ``steps``, an object of equal-length columns:
  ``state`` and ``true_state`` (lists of ``[x, y]`` in mm), ``action`` (a string, one letter per
  step, ``F``/``L``/``R``) and ``valid`` (a list of strings, each the step's valid actions as
  letters in the order F, L, R, e.g. ``"FL"``).

Floats are written with Python's shortest round-trip repr, so a reloaded library is equal to the
saved one, and the same recording gives the same bytes.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from choicelfd.envs.domain import Action

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Step",
    "Trial",
    "TrialLibrary",
    "record_library",
]

logger = logging.getLogger(__name__)

#: The ``format`` field of a library file's header.
FORMAT_NAME = "choicelfd-trials"
#: The version of the file format this module writes and reads.
FORMAT_VERSION = 1

_SIDES = (Action.L, Action.R)


def _pair(value: Any, name: str) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an (x, y) pair of numbers, got {value!r}") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (x, y) pair in mm, got {value!r}")
    return float(arr[0]), float(arr[1])


def _letters(actions: frozenset[Action]) -> str:
    return "".join(a.name for a in sorted(actions))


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
        The action the teacher demonstrated.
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
            object.__setattr__(self, "action", Action(self.action))
            valid = frozenset(Action(a) for a in self.valid_actions)
        except (ValueError, TypeError):
            raise ValueError(
                f"action and valid_actions must be Actions (F=0, L=1, R=2), got "
                f"{self.action!r} and {self.valid_actions!r}"
            ) from None
        if not valid:
            raise ValueError("valid_actions must not be empty")
        object.__setattr__(self, "valid_actions", valid)

    @property
    def n_valid(self) -> int:
        """How many actions are valid here; more than one is an equivalent choice."""
        return len(self.valid_actions)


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
        How the trial ended.
    index : int
        The trial's position in its library.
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
            if self.side not in _SIDES:
                raise ValueError(f"side must be Action.L, Action.R or None, got {self.side!r}")
            object.__setattr__(self, "side", Action(self.side))
        for name in ("final_state", "final_true_state"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _pair(value, name))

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


def _mask(steps: Sequence[Step]) -> NDArray[np.bool_]:
    out = np.zeros((len(steps), len(Action)), dtype=bool)
    for i, s in enumerate(steps):
        for a in s.valid_actions:
            out[i, a] = True
    return out


@dataclass(frozen=True)
class TrialLibrary(Sequence[Trial]):
    """A sequence of recorded trials, with the whole library's points as arrays.

    Parameters
    ----------
    trials : tuple of Trial
    config : dict
        How the library was recorded (the keyword arguments of :func:`record_library`).
    """

    trials: tuple[Trial, ...]
    config: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        trials = tuple(self.trials)
        if not all(isinstance(t, Trial) for t in trials):
            raise TypeError("trials must be a sequence of choicelfd.data.Trial")
        object.__setattr__(self, "trials", trials)
        object.__setattr__(self, "config", dict(self.config))

    __hash__ = None  # type: ignore[assignment]  # the config is a dict

    @overload
    def __getitem__(self, i: int) -> Trial: ...
    @overload
    def __getitem__(self, i: slice) -> TrialLibrary: ...
    def __getitem__(self, i: int | slice) -> Trial | TrialLibrary:
        if isinstance(i, slice):
            return TrialLibrary(self.trials[i], self.config)
        return self.trials[i]

    def __len__(self) -> int:
        return len(self.trials)

    def __iter__(self) -> Iterator[Trial]:
        return iter(self.trials)

    def _steps(self) -> list[Step]:
        return [s for t in self.trials for s in t.steps]

    @property
    def n_steps(self) -> int:
        """The number of steps over all trials."""
        return sum(len(t) for t in self.trials)

    @property
    def states(self) -> NDArray[np.float64]:
        """Every noisy state, trial after trial, shape ``(n_steps, 2)``."""
        return np.array([s.state for s in self._steps()], dtype=float).reshape(-1, 2)

    @property
    def true_states(self) -> NDArray[np.float64]:
        """Every true state, shape ``(n_steps, 2)``."""
        return np.array([s.true_state for s in self._steps()], dtype=float).reshape(-1, 2)

    @property
    def actions(self) -> NDArray[np.int64]:
        """Every demonstrated action as an int (``Action`` value), shape ``(n_steps,)``."""
        return np.array([int(s.action) for s in self._steps()], dtype=np.int64)

    @property
    def valid_masks(self) -> NDArray[np.bool_]:
        """Which actions are valid at each step, shape ``(n_steps, 3)``, columns F, L, R."""
        return _mask(self._steps())

    @property
    def trial_indices(self) -> NDArray[np.int64]:
        """The position in :attr:`trials` of each step's trial, shape ``(n_steps,)``."""
        return np.repeat(np.arange(len(self.trials)), [len(t) for t in self.trials])

    @property
    def multi_valid_fraction(self) -> float:
        """The share of steps where more than one action is valid."""
        masks = self.valid_masks
        return float(np.mean(masks.sum(axis=1) > 1)) if len(masks) else 0.0

    # -- storage ----------------------------------------------------------------------------------

    def dumps(self) -> str:
        """Return the library in the ``choicelfd-trials`` JSON Lines format (module docstring)."""
        header = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "n_trials": len(self.trials),
            "config": self.config,
        }
        lines = [_dump(header)] + [_dump(_trial_to_json(t)) for t in self.trials]
        return "\n".join(lines) + "\n"

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the library to ``path`` (JSON Lines, see the module docstring); return the path."""
        path = Path(path)
        path.write_text(self.dumps(), encoding="utf-8", newline="\n")
        logger.info("saved %d trials (%d steps) to %s", len(self), self.n_steps, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TrialLibrary:
        """Read a library written by :meth:`save`.

        Raises
        ------
        FileNotFoundError
            If there is no such file.
        ValueError
            If the file is not a complete ``choicelfd-trials`` file of a version this library
            reads; the message names the file, the line and what is wrong.
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{path}: not a UTF-8 text file ({exc})") from None
        return cls.loads(text, source=str(path))

    @classmethod
    def loads(cls, text: str, *, source: str = "<string>") -> TrialLibrary:
        """Parse the text of a library file; ``source`` names it in error messages."""
        lines = text.split("\n")
        if lines and lines[-1] == "":
            lines.pop()
        elif lines:
            raise ValueError(
                f"{source}: line {len(lines)} does not end with a newline: the file is truncated"
            )
        if not lines:
            raise ValueError(f"{source}: the file is empty, expected a {FORMAT_NAME} header line")
        header = _parse(lines[0], source, 1)
        if header.get("format") != FORMAT_NAME:
            raise ValueError(
                f"{source}: line 1: format is {header.get('format')!r}, expected {FORMAT_NAME!r}"
            )
        if header.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"{source}: line 1: format version {header.get('version')!r} is not supported; "
                f"this choicelfd reads version {FORMAT_VERSION}"
            )
        n = _field(header, "n_trials", int, source, 1)
        config = _field(header, "config", dict, source, 1)
        if len(lines) - 1 != n:
            raise ValueError(
                f"{source}: the header announces {n} trials but the file has {len(lines) - 1}: "
                "the file is truncated or has extra lines"
            )
        trials = [
            _trial_from_json(_parse(line, source, i), source, i)
            for i, line in enumerate(lines[1:], start=2)
        ]
        return cls(tuple(trials), config)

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


def _dump(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _trial_to_json(t: Trial) -> dict[str, Any]:
    return {
        "index": t.index,
        "seed": t.seed,
        "side": None if t.side is None else t.side.name,
        "passed": t.passed,
        "collided": t.collided,
        "truncated": t.truncated,
        "avoid_distance": t.avoid_distance,
        "final_state": None if t.final_state is None else list(t.final_state),
        "final_true_state": None if t.final_true_state is None else list(t.final_true_state),
        "steps": {
            "state": [list(s.state) for s in t.steps],
            "true_state": [list(s.true_state) for s in t.steps],
            "action": "".join(s.action.name for s in t.steps),
            "valid": [_letters(s.valid_actions) for s in t.steps],
        },
    }


def _parse(line: str, source: str, lineno: int) -> dict[str, Any]:
    try:
        obj = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: line {lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(obj, dict):
        raise ValueError(
            f"{source}: line {lineno}: expected a JSON object, got {type(obj).__name__}"
        )
    return obj


def _field(obj: Mapping[str, Any], key: str, kind: Any, source: str, lineno: int) -> Any:
    if key not in obj:
        raise ValueError(f"{source}: line {lineno}: missing field {key!r}")
    value = obj[key]
    ok = isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok and not (value is None and key in _NULLABLE):
        raise ValueError(
            f"{source}: line {lineno}: field {key!r} is {value!r}, "
            f"expected {getattr(kind, '__name__', kind)}"
        )
    return value


_NULLABLE = frozenset({"seed", "side", "avoid_distance", "final_state", "final_true_state"})


def _trial_from_json(obj: dict[str, Any], source: str, lineno: int) -> Trial:
    steps_obj = _field(obj, "steps", dict, source, lineno)
    states = _field(steps_obj, "state", list, source, lineno)
    trues = _field(steps_obj, "true_state", list, source, lineno)
    actions = _field(steps_obj, "action", str, source, lineno)
    valid = _field(steps_obj, "valid", list, source, lineno)
    if not len(states) == len(trues) == len(actions) == len(valid):
        raise ValueError(
            f"{source}: line {lineno}: the step columns have different lengths "
            f"(state {len(states)}, true_state {len(trues)}, action {len(actions)}, "
            f"valid {len(valid)})"
        )
    side = _field(obj, "side", str, source, lineno)
    try:
        steps = tuple(
            Step(s, t, Action[a], frozenset(Action[c] for c in v))
            for s, t, a, v in zip(states, trues, actions, valid, strict=True)
        )
        return Trial(
            steps=steps,
            side=None if side is None else Action[side],
            collided=_field(obj, "collided", bool, source, lineno),
            passed=_field(obj, "passed", bool, source, lineno),
            truncated=_field(obj, "truncated", bool, source, lineno),
            index=_field(obj, "index", int, source, lineno),
            seed=_field(obj, "seed", int, source, lineno),
            avoid_distance=_field(obj, "avoid_distance", float, source, lineno),
            final_state=_field(obj, "final_state", list, source, lineno),
            final_true_state=_field(obj, "final_true_state", list, source, lineno),
        )
    except KeyError as exc:
        raise ValueError(
            f"{source}: line {lineno}: unknown action {exc.args[0]!r}, expected F, L or R"
        ) from None
    except (TypeError, ValueError) as exc:
        if str(exc).startswith(source):
            raise
        raise ValueError(f"{source}: line {lineno}: {exc}") from None


def _check_count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r} ({type(value).__name__})")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def record_library(
    n_trials: int = 50,
    seed: int = 0,
    *,
    sensor_noise: float | None = None,
    actuation_noise: float | None = None,
    strictness: Literal["lenient", "strict"] = "lenient",
    inconsistency: float = 1.0,
    teacher_noise: float = 0.0,
) -> TrialLibrary:
    """Record ``n_trials`` demonstration trials of the simulated teacher in the obstacle domain.

    Trial ``i`` draws its randomness from ``SeedSequence(seed, spawn_key=(i,))`` whatever
    ``n_trials`` is, so the first 50 trials of a 200-trial library are the 50-trial library.

    Parameters
    ----------
    n_trials : int, default 50
        The paper's library has 50 (section VI).
    seed : int, default 0
        Root seed (>= 0).
    sensor_noise, actuation_noise : float or None
        The environment's knobs (:class:`~choicelfd.envs.ObstacleAvoidanceEnv`); ``None`` keeps its
        defaults.
    strictness, inconsistency : see :class:`~choicelfd.teachers.SimulatedTeacher`
        ``strictness`` does not change the demonstrations, only what the teacher would correct; it
        is recorded in the config for the replay.
    teacher_noise : float, default 0.0
        The teacher's own perception noise, mm (``SimulatedTeacher(sensor_noise=...)``).

    Returns
    -------
    TrialLibrary

    Examples
    --------
    >>> from choicelfd.data import record_library
    >>> lib = record_library(n_trials=3, seed=0)
    >>> len(lib), lib.states.shape[1]
    (3, 2)
    """
    from choicelfd.envs import ENV_ID, MAX_EPISODE_STEPS, ObstacleAvoidanceEnv
    from choicelfd.teachers.simulated import SimulatedTeacher

    n_trials = _check_count(n_trials, "n_trials", 1)
    seed = _check_count(seed, "seed", 0)
    env_kwargs: dict[str, Any] = {}
    if sensor_noise is not None:
        env_kwargs["sensor_noise"] = sensor_noise
    if actuation_noise is not None:
        env_kwargs["actuation_noise"] = actuation_noise
    env = ObstacleAvoidanceEnv(**env_kwargs)
    teacher = SimulatedTeacher(
        env,
        strictness=strictness,
        inconsistency=inconsistency,
        sensor_noise=teacher_noise,
    )
    trials = []
    for i in range(n_trials):
        env_ss, teacher_ss = np.random.SeedSequence(seed, spawn_key=(i,)).spawn(2)
        env_seed = int(env_ss.generate_state(1)[0])
        teacher.reset(seed=int(teacher_ss.generate_state(1)[0]))
        obs, info = env.reset(seed=env_seed)
        steps = []
        terminated = truncated = False
        while not (terminated or truncated):
            action = Action(teacher.demonstrate(obs))  # type: ignore[arg-type]
            steps.append(
                Step(_pair(obs, "state"), info["true_state"], action, info["valid_actions"])
            )
            obs, _, terminated, _, info = env.step(action)
            truncated = len(steps) >= MAX_EPISODE_STEPS and not terminated
        side = env.committed_side
        trials.append(
            Trial(
                steps=tuple(steps),
                side=side,
                collided=info["collided"],
                passed=info["passed"],
                truncated=truncated,
                index=i,
                seed=env_seed,
                avoid_distance=teacher.avoid_distance,
                final_state=_pair(obs, "final_state"),
                final_true_state=info["true_state"],
            )
        )
        if info["collided"]:
            logger.warning("trial %d: the teacher collided with the post", i)
    config = {
        "env_id": ENV_ID,
        "n_trials": n_trials,
        "seed": seed,
        "env_kwargs": {k: float(v) for k, v in env_kwargs.items()},
        "strictness": strictness,
        "inconsistency": float(inconsistency),
        "teacher_noise": float(teacher_noise),
    }
    return TrialLibrary(tuple(trials), config)
