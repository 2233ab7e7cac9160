"""Durable teaching sessions of any task: every step and demonstration in one SQLite file.

A session file is the whole memory of a teaching console: the trials the robot ran, every step it
took and, above all, every demonstration the teacher gave. The console writes a demonstration
(and the step it belongs to) in a committed transaction *before* it answers the browser, with the
database in write-ahead-log mode and ``synchronous=FULL``, so that every commit is on disk when
``COMMIT`` returns. Killing the server (``kill -9``, a power cut after the fsync) loses nothing
the teacher was told was stored. Starting the console again on the same file replays the stored
demonstrations, in the order the learner received them, into a fresh
:class:`~choicelfd.CBALearner`, which then fits the same policy.

One store, :class:`SessionStore`, serves every domain: the obstacle domain, highway driving,
MiniGrid, a :class:`~choicelfd.tasks.Task` of your own. This module is pure storage: no web
framework, no learner. It is usable on its own, for instance to inspect a session or to export
it (while no console has it open)::

    from choicelfd.web.session import SessionStore
    with SessionStore("choicelfd-obstacle.sqlite") as store:
        print(store.counts())
        store.to_library().save("choicelfd-obstacle.jsonl")
        policy = store.policy()  # the trained policy, as the console acts with it

File format ``choicelfd-session``, version 3
--------------------------------------------
An SQLite 3 database with four tables:

* ``meta(key, value)``: ``format`` (``"choicelfd-session"``), ``version`` (``"3"``), ``domain``
  (the task's name, e.g. ``"obstacle"``, ``"minigrid"``), ``actions`` (a JSON array of the
  task's action names, in its order), ``seed`` (the session's root seed), ``options`` (``"1"``
  when option classes are on), ``env_kwargs`` (JSON: the obstacle environment's keyword
  arguments), ``created`` (Unix time) and ``choicelfd`` (the version that created the file).
* ``trials(trial, seed, started, outcome, final_state, final_true_state)``: one row per trial,
  from 0; ``outcome`` is null while the trial runs, then ``succeeded``, ``failed`` (the episode
  ended without success: the obstacle domain's collision), ``truncated`` (the time limit),
  ``abandoned`` (the teacher started a new trial) or ``interrupted`` (the server stopped during
  the trial); the final states are JSON arrays, or null.
* ``steps(id, trial, t, state, true_state, action, source, policy_action, confidence, threshold,
  label, reason, valid, tolerated, policy_version, created)``: one row per step executed, ``id``
  from 1 in the order of execution, ``t`` from 0 within its trial. ``state`` is what the robot
  saw when it decided, ``true_state`` where it truly was (null where the domain does not say);
  ``action`` the action executed (by name), ``source`` where it came from (``ce``, ``cd``,
  ``autonomous``; a corrected step is ``cd`` and its ``policy_action`` is what the robot had
  done), ``valid`` and ``tolerated`` the oracle's valid actions there and those a lenient
  teacher lets pass (JSON arrays of names in the task's order; null without an oracle).
* ``demonstrations(id, step, state, action, source, created)``: the learner's training data, in
  the order it received them (``id`` from 1); ``source`` is ``ce`` (the robot asked) or ``cd``
  (the teacher corrected step ``step``).

Files of versions 1 (the obstacle domain's, until now) and 2 (the other tasks') open too, and
are written on in their own layout (:mod:`choicelfd.web._layouts`); a store speaks one
vocabulary for all three.

One writer at a time
--------------------
A :class:`SessionStore` holds an exclusive lock on the session file itself (an OS file lock,
``flock``, :mod:`choicelfd.web._files`) from opening to :meth:`SessionStore.close`, so a second
console on the same file, by whatever name (a symbolic or a hard link), is refused with
:class:`SessionInUseError` instead of drifting apart from the first. The operating system frees
the lock when the process ends, however it ends (``kill -9`` included).
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
import time
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from choicelfd.data.library import Step, Trial, TrialLibrary
from choicelfd.envs import ENV_ID, Action
from choicelfd.web._files import SessionError, SessionInUseError, is_sqlite, read_only
from choicelfd.web._layouts import OBSTACLE_NAMES, OUTCOMES, SOURCES, vector
from choicelfd.web._sessionfile import SESSION_FORMAT, SESSION_VERSION, SessionFile

if TYPE_CHECKING:
    from choicelfd.policy import ConfidencePolicy
    from choicelfd.tasks.base import Task

__all__ = [
    "OUTCOMES",
    "SESSION_FORMAT",
    "SESSION_VERSION",
    "SessionError",
    "SessionInUseError",
    "SessionStore",
    "StoredDemonstration",
    "StoredStep",
    "StoredTrial",
    "default_session",
    "open_session",
    "resolve_domain",
    "session_domain",
]

logger = logging.getLogger(__name__)

#: The default session file before sessions were named by domain (one file for every domain).
_FORMER_DEFAULT = "choicelfd-session.sqlite"


@dataclass(frozen=True)
class StoredTrial:
    """One trial of a session (a row of ``trials``)."""

    trial: int
    seed: int
    started: float
    outcome: str | None
    final_state: tuple[float, ...] | None
    final_true_state: tuple[float, ...] | None


@dataclass(frozen=True)
class StoredStep:
    """One executed step of a session (a row of ``steps``), actions as the task's values.

    ``state`` is what the robot saw when it decided, ``true_state`` where it was (``None`` where
    the domain does not say); ``action`` the action executed and ``source`` where it came from;
    ``policy_action`` what the policy proposed (for a corrected step, the action the robot had
    taken; ``None`` before any data); ``valid_actions`` and ``tolerated_actions`` the oracle's
    sets (``None`` without an oracle).
    """

    id: int
    trial: int
    t: int
    state: tuple[float, ...]
    true_state: tuple[float, ...] | None
    action: Hashable
    source: str
    policy_action: Hashable | None
    confidence: float
    threshold: float
    label: str
    reason: str
    valid_actions: frozenset[Hashable] | None
    tolerated_actions: frozenset[Hashable] | None
    policy_version: int
    _json: dict[str, Any] = field(repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data, actions by name."""
        return dict(self._json)


@dataclass(frozen=True)
class StoredDemonstration:
    """One demonstration, in the order the learner received it (a row of ``demonstrations``)."""

    id: int
    step: int
    state: tuple[float, ...]
    action: Hashable
    source: str
    _name: str = field(repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        """The demonstration as JSON-ready data, the action by name."""
        return {
            "id": self.id,
            "step": self.step,
            "state": list(self.state),
            "action": self._name,
            "source": self.source,
        }


def _check_names(actions: Sequence[str] | None) -> tuple[str, ...] | None:
    names = None if actions is None else tuple(actions)
    if names is not None and (
        not names
        or not all(isinstance(a, str) and a for a in names)
        or len(set(names)) != len(names)
    ):
        raise ValueError(f"actions must be distinct non-empty names; got {actions!r}")
    return names


class SessionStore(SessionFile):
    """A teaching session of any task, stored in an SQLite file (WAL, ``synchronous=FULL``).

    Opening a path that does not exist creates a new session (format version 3); opening an
    existing session file (of version 1, 2 or 3) reads it back, in its own domain. Writes commit
    before the method returns, each in one transaction; group several writes, or a write and the
    work that must succeed with it, in :meth:`transaction`.

    Parameters
    ----------
    path : str or os.PathLike
        The session file.
    task : Task, optional
        The task taught: a new session's domain and actions are its own, and the store reads
        and takes actions as its values (see :meth:`bind`). An existing session must be of the
        task's domain, with its action names.
    domain : str, optional
        The domain of a new session, when no ``task`` is given (default ``"obstacle"``); an
        existing session must be of it.
    actions : sequence of str, optional
        The action names of a new session of a domain other than the obstacle's; an existing
        session must have them.
    seed : int, optional
        Root seed of a *new* session (default 0). An existing session keeps its own seed; a
        different value is logged and ignored.
    options : bool, default True
        Whether a new session starts with option classes on.
    env_kwargs : dict, optional
        Keyword arguments of the obstacle environment of a new session.

    Notes
    -----
    Actions are stored by name. Without a task, the store gives them back as the obstacle
    domain's ``Action`` members in an obstacle session, and as their names otherwise; it takes
    either.

    Raises
    ------
    SessionInUseError
        If another store (another ``choicelfd teach``) has the file open.
    SessionError
        If the file cannot be used: it is not a session file of a version this code reads, it
        is damaged, read-only, of another domain or other actions, or its directory does not
        exist. A subclass of ``ValueError``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        task: Task | None = None,
        domain: str | None = None,
        actions: Sequence[str] | None = None,
        seed: int | None = None,
        options: bool = True,
        env_kwargs: dict[str, float] | None = None,
    ) -> None:
        if task is not None:
            if domain is not None and domain != task.name:
                raise ValueError(f"domain {domain!r} is not the task's name {task.name!r}")
            domain = task.name
            actions = [task.name_of(a) for a in task.actions]
        if domain is not None and (not isinstance(domain, str) or not domain):
            raise ValueError(f"domain must be a non-empty string; got {domain!r}")
        self._want_domain = domain
        self._want_actions = _check_names(actions)
        self._new_options = bool(options)
        self._new_env_kwargs = {k: float(v) for k, v in (env_kwargs or {}).items()}
        super().__init__(path, seed=seed)
        self._names: tuple[str, ...] = (
            OBSTACLE_NAMES if self.version == 1 else tuple(json.loads(self._meta("actions")))
        )
        self._values: tuple[Hashable, ...] = (
            tuple(Action)
            if self.domain == "obstacle" and self._names == OBSTACLE_NAMES
            else self._names
        )
        if task is not None:
            self.bind(task)

    # -- meta ------------------------------------------------------------------------------------

    def _new_meta(self) -> dict[str, str]:
        domain = self._want_domain or "obstacle"
        names = self._want_actions
        if names is None:
            if domain != "obstacle":
                raise SessionError(
                    f"a new session file {self.path} needs its domain and the task's action names"
                )
            names = OBSTACLE_NAMES
        return {
            "domain": domain,
            "actions": json.dumps(list(names)),
            "options": "1" if self._new_options else "0",
            "env_kwargs": json.dumps(self._new_env_kwargs),
        }

    def _check_meta(self, meta: dict[str, str]) -> None:
        domain = "obstacle" if self.layout.version == 1 else meta.get("domain")
        if self._want_domain is not None and domain != self._want_domain:
            raise SessionError(
                f"session file {self.path} holds a session of the domain {domain!r}, not "
                f"{self._want_domain!r}; resume it with --domain {domain}, or pass another "
                "--session"
            )
        try:
            stored = (
                OBSTACLE_NAMES
                if self.layout.version == 1
                else tuple(json.loads(meta.get("actions", "null")))
            )
        except (TypeError, ValueError):
            raise SessionError(f"{self.path}: the meta table has no valid 'actions'") from None
        if self._want_actions is not None and stored != self._want_actions:
            raise SessionError(
                f"session file {self.path} was taught with the actions {list(stored)}, but the "
                f"{domain} task now has {list(self._want_actions)}; its demonstrations cannot be "
                "replayed: pass another --session"
            )

    @property
    def domain(self) -> str:
        """The task's name (``"obstacle"`` for a version 1 file)."""
        return "obstacle" if self.version == 1 else self._meta("domain")

    @property
    def action_names(self) -> tuple[str, ...]:
        """The task's action names, in its order."""
        return self._names

    @property
    def action_values(self) -> tuple[Hashable, ...]:
        """The actions as this store reads and takes them (see :meth:`bind`)."""
        return self._values

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the session's obstacle environment (empty elsewhere)."""
        return dict(json.loads(self._meta("env_kwargs", "{}")))

    def bind(self, task: Task) -> None:
        """Read and take actions as ``task``'s values (the file keeps their names).

        Raises
        ------
        SessionError
            If the task's action names are not the session's.
        """
        names = tuple(task.name_of(a) for a in task.actions)
        if names != self._names:
            raise SessionError(
                f"session {self.path} has the actions {list(self._names)}, task {task.name!r} "
                f"has {list(names)}"
            )
        self._values = tuple(task.actions)

    def _name(self, value: Any, what: str) -> str:
        """The stored name of action ``value`` (a value of :attr:`action_values`, or a name)."""
        try:
            if value in self._values:
                return self._names[self._values.index(value)]
        except TypeError:  # unhashable, or not comparable
            pass
        if isinstance(value, str) and value in self._names:
            return value
        raise ValueError(f"{what} must be one of {', '.join(self._names)}; got {value!r}")

    def _value(self, name: str) -> Hashable:
        return self._values[self._names.index(name)]

    def _stored_set(self, values: Iterable[Any] | None, what: str) -> str | None:
        if values is None:
            return None
        return self.layout.names({self._name(v, what) for v in values}, self._names)

    def _set_of(self, text: str | None) -> frozenset[Hashable] | None:
        names = self.layout.read_names(text)
        return None if names is None else frozenset(self._value(n) for n in names)

    # -- trials ----------------------------------------------------------------------------------

    def trials(self) -> list[StoredTrial]:
        """Every trial, in order."""
        return [StoredTrial(*row) for row in self._trial_rows()]

    # -- steps and demonstrations ----------------------------------------------------------------

    def add_step(
        self,
        *,
        trial: int,
        t: int,
        state: ArrayLike,
        action: Any,
        source: str,
        true_state: ArrayLike | None = None,
        valid_actions: Iterable[Any] | None = None,
        tolerated_actions: Iterable[Any] | None = None,
        policy_action: Any = None,
        confidence: float = 0.0,
        threshold: float = 0.0,
        label: str = "",
        reason: str = "",
        policy_version: int = 0,
    ) -> int:
        """Store an executed step; a ``ce`` step stores its demonstration too. Return the id."""
        if source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}; got {source!r}")
        if source == "cd":
            raise ValueError("a cd step is stored with correct_step(), not add_step()")
        lay = self.layout
        vec = vector(state, "state")
        true = None if true_state is None else vector(true_state, "true_state")
        row: dict[str, Any] = {
            "trial": int(trial),
            "t": int(t),
            **dict(zip(lay.state_columns, lay.state(vec), strict=True)),
            **dict(zip(lay.true_columns, lay.true_state(true), strict=True)),
            "action": self._name(action, "action"),
            "source": source,
            "policy_action": None
            if policy_action is None
            else self._name(policy_action, "policy_action"),
            "confidence": float(confidence),
            "threshold": float(threshold),
            "label": str(label),
            "reason": str(reason),
            "valid": self._stored_set(valid_actions, "valid action"),
            "policy_version": int(policy_version),
            "created": time.time(),
        }
        if lay.tolerated:
            row["tolerated"] = self._stored_set(tolerated_actions, "tolerated action")
        with self.transaction():
            cur = self._db.execute(
                f"INSERT INTO steps ({', '.join(row)}) VALUES ({', '.join('?' * len(row))})",
                tuple(row.values()),
            )
            step_id = int(cur.lastrowid or 0)
            if source == "ce":
                self._insert_demonstration(step_id, lay.state(vec), row["action"], "ce")
        return step_id

    def _insert_demonstration(
        self, step_id: int, state: Sequence[Any], action: str, source: str
    ) -> None:
        columns = self.layout.state_columns
        cols = ", ".join(("step", *columns, "action", "source", "created"))
        marks = ", ".join("?" * (len(columns) + 4))
        self._db.execute(
            f"INSERT INTO demonstrations ({cols}) VALUES ({marks})",
            (step_id, *state, action, source, time.time()),
        )

    def correct_step(self, step_id: int, action: Any) -> None:
        """Turn autonomous step ``step_id`` into a corrective demonstration with ``action``.

        The step keeps its decision-time state; its ``action`` becomes the correction, its
        ``source`` ``cd``, and the demonstration is appended to the learner's data.
        """
        name = self._name(action, "action")
        columns = self.layout.state_columns
        n = len(columns)
        with self.transaction():
            row = self._db.execute(
                f"SELECT {', '.join(columns)}, source, action FROM steps WHERE id = ?",
                (int(step_id),),
            ).fetchone()
            if row is None:
                raise ValueError(f"there is no step {step_id} in {self.path}")
            if row[n] != "autonomous":
                raise ValueError(
                    f"step {step_id} was a {row[n]} step; only an autonomous step can be corrected"
                )
            self._db.execute(
                "UPDATE steps SET action = ?, source = 'cd', policy_action = ? WHERE id = ?",
                (name, row[n + 1], int(step_id)),
            )
            self._insert_demonstration(int(step_id), row[:n], name, "cd")

    def steps(self, trial: int | None = None) -> list[StoredStep]:
        """Every executed step (of ``trial`` only, when given), in order of execution."""
        lay = self.layout
        own = (*lay.state_columns, *lay.true_columns, "valid")
        own += ("tolerated",) if lay.tolerated else ()
        common: tuple[str, ...] = ("id", "trial", "t", "action", "source", "policy_action")
        common += ("confidence", "threshold", "label", "reason", "policy_version")
        sql = f"SELECT {', '.join((*common, *own))} FROM steps"
        args: tuple[int, ...] = ()
        if trial is not None:
            sql += " WHERE trial = ?"
            args = (int(trial),)
        return [self._step(r, len(common)) for r in self._db.execute(sql + " ORDER BY id", args)]

    def _step(self, r: Sequence[Any], n: int) -> StoredStep:
        lay = self.layout
        k, j = len(lay.state_columns), len(lay.true_columns)
        state = lay.read_state(r[n : n + k])
        true = lay.read_true_state(r[n + k : n + k + j])
        valid_text = r[n + k + j]
        tolerated_text = r[n + k + j + 1] if lay.tolerated else None
        valid, tolerated = self._set_of(valid_text), self._set_of(tolerated_text)
        fields: dict[str, Any] = {
            "id": int(r[0]),
            "trial": int(r[1]),
            "t": int(r[2]),
            "source": str(r[4]),
            "confidence": float(r[6]),
            "threshold": float(r[7]),
            "label": str(r[8]),
            "reason": str(r[9]),
            "policy_version": int(r[10]),
        }
        ordered = [a for a in self._names if a in (lay.read_names(valid_text) or ())]
        as_json = {
            **fields,
            "state": list(state),
            "true_state": None if true is None else list(true),
            "action": r[3],
            "policy_action": r[5],
            "valid": None if valid is None else ordered,
        }
        return StoredStep(
            **fields,
            state=state,
            true_state=true,
            action=self._value(r[3]),
            policy_action=None if r[5] is None else self._value(r[5]),
            valid_actions=valid,
            tolerated_actions=tolerated,
            _json=as_json,
        )

    def demonstrations(self) -> list[StoredDemonstration]:
        """Every demonstration, in the order the learner received them."""
        lay = self.layout
        cols = ", ".join(("id", "step", *lay.state_columns, "action", "source"))
        k = len(lay.state_columns)
        return [
            StoredDemonstration(
                int(r[0]),
                int(r[1]),
                lay.read_state(r[2 : 2 + k]),
                self._value(r[2 + k]),
                str(r[3 + k]),
                _name=str(r[2 + k]),
            )
            for r in self._db.execute(f"SELECT {cols} FROM demonstrations ORDER BY id")
        ]

    def training_data(self) -> tuple[NDArray[np.float64], list[Hashable]]:
        """The demonstrations as ``(X, y)`` for :meth:`CBALearner.add_demonstrations`."""
        demos = self.demonstrations()
        if not demos:
            return np.empty((0, 0)), []
        return np.array([d.state for d in demos], dtype=np.float64), [d.action for d in demos]

    def training_context(self) -> tuple[list[int], list[Hashable | None]]:
        """What the learner knew of each demonstration besides ``(X, y)``: its trial, and for a
        correction the robot's action it replaced (``trials`` and ``corrects`` of
        :meth:`CBALearner.add_demonstrations`).

        A demonstration whose step is missing (a damaged file) counts as a trial of its own.
        """
        rows = self._db.execute(
            "SELECT s.trial, d.source, s.policy_action FROM demonstrations AS d "
            "LEFT JOIN steps AS s ON s.id = d.step ORDER BY d.id"
        ).fetchall()
        trials = [int(t) if t is not None else -1 - i for i, (t, _, _) in enumerate(rows)]
        corrects = [
            self._value(pol) if src == "cd" and pol is not None else None for _, src, pol in rows
        ]
        return trials, corrects

    # -- what the session taught -----------------------------------------------------------------

    def _task(self, task: Task | None) -> Task:
        from choicelfd.web._tasks import DOMAINS, domain_task

        if task is not None:
            return task
        if self.domain not in DOMAINS:
            raise ValueError(
                f"session {self.path} was taught on the task {self.domain!r}: pass that task"
            )
        return domain_task(self.domain, self.env_kwargs)

    def policy(self, task: Task | None = None) -> ConfidencePolicy | None:
        """The session's trained policy, as the console acts with it; ``None`` before any answer.

        The console's policy (:func:`~choicelfd.web._tasks.make_policy`: option classes as the
        session has them, its seed, the task's commitment) fitted on every stored demonstration
        in the order the learner received them, with the trial of each and the robot's action
        each correction replaced, which is what a console started on this file resumes. The
        result is the console's :attr:`CBALearner.policy_ <choicelfd.CBALearner>`: run it alone
        with ``policy.episode()``, or share it with :func:`choicelfd.save_policy`. ``task`` is
        the session's own (needed only for a task that is not one of the console's domains).
        """
        from choicelfd.learner import CBALearner
        from choicelfd.web._tasks import make_policy

        task = self._task(task)
        self.bind(task)
        X, y = self.training_data()
        if not y:
            return None
        learner = CBALearner(
            make_policy(task, self.options, self.seed),
            actions=list(task.actions),
            random_state=self.seed,
        )
        trials, corrects = self.training_context()
        learner.add_demonstrations(X, y, trials, corrects=corrects)
        return learner.policy_

    def to_library(self, task: Task | None = None) -> TrialLibrary:
        """The session's trials as a :class:`~choicelfd.data.TrialLibrary`.

        Every trial with at least one step becomes a :class:`~choicelfd.data.Trial` whose steps
        are the executed ones: the state the robot saw, where it truly was (where the domain
        says), the action taken (the teacher's demonstration, the correction, or the robot's own
        action that the teacher let stand) and the oracle's sets. A trial that did not succeed or
        fail (abandoned, interrupted, still running, or cut by the time limit) is marked
        ``truncated``. The library can be saved as JSON Lines and replayed like a recorded one.

        Raises
        ------
        ValueError
            If the session's steps have no valid actions (a task without an oracle).
        """
        chosen = self._task(task) if task is not None or self.domain == "obstacle" else None
        if chosen is not None:
            self.bind(chosen)
        trials = self._library_trials(chosen)
        config: dict[str, Any] = {
            "source": "choicelfd teach",
            "session": self.path.name,
            "domain": self.domain,
            "seed": self.seed,
            "options": self.options,
            "n_trials": len(trials),
        }
        if self.domain == "obstacle":
            config.update(env_id=ENV_ID, env_kwargs=self.env_kwargs)
        return TrialLibrary(trials, config, actions=self._values, action_names=self._names)

    def _library_trials(self, task: Task | None) -> list[Trial]:
        from choicelfd.web._tasks import committed

        by_trial: dict[int, list[StoredStep]] = {}
        for s in self.steps():
            if s.valid_actions is None:
                raise ValueError(
                    f"session {self.path} ({self.domain}) stored no valid actions: a task "
                    "without an oracle cannot be exported as a trial library"
                )
            by_trial.setdefault(s.trial, []).append(s)
        out: list[Trial] = []
        for tr in self.trials():
            steps = by_trial.get(tr.trial, [])
            if not steps:
                continue
            out.append(
                Trial(
                    steps=tuple(
                        Step(
                            s.state,
                            s.true_state,
                            s.action,
                            s.valid_actions or frozenset(),
                            s.tolerated_actions,
                        )
                        for s in steps
                    ),
                    side=committed(task, (s.action for s in steps)),
                    collided=tr.outcome == "failed",
                    passed=tr.outcome == "succeeded",
                    truncated=tr.outcome not in ("succeeded", "failed"),
                    index=len(out),
                    seed=tr.seed,
                    final_state=tr.final_state,
                    final_true_state=tr.final_true_state if steps[0].true_state else None,
                )
            )
        return out

    def export(self, path: str | os.PathLike[str], task: Task | None = None) -> Path:
        """Write :meth:`to_library` to ``path`` as ``choicelfd-trials`` JSON Lines."""
        return self.to_library(task).save(path)


# -- which file, which domain ----------------------------------------------------------------------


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
) -> SessionStore:
    """Open (or create) a session file; ``domain``, when given, must be an existing file's.

    A new file is an obstacle session unless ``domain`` names another task, whose action names
    ``actions`` must then give.

    Raises
    ------
    SessionError
        If the file holds a session of another domain, or cannot be used.
    """
    chosen = resolve_domain(path, domain)
    return SessionStore(path, domain=chosen, actions=actions, seed=seed)
