"""Durable teaching sessions of any task: format ``choicelfd-session`` version 2.

Version 1 (:mod:`choicelfd.web.session`) stores the obstacle domain's states as ``x, y`` columns
and its actions as the letters F, L, R. A task of :mod:`choicelfd.tasks` has states of any
length and its own actions, so version 2 stores the session's domain, the task's action names,
and every state as a JSON array. Everything else is shared with version 1: one writer per file
(an OS lock), write-ahead log with ``synchronous=FULL``, a demonstration committed before the
console answers, and the demonstrations replayed in order on restart into the same policy.

File format ``choicelfd-session``, version 2
--------------------------------------------
An SQLite 3 database with four tables:

* ``meta(key, value)``: ``format`` (``"choicelfd-session"``), ``version`` (``"2"``), ``domain``
  (the task's name, e.g. ``"minigrid"``), ``actions`` (a JSON array of the task's action names,
  in the task's order), ``seed``, ``options`` (``"1"`` when option classes are on), ``created``
  (Unix time) and ``choicelfd`` (the version that created the file).
* ``trials(trial, seed, started, outcome, final_state)``: one row per trial, from 0;
  ``outcome`` is null while the trial runs, then ``succeeded``, ``failed`` (the episode ended
  without success), ``truncated`` (the time limit), ``abandoned`` (the teacher started a new
  trial) or ``interrupted`` (the server stopped during the trial); ``final_state`` the state
  after the last step (a JSON array, or null).
* ``steps(id, trial, t, state, action, source, policy_action, confidence, threshold, label,
  reason, valid, policy_version, created)``: one row per step executed, ``id`` from 1 in the
  order of execution, ``t`` from 0 within its trial. ``state`` is what the robot saw when it
  decided (a JSON array of numbers), ``action`` the action executed (its name), ``source`` where
  it came from (``ce``, ``cd``, ``autonomous``; a corrected step is ``cd`` and its
  ``policy_action`` is what the robot had done), ``valid`` the oracle's valid actions there (a
  JSON array of names, in the task's order; null for a task without an oracle).
* ``demonstrations(id, step, state, action, source, created)``: the learner's training data, in
  the order it received them (``id`` from 1); ``source`` is ``ce`` or ``cd``.

Numbers are written with Python's shortest round-trip ``repr``, so a state reads back exactly.
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from choicelfd.web._files import is_sqlite, read_only
from choicelfd.web.session import (
    SESSION_FORMAT,
    SessionError,
    SessionStore,
    _SessionFile,
)

__all__ = [
    "TASK_OUTCOMES",
    "TASK_SESSION_VERSION",
    "TaskSessionStore",
    "TaskStep",
    "TaskTrial",
    "default_session",
    "open_session",
    "resolve_domain",
    "session_domain",
]

logger = logging.getLogger(__name__)

#: The version of the session format :class:`TaskSessionStore` writes and reads.
TASK_SESSION_VERSION = 2
#: How a trial of a task may end.
TASK_OUTCOMES = ("succeeded", "failed", "truncated", "abandoned", "interrupted")

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE trials (
    trial       INTEGER PRIMARY KEY,
    seed        INTEGER NOT NULL,
    started     REAL    NOT NULL,
    outcome     TEXT CHECK (outcome IN ('succeeded', 'failed', 'truncated', 'abandoned',
                                        'interrupted')),
    final_state TEXT
);
CREATE TABLE steps (
    id             INTEGER PRIMARY KEY,
    trial          INTEGER NOT NULL REFERENCES trials (trial),
    t              INTEGER NOT NULL,
    state          TEXT    NOT NULL,
    action         TEXT    NOT NULL,
    source         TEXT    NOT NULL CHECK (source IN ('ce', 'cd', 'autonomous')),
    policy_action  TEXT,
    confidence     REAL    NOT NULL,
    threshold      REAL    NOT NULL,
    label          TEXT    NOT NULL,
    reason         TEXT    NOT NULL,
    valid          TEXT,
    policy_version INTEGER NOT NULL,
    created        REAL    NOT NULL,
    UNIQUE (trial, t)
);
CREATE TABLE demonstrations (
    id      INTEGER PRIMARY KEY,
    step    INTEGER NOT NULL UNIQUE REFERENCES steps (id),
    state   TEXT    NOT NULL,
    action  TEXT    NOT NULL,
    source  TEXT    NOT NULL CHECK (source IN ('ce', 'cd')),
    created REAL    NOT NULL
);
"""


def _vector(value: ArrayLike, name: str) -> str:
    """A finite, non-empty state as a JSON array (shortest round-trip floats)."""
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 0 or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be a non-empty vector of finite numbers; got {value!r}")
    return json.dumps([float(v) for v in arr])


def _read_vector(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in json.loads(text))


@dataclass(frozen=True)
class TaskTrial:
    """One trial of a task session (a row of ``trials``)."""

    trial: int
    seed: int
    started: float
    outcome: str | None
    final_state: tuple[float, ...] | None


@dataclass(frozen=True)
class TaskStep:
    """One executed step of a task session (a row of ``steps``; actions by name).

    ``state`` is what the robot saw when it decided; ``policy_action`` what the policy proposed
    (for a corrected step, the action the robot had taken; ``None`` before any data);
    ``valid_actions`` the oracle's valid actions (``None`` without an oracle).
    """

    id: int
    trial: int
    t: int
    state: tuple[float, ...]
    action: str
    source: str
    policy_action: str | None
    confidence: float
    threshold: float
    label: str
    reason: str
    valid_actions: tuple[str, ...] | None
    policy_version: int

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data."""
        return {
            "id": self.id,
            "trial": self.trial,
            "t": self.t,
            "state": list(self.state),
            "action": self.action,
            "source": self.source,
            "policy_action": self.policy_action,
            "confidence": self.confidence,
            "threshold": self.threshold,
            "label": self.label,
            "reason": self.reason,
            "valid": None if self.valid_actions is None else list(self.valid_actions),
            "policy_version": self.policy_version,
        }


@dataclass(frozen=True)
class TaskDemonstration:
    """One demonstration, in the order the learner received it (a row of ``demonstrations``)."""

    id: int
    step: int
    state: tuple[float, ...]
    action: str
    source: str

    def to_json(self) -> dict[str, Any]:
        """The demonstration as JSON-ready data."""
        return {
            "id": self.id,
            "step": self.step,
            "state": list(self.state),
            "action": self.action,
            "source": self.source,
        }


class TaskSessionStore(_SessionFile):
    """A teaching session of any task, stored in an SQLite file (format version 2).

    Opening a path that does not exist creates a new session, which needs ``domain`` and
    ``actions``; opening an existing file reads it back, and ``domain`` and ``actions``, when
    given, must be the file's. Writes commit before the method returns (see
    :class:`~choicelfd.web.session.SessionStore`).

    Parameters
    ----------
    path : str or os.PathLike
        The session file.
    domain : str, optional
        The task's name (:attr:`choicelfd.tasks.Task.name`).
    actions : sequence of str, optional
        The task's action names, in the task's order.
    seed : int, optional
        Root seed of a *new* session (default 0); an existing session keeps its own.
    options : bool, default True
        Whether a new session starts with option classes on.

    Raises
    ------
    SessionInUseError
        If another store has the file open.
    SessionError
        If the file cannot be used (not a version 2 session file, damaged, read-only, of
        another domain or other actions), or a new file lacks ``domain`` or ``actions``.
    """

    _version = TASK_SESSION_VERSION
    _outcomes = TASK_OUTCOMES
    _state_columns = ("state",)
    _step_columns = ("state",)
    _final_columns = ("final_state",)

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        domain: str | None = None,
        actions: Sequence[str] | None = None,
        seed: int | None = None,
        options: bool = True,
    ) -> None:
        if domain is not None and (not isinstance(domain, str) or not domain):
            raise ValueError(f"domain must be a non-empty string; got {domain!r}")
        names = None if actions is None else tuple(actions)
        if names is not None and (
            not names
            or not all(isinstance(a, str) and a for a in names)
            or len(set(names)) != len(names)
        ):
            raise ValueError(f"actions must be distinct non-empty names; got {actions!r}")
        self._new_domain = domain
        self._new_actions = names
        self._new_options = bool(options)
        super().__init__(path, seed=seed)
        self._actions: tuple[str, ...] = tuple(json.loads(self._meta("actions")))

    # -- setting up ------------------------------------------------------------------------------

    def _create(self, seed: int) -> None:
        from choicelfd import __version__

        if self._new_domain is None or self._new_actions is None:
            raise SessionError(
                f"a new session file {self.path} needs its domain and the task's action names"
            )
        meta = {
            "format": SESSION_FORMAT,
            "version": str(TASK_SESSION_VERSION),
            "domain": self._new_domain,
            "actions": json.dumps(list(self._new_actions)),
            "seed": str(seed),
            "options": "1" if self._new_options else "0",
            "created": repr(time.time()),
            "choicelfd": __version__,
        }
        self._write_schema(_SCHEMA, meta)
        logger.info("created %s session %s (seed %d)", self._new_domain, self.path, seed)

    def _check_meta(self, meta: dict[str, str]) -> None:
        domain = meta.get("domain")
        if self._new_domain is not None and domain != self._new_domain:
            raise SessionError(
                f"session file {self.path} holds a session of the domain {domain!r}, not "
                f"{self._new_domain!r}; resume it with --domain {domain}, or pass another "
                "--session"
            )
        try:
            stored = tuple(json.loads(meta.get("actions", "null")))
        except (TypeError, ValueError):
            raise SessionError(f"{self.path}: the meta table has no valid 'actions'") from None
        if self._new_actions is not None and stored != self._new_actions:
            raise SessionError(
                f"session file {self.path} was taught with the actions {list(stored)}, but the "
                f"{domain} task now has {list(self._new_actions)}; its demonstrations cannot be "
                "replayed: pass another --session"
            )

    # -- meta ------------------------------------------------------------------------------------

    @property
    def domain(self) -> str:
        """The task's name."""
        return self._meta("domain")

    @property
    def action_names(self) -> tuple[str, ...]:
        """The task's action names, in its order."""
        return self._actions

    def _name(self, value: Any, name: str) -> str:
        if isinstance(value, str) and value in self._actions:
            return value
        raise ValueError(f"{name} must be one of {list(self._actions)}; got {value!r}")

    def _names(self, values: Iterable[str]) -> str:
        chosen = {self._name(v, "valid action") for v in values}
        return json.dumps([a for a in self._actions if a in chosen])

    # -- trials ----------------------------------------------------------------------------------

    def end_trial(self, trial: int, outcome: str, final_state: ArrayLike | None = None) -> None:
        """Store how ``trial`` ended (one of :data:`TASK_OUTCOMES`) and the last state."""
        fs = None if final_state is None else _vector(final_state, "final_state")
        self._end_trial(trial, outcome, (fs,))

    def trials(self) -> list[TaskTrial]:
        """Every trial, in order."""
        return [
            TaskTrial(
                int(r[0]),
                int(r[1]),
                float(r[2]),
                r[3],
                None if r[4] is None else _read_vector(r[4]),
            )
            for r in self._trial_rows()
        ]

    # -- steps and demonstrations ----------------------------------------------------------------

    def add_step(
        self,
        *,
        trial: int,
        t: int,
        state: ArrayLike,
        action: str,
        source: str,
        valid_actions: Iterable[str] | None = None,
        policy_action: str | None = None,
        confidence: float = 0.0,
        threshold: float = 0.0,
        label: str = "",
        reason: str = "",
        policy_version: int = 0,
    ) -> int:
        """Store an executed step; a ``ce`` step stores its demonstration too. Return the id."""
        self._check_source(source)
        vec = _vector(state, "state")
        act = self._name(action, "action")
        pol = None if policy_action is None else self._name(policy_action, "policy_action")
        valid = None if valid_actions is None else self._names(valid_actions)
        return self._insert_step(
            {
                "trial": int(trial),
                "t": int(t),
                "state": vec,
                "action": act,
                "source": source,
                "policy_action": pol,
                **self._judgement(confidence, threshold, label, reason),
                "valid": valid,
                "policy_version": int(policy_version),
            }
        )

    def correct_step(self, step_id: int, action: str) -> None:
        """Turn autonomous step ``step_id`` into a corrective demonstration with ``action``."""
        self._correct_step(step_id, self._name(action, "action"))

    def steps(self, trial: int | None = None) -> list[TaskStep]:
        """Every executed step (of ``trial`` only, when given), in order of execution."""
        return [
            TaskStep(
                **fields,
                state=_read_vector(state),
                action=str(act),
                policy_action=None if pol is None else str(pol),
                valid_actions=None if valid is None else tuple(json.loads(valid)),
            )
            for fields, (state, act, pol, valid) in self._step_rows(trial)
        ]

    def demonstrations(self) -> list[TaskDemonstration]:
        """Every demonstration, in the order the learner received them."""
        return [
            TaskDemonstration(int(r[0]), int(r[1]), _read_vector(r[2]), str(r[3]), str(r[4]))
            for r in self._demonstration_rows()
        ]

    def training_data(self) -> tuple[NDArray[np.float64], list[str]]:
        """The demonstrations as ``(X, names)``: states, and the action names in order.

        Map the names back to the task's actions (``dict(zip(names, task.actions))``) before
        :meth:`CBALearner.add_demonstrations`.
        """
        demos = self.demonstrations()
        if not demos:
            return np.empty((0, 0)), []
        X = np.array([d.state for d in demos], dtype=np.float64)
        return X, [d.action for d in demos]

    def training_context(self) -> tuple[list[int], list[str | None]]:
        """Each demonstration's trial, and for a correction the name of the robot's action it
        replaced (``None`` otherwise); map the names as those of :meth:`training_data`."""
        return self._demonstration_context()


def session_domain(path: str | os.PathLike[str]) -> str | None:
    """The domain of an existing session file (``"obstacle"`` for version 1), without locking it.

    ``None`` when there is no such file, or it cannot be read as a session: opening it with a
    store then creates it, or says what is wrong with it.
    """
    p = Path(path)
    if not p.is_file() or p.stat().st_size == 0:
        return None
    try:
        if not is_sqlite(p):
            return None
        conn = read_only(p)
    except (OSError, sqlite3.Error):
        return None
    try:
        rows = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    except sqlite3.Error:
        return None
    finally:
        conn.close()
    if rows.get("format") != SESSION_FORMAT:
        return None
    if rows.get("version") == "1":
        return "obstacle"
    domain = rows.get("domain")
    return str(domain) if domain else None


def resolve_domain(path: str | os.PathLike[str], domain: str | None = None) -> str:
    """The domain a session file is for: its own when it exists, else ``domain`` or obstacle.

    Raises
    ------
    SessionError
        If the file holds a session of a domain other than ``domain``.
    """
    stored = session_domain(path)
    if stored is not None and domain is not None and stored != domain:
        raise SessionError(
            f"session file {path} holds a session of the domain {stored!r}, not {domain!r}; "
            f"resume it with --domain {stored} (or without --domain), or pass another --session"
        )
    return stored or domain or "obstacle"


#: The default session file before sessions were named by domain (one file for every domain).
_FORMER_DEFAULT = "choicelfd-session.sqlite"


def default_session(domain: str | None = None, directory: str | os.PathLike[str] = ".") -> Path:
    """The session file ``choicelfd teach`` uses without ``--session``: one per domain.

    ``choicelfd-<domain>.sqlite`` in ``directory`` (``choicelfd-obstacle.sqlite`` without a
    domain), so that teaching a second domain starts its own session instead of being refused
    by the first one's file. A file of the former default name there is pointed out (logged).
    """
    chosen = domain or "obstacle"
    if not isinstance(chosen, str) or not chosen or any(c in chosen for c in "/\\\0"):
        raise ValueError(f"domain must be a task's name; got {domain!r}")
    folder = Path(directory)
    former = folder / _FORMER_DEFAULT
    if former.is_file():
        logger.warning(
            "%s, the former default session file, is here; this session is %s: pass "
            "--session %s to resume that one",
            former,
            f"choicelfd-{chosen}.sqlite",
            former,
        )
    return folder / f"choicelfd-{chosen}.sqlite"


def open_session(
    path: str | os.PathLike[str],
    *,
    domain: str | None = None,
    actions: Sequence[str] | None = None,
    seed: int | None = None,
) -> SessionStore | TaskSessionStore:
    """Open (or create) a session file of either format version.

    An existing file opens in its own format; ``domain``, when given, must be its domain. A new
    file is an obstacle session (version 1) unless ``domain`` names another task, whose action
    names ``actions`` must then give (version 2).

    Raises
    ------
    SessionError
        If the file holds a session of another domain, or cannot be used.
    """
    chosen = resolve_domain(path, domain)
    if chosen == "obstacle":
        return SessionStore(path, seed=seed)
    return TaskSessionStore(path, domain=chosen, actions=actions, seed=seed)
