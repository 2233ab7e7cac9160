"""Durable teaching sessions: every step and demonstration in one SQLite file.

A session file is the whole memory of a teaching console: the trials the robot ran, every step it
took and, above all, every demonstration the teacher gave. The console writes a demonstration
(and the step it belongs to) in a committed transaction *before* it answers the browser, with the
database in write-ahead-log mode and ``synchronous=FULL``, so that every commit is on disk when
``COMMIT`` returns. Killing the server (``kill -9``, a power cut after the fsync) loses nothing
the teacher was told was stored. Starting the console again on the same file replays the stored
demonstrations, in the order the learner received them, into a fresh
:class:`~choicelfd.CBALearner`, which then fits the same policy.

This module is pure storage: no web framework, no learner. It is usable on its own, for instance
to inspect a session or to export it (while no console has it open)::

    from choicelfd.web.session import SessionStore
    with SessionStore("teach-session.sqlite") as store:
        print(store.counts())
        store.to_library().save("teach-session.jsonl")
        policy = store.policy()  # the trained policy, as the console acts with it

File format ``choicelfd-session``, version 1
--------------------------------------------
An SQLite 3 database with four tables:

* ``meta(key, value)``: ``format`` (``"choicelfd-session"``), ``version`` (``"1"``), ``seed`` (the
  session's root seed), ``options`` (``"1"`` when option classes are on), ``env_kwargs`` (JSON),
  ``created`` (Unix time) and ``choicelfd`` (the version that created the file).
* ``trials(trial, seed, started, outcome, final_x, final_y, final_true_x, final_true_y)``: one row
  per trial, from 0; ``outcome`` is null while the trial runs, then ``passed``, ``collided``,
  ``truncated`` (the time limit), ``abandoned`` (the teacher started a new trial) or
  ``interrupted`` (the server stopped during the trial).
* ``steps(id, trial, t, x, y, true_x, true_y, action, source, policy_action, confidence,
  threshold, label, reason, valid, policy_version, created)``: one row per step executed, ``id``
  from 1 in the order of execution, ``t`` from 0 within its trial. ``x, y`` is what the robot saw
  (its decision-time state, mm), ``true_x, true_y`` where it was. ``action`` is the action
  executed, ``source`` where it came from (``ce``, ``cd``, ``autonomous``; a corrected step is
  ``cd`` and its ``policy_action`` is what the robot had done), ``valid`` the oracle's valid
  actions there as letters in the order F, L, R.
* ``demonstrations(id, step, x, y, action, source, created)``: the learner's training data, in the
  order it received them (``id`` from 1). ``source`` is ``ce`` (the robot asked) or ``cd`` (the
  teacher corrected step ``step``).

Actions are written by their letter (``F``, ``L``, ``R``).

Version 2, for any task (:mod:`choicelfd.web.task_session`), stores the domain's name and the
states as JSON arrays. Obstacle sessions are still written in version 1, which this module reads
and writes; :func:`choicelfd.web.open_session` opens a file of either version.

One writer at a time
--------------------
A :class:`SessionStore` holds an exclusive lock on the session file itself (an OS file lock,
``flock``, :mod:`choicelfd.web._files`) from opening to :meth:`SessionStore.close`, so a second
console on the same file, by whatever name (a symbolic or a hard link), is refused with
:class:`SessionInUseError` instead of drifting apart from the first. The operating system frees
the lock when the process ends, however it ends (``kill -9`` included).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sqlite3
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from choicelfd.data.library import Step, Trial, TrialLibrary
from choicelfd.envs import ENV_ID
from choicelfd.envs.domain import Action
from choicelfd.envs.oracle import committed_side
from choicelfd.web._files import (
    SIDE_FILES,
    FileLock,
    SessionError,
    SessionInUseError,
    is_sqlite,
    no_new_side_files,
    read_only,
)

if TYPE_CHECKING:
    from choicelfd.policy import ConfidencePolicy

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
]

logger = logging.getLogger(__name__)

#: The ``format`` value in a session file's ``meta`` table.
SESSION_FORMAT = "choicelfd-session"
#: The version of the session format this module writes and reads.
SESSION_VERSION = 1
#: How a trial may end.
OUTCOMES = ("passed", "collided", "truncated", "abandoned", "interrupted")

_SOURCES = ("ce", "cd", "autonomous")
#: Which class reads each version of the format (the message for a file opened by the other).
_READERS = {"1": "SessionStore", "2": "TaskSessionStore (choicelfd.web.task_session)"}

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE trials (
    trial        INTEGER PRIMARY KEY,
    seed         INTEGER NOT NULL,
    started      REAL    NOT NULL,
    outcome      TEXT CHECK (outcome IN ('passed', 'collided', 'truncated', 'abandoned',
                                         'interrupted')),
    final_x      REAL,
    final_y      REAL,
    final_true_x REAL,
    final_true_y REAL
);
CREATE TABLE steps (
    id             INTEGER PRIMARY KEY,
    trial          INTEGER NOT NULL REFERENCES trials (trial),
    t              INTEGER NOT NULL,
    x              REAL    NOT NULL,
    y              REAL    NOT NULL,
    true_x         REAL    NOT NULL,
    true_y         REAL    NOT NULL,
    action         TEXT    NOT NULL CHECK (action IN ('F', 'L', 'R')),
    source         TEXT    NOT NULL CHECK (source IN ('ce', 'cd', 'autonomous')),
    policy_action  TEXT,
    confidence     REAL    NOT NULL,
    threshold      REAL    NOT NULL,
    label          TEXT    NOT NULL,
    reason         TEXT    NOT NULL,
    valid          TEXT    NOT NULL,
    policy_version INTEGER NOT NULL,
    created        REAL    NOT NULL,
    UNIQUE (trial, t)
);
CREATE TABLE demonstrations (
    id      INTEGER PRIMARY KEY,
    step    INTEGER NOT NULL UNIQUE REFERENCES steps (id),
    x       REAL    NOT NULL,
    y       REAL    NOT NULL,
    action  TEXT    NOT NULL CHECK (action IN ('F', 'L', 'R')),
    source  TEXT    NOT NULL CHECK (source IN ('ce', 'cd')),
    created REAL    NOT NULL
);
"""


def _letters(actions: Sequence[Action] | frozenset[Action]) -> str:
    return "".join(a.name for a in sorted(Action(a) for a in actions))


def _pair(value: ArrayLike, name: str) -> tuple[float, float]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be a finite (x, y) pair in mm; got {value!r}")
    return float(arr[0]), float(arr[1])


def _action(value: Any, name: str) -> Action:
    if isinstance(value, Action):
        return value
    if isinstance(value, str) and value in Action.__members__:
        return Action[value]
    raise ValueError(f"{name} must be one of F, L, R; got {value!r}")


@dataclass(frozen=True)
class StoredTrial:
    """One trial of a session (a row of ``trials``)."""

    trial: int
    seed: int
    started: float
    outcome: str | None
    final_state: tuple[float, float] | None
    final_true_state: tuple[float, float] | None


@dataclass(frozen=True)
class StoredStep:
    """One executed step of a session (a row of ``steps``).

    ``state`` is what the robot saw when it decided, ``true_state`` where it was; ``action`` the
    action executed and ``source`` where it came from; ``policy_action`` what the policy proposed
    (for a corrected step, the action the robot had taken; ``None`` before any data).
    """

    id: int
    trial: int
    t: int
    state: tuple[float, float]
    true_state: tuple[float, float]
    action: Action
    source: str
    policy_action: Action | None
    confidence: float
    threshold: float
    label: str
    reason: str
    valid_actions: frozenset[Action]
    policy_version: int

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data, actions as letters."""
        return {
            "id": self.id,
            "trial": self.trial,
            "t": self.t,
            "state": list(self.state),
            "true_state": list(self.true_state),
            "action": self.action.name,
            "source": self.source,
            "policy_action": None if self.policy_action is None else self.policy_action.name,
            "confidence": self.confidence,
            "threshold": self.threshold,
            "label": self.label,
            "reason": self.reason,
            "valid": _letters(self.valid_actions),
            "policy_version": self.policy_version,
        }


@dataclass(frozen=True)
class StoredDemonstration:
    """One demonstration, in the order the learner received it (a row of ``demonstrations``)."""

    id: int
    step: int
    state: tuple[float, float]
    action: Action
    source: str

    def to_json(self) -> dict[str, Any]:
        """The demonstration as JSON-ready data, the action as a letter."""
        return {
            "id": self.id,
            "step": self.step,
            "state": list(self.state),
            "action": self.action.name,
            "source": self.source,
        }


class _Probe(Exception):
    """Rolls back the write probe of :meth:`_SessionFile._check_writable`."""


class _SessionFile:
    """What every session format shares: the file lock, WAL with ``synchronous=FULL``, the
    checks on opening, transactions, the ``meta`` table and the trials' bookkeeping.

    A subclass names its format ``_version`` and its trial ``_outcomes``, and creates a new file
    in :meth:`_create` (from parameters it sets before calling ``__init__``).
    """

    _version: ClassVar[int]
    _outcomes: ClassVar[tuple[str, ...]]

    def __init__(self, path: str | os.PathLike[str], *, seed: int | None = None) -> None:
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ValueError(f"seed must be an int >= 0; got {seed!r}")
        self.path = Path(path)
        if self.path.is_dir():
            raise SessionError(f"session path {self.path} is a directory, expected a file")
        parent = self.path.parent
        if not parent.is_dir():
            raise SessionError(
                f"cannot create session file {self.path}: the directory {parent} does not exist"
            )
        self._conn: sqlite3.Connection | None = None
        self._in_transaction = False
        self._lock = FileLock(self.path)
        self._lock.acquire()
        exists = True
        try:
            exists = self.path.exists() and self.path.stat().st_size > 0
            self._open(exists, seed)
        except BaseException:
            conn, self._conn = self._conn, None
            if conn is not None:
                conn.close()
            if not exists:  # a new session that could not be created: leave no half-made file
                for suffix in ("", *SIDE_FILES):
                    with contextlib.suppress(OSError):
                        os.unlink(f"{self.path}{suffix}")
            self._lock.release()
            raise
        if seed is not None and exists and seed != self.seed:
            logger.warning("session %s has seed %d; ignoring seed=%d", self.path, self.seed, seed)

    # -- setting up ------------------------------------------------------------------------------

    def _open(self, exists: bool, seed: int | None) -> None:
        """Check the file (read-only), or create it; connect, configure, and make sure it can be
        written. A refused file is left as it was, with no side files."""
        try:
            if exists:
                self._inspect()
            with no_new_side_files(self.path):
                self._conn = sqlite3.connect(
                    self.path, isolation_level=None, check_same_thread=False, timeout=10.0
                )
                try:
                    self._configure()
                    if not exists:
                        self._create(0 if seed is None else seed)
                    self._check_writable()
                except BaseException:
                    conn, self._conn = self._conn, None
                    conn.close()
                    raise
        except sqlite3.Error as exc:
            if "readonly" in str(exc):
                raise self._read_only(exc) from None
            raise SessionError(f"cannot open session file {self.path}: {exc}") from None
        except OSError as exc:
            raise SessionError(
                f"cannot open session file {self.path}: {exc.strerror or exc}"
            ) from None

    @property
    def _db(self) -> sqlite3.Connection:
        if self._conn is None:
            raise SessionError(f"session file {self.path} is closed")
        return self._conn

    def _configure(self) -> None:
        try:
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            if "readonly" in str(exc):
                raise self._read_only(exc) from None
            raise SessionError(f"{self.path} is not a choicelfd session file ({exc})") from None
        if str(mode).lower() != "wal":
            raise SessionError(f"{self.path}: could not switch the journal to WAL (got {mode!r})")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        if int(self._db.execute("PRAGMA synchronous").fetchone()[0]) != 2:
            raise SessionError(f"{self.path}: could not set synchronous=FULL")

    def _read_only(self, exc: Exception) -> SessionError:
        return SessionError(
            f"session file {self.path} is read-only ({exc}); the console stores every "
            "demonstration in it: make it writable, or pass another --session"
        )

    def _check_writable(self) -> None:
        """Write and roll back, so a read-only or immutable file is refused now, not mid-session."""
        try:
            with self.transaction():
                self._db.execute("UPDATE meta SET value = value WHERE key = 'format'")
                raise _Probe
        except _Probe:
            pass
        except sqlite3.OperationalError as exc:
            if "readonly" in str(exc):
                raise self._read_only(exc) from None
            raise

    def _create(self, seed: int) -> None:
        """Write the schema and ``meta`` of a new file."""
        raise NotImplementedError

    def _check_meta(self, meta: dict[str, str]) -> None:
        """Further checks of an existing file's ``meta`` (after format and version)."""

    def _inspect(self) -> None:
        """Check an existing file's format and ``meta`` without writing to it or beside it."""
        if not is_sqlite(self.path):
            raise SessionError(
                f"{self.path} is not a choicelfd session file (file is not a database); "
                "nothing was changed in it: pass a new file name or an existing session"
            )
        conn = read_only(self.path)
        try:
            self._check_format(conn)
        except sqlite3.DatabaseError as exc:
            raise SessionError(f"{self.path} is not a choicelfd session file ({exc})") from None
        finally:
            conn.close()

    def _check_format(self, db: sqlite3.Connection) -> None:
        try:
            problems = [str(r[0]) for r in db.execute("PRAGMA quick_check").fetchall()]
        except sqlite3.DatabaseError as exc:
            problems = [str(exc)]
        if problems != ["ok"]:
            raise SessionError(
                f"session file {self.path} is damaged ({problems[0]}"
                f"{'; ...' if len(problems) > 1 else ''}); nothing was changed in it: restore "
                "a copy, or pass another --session"
            )
        try:
            rows = dict(db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError:
            raise SessionError(
                f"{self.path} is not a choicelfd session file (no meta table); nothing was "
                "changed in it: pass a new file name or an existing session"
            ) from None
        if rows.get("format") != SESSION_FORMAT:
            raise SessionError(
                f"{self.path}: format is {rows.get('format')!r}, expected {SESSION_FORMAT!r}"
            )
        version = rows.get("version")
        if version != str(self._version):
            if version in _READERS:
                raise SessionError(
                    f"{self.path} is a version {version} session file, which {_READERS[version]} "
                    f"reads, not {type(self).__name__}; choicelfd.web.open_session() opens either"
                )
            raise SessionError(
                f"{self.path}: session format version {version!r} is not supported; this "
                f"choicelfd reads versions {', '.join(sorted(_READERS))}"
            )
        self._check_meta(rows)

    # -- transactions ----------------------------------------------------------------------------

    @contextmanager
    def transaction(self) -> Iterator[None]:
        """Run the body in one transaction: committed (and on disk) at the end, or rolled back.

        Nested uses join the outer transaction. Anything the body raises rolls back every write
        of the transaction and propagates.
        """
        if self._in_transaction:
            yield
            return
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        self._in_transaction = True
        try:
            try:
                yield
            except BaseException:
                self._rollback()
                raise
            try:
                db.execute("COMMIT")
            except BaseException:  # e.g. the disk is full: nothing of it is kept
                self._rollback()
                raise
        finally:
            self._in_transaction = False

    def _rollback(self) -> None:
        db = self._db
        if db.in_transaction:  # SQLite may have rolled back already (a full disk, an I/O error)
            try:
                db.execute("ROLLBACK")
            except sqlite3.Error:
                logger.exception("rolling back a failed transaction on %s failed", self.path)

    def close(self) -> None:
        """Close the file (a checkpoint folds the write-ahead log back into it), free its lock."""
        conn, self._conn = self._conn, None
        try:
            if conn is not None:
                conn.close()
        finally:
            self._lock.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- meta ------------------------------------------------------------------------------------

    def _meta(self, key: str) -> str:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            raise ValueError(f"{self.path}: the meta table has no {key!r}")
        return str(row[0])

    @property
    def seed(self) -> int:
        """The session's root seed."""
        return int(self._meta("seed"))

    @property
    def options(self) -> bool:
        """Whether option classes are on."""
        return self._meta("options") == "1"

    def set_options(self, enabled: bool) -> None:
        """Switch option classes on or off (stored)."""
        with self.transaction():
            self._db.execute(
                "UPDATE meta SET value = ? WHERE key = 'options'", ("1" if enabled else "0",)
            )

    # -- trials ----------------------------------------------------------------------------------

    def begin_trial(self, seed: int) -> int:
        """Store a new trial reset with ``seed``; return its number."""
        with self.transaction():
            (n,) = self._db.execute("SELECT COALESCE(MAX(trial) + 1, 0) FROM trials").fetchone()
            self._db.execute(
                "INSERT INTO trials (trial, seed, started) VALUES (?, ?, ?)",
                (int(n), int(seed), time.time()),
            )
        return int(n)

    def next_trial(self) -> int:
        """The number the next trial will get."""
        (n,) = self._db.execute("SELECT COALESCE(MAX(trial) + 1, 0) FROM trials").fetchone()
        return int(n)

    def interrupt_open_trials(self) -> int:
        """Mark every trial still running as ``interrupted``; return how many there were."""
        with self.transaction():
            cur = self._db.execute(
                "UPDATE trials SET outcome = 'interrupted' WHERE outcome IS NULL"
            )
        return int(cur.rowcount)

    def counts(self) -> dict[str, int]:
        """Steps by source, demonstrations and trials by outcome."""
        by_source = dict(
            self._db.execute("SELECT source, COUNT(*) FROM steps GROUP BY source").fetchall()
        )
        by_outcome = dict(
            self._db.execute(
                "SELECT COALESCE(outcome, 'running'), COUNT(*) FROM trials GROUP BY outcome"
            ).fetchall()
        )
        (n_demos,) = self._db.execute("SELECT COUNT(*) FROM demonstrations").fetchone()
        out = {s: int(by_source.get(s, 0)) for s in _SOURCES}
        out["steps"] = sum(out[s] for s in _SOURCES)
        out["demonstrations"] = int(n_demos)
        out["trials"] = sum(int(v) for v in by_outcome.values())
        for o in (*self._outcomes, "running"):
            out[o] = int(by_outcome.get(o, 0))
        return out

    # -- rows (shared by the formats; a format names its state and final-state columns) --------

    #: The columns a step's (and a demonstration's) state is stored in.
    _state_columns: ClassVar[tuple[str, ...]]
    #: The columns of ``steps`` that hold its states.
    _step_columns: ClassVar[tuple[str, ...]]
    #: The columns of ``trials`` that say where a trial ended.
    _final_columns: ClassVar[tuple[str, ...]]

    def _write_schema(self, schema: str, meta: dict[str, str]) -> None:
        """Create the tables of a new file and fill its ``meta`` table, in one transaction."""
        with self.transaction():
            for statement in schema.split(";"):
                if statement.strip():
                    self._db.execute(statement)
            self._db.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())

    def _end_trial(self, trial: int, outcome: str, final: Sequence[Any]) -> None:
        """Store ``outcome`` of ``trial`` and its :attr:`_final_columns` values ``final``."""
        if outcome not in self._outcomes:
            raise ValueError(f"outcome must be one of {self._outcomes}; got {outcome!r}")
        sets = ", ".join(f"{c} = ?" for c in ("outcome", *self._final_columns))
        with self.transaction():
            self._db.execute(
                f"UPDATE trials SET {sets} WHERE trial = ?", (outcome, *final, int(trial))
            )

    def reopen_trial(self, trial: int) -> None:
        """Mark ``trial`` as running again (its last step was corrected after it ended)."""
        sets = ", ".join(f"{c} = NULL" for c in ("outcome", *self._final_columns))
        with self.transaction():
            self._db.execute(f"UPDATE trials SET {sets} WHERE trial = ?", (int(trial),))

    def _trial_rows(self) -> list[Any]:
        """``trials`` rows: trial, seed, started, outcome, then the final-state columns."""
        cols = ", ".join(("trial", "seed", "started", "outcome", *self._final_columns))
        return self._db.execute(f"SELECT {cols} FROM trials ORDER BY trial").fetchall()

    @staticmethod
    def _check_source(source: str) -> None:
        if source not in _SOURCES:
            raise ValueError(f"source must be one of {_SOURCES}; got {source!r}")
        if source == "cd":
            raise ValueError("a cd step is stored with correct_step(), not add_step()")

    @staticmethod
    def _judgement(confidence: float, threshold: float, label: str, reason: str) -> dict[str, Any]:
        """The policy's judgement at a step, as ``steps`` columns."""
        return {
            "confidence": float(confidence),
            "threshold": float(threshold),
            "label": str(label),
            "reason": str(reason),
        }

    def _insert_step(self, row: dict[str, Any]) -> int:
        """Store the ``steps`` row ``row`` (a ``ce`` step's demonstration too); return its id."""
        now = time.time()
        row = {**row, "created": now}
        with self.transaction():
            cur = self._db.execute(
                f"INSERT INTO steps ({', '.join(row)}) VALUES ({', '.join('?' * len(row))})",
                tuple(row.values()),
            )
            step_id = int(cur.lastrowid or 0)
            if row["source"] == "ce":
                state = tuple(row[c] for c in self._state_columns)
                self._insert_demonstration(step_id, state, row["action"], "ce", now)
        return step_id

    def _insert_demonstration(
        self, step_id: int, state: Sequence[Any], action: str, source: str, created: float
    ) -> None:
        cols = ", ".join(("step", *self._state_columns, "action", "source", "created"))
        marks = ", ".join("?" * (len(self._state_columns) + 4))
        self._db.execute(
            f"INSERT INTO demonstrations ({cols}) VALUES ({marks})",
            (step_id, *state, action, source, created),
        )

    def _correct_step(self, step_id: int, action: str) -> None:
        """Turn autonomous step ``step_id`` into a ``cd`` step with ``action`` (stored form)."""
        n = len(self._state_columns)
        with self.transaction():
            row = self._db.execute(
                f"SELECT {', '.join(self._state_columns)}, source, action FROM steps WHERE id = ?",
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
                (action, row[n + 1], int(step_id)),
            )
            self._insert_demonstration(int(step_id), row[:n], action, "cd", time.time())

    def _step_rows(self, trial: int | None) -> list[tuple[dict[str, Any], tuple[Any, ...]]]:
        """``steps`` rows (of ``trial`` only, when given), in order of execution.

        Each as ``(fields, own)``: the fields every format reads alike (id, trial, t, source,
        confidence, threshold, label, reason, policy_version), and the format's own values (its
        :attr:`_step_columns`, then action, policy_action, valid) as stored.
        """
        own = (*self._step_columns, "action", "policy_action", "valid")
        common = ("id", "trial", "t", "source", "confidence", "threshold", "label", "reason")
        sql = f"SELECT {', '.join((*common, 'policy_version', *own))} FROM steps"
        args: tuple[int, ...] = ()
        if trial is not None:
            sql += " WHERE trial = ?"
            args = (int(trial),)
        out = []
        for r in self._db.execute(sql + " ORDER BY id", args).fetchall():
            fields = {
                "id": int(r[0]),
                "trial": int(r[1]),
                "t": int(r[2]),
                "source": str(r[3]),
                "confidence": float(r[4]),
                "threshold": float(r[5]),
                "label": str(r[6]),
                "reason": str(r[7]),
                "policy_version": int(r[8]),
            }
            out.append((fields, tuple(r[9:])))
        return out

    def _demonstration_context(self) -> tuple[list[int], list[str | None]]:
        """For each demonstration, in the learner's order: the trial it was given in, and for a
        correction the stored name of the robot's action it replaced (``None`` otherwise).

        A demonstration whose step is missing (a damaged file) counts as a trial of its own.
        """
        rows = self._db.execute(
            "SELECT s.trial, d.source, s.policy_action FROM demonstrations AS d "
            "LEFT JOIN steps AS s ON s.id = d.step ORDER BY d.id"
        ).fetchall()
        trials = [int(t) if t is not None else -1 - i for i, (t, _, _) in enumerate(rows)]
        return trials, [pol if src == "cd" else None for _, src, pol in rows]

    def _demonstration_rows(self) -> list[Any]:
        """``demonstrations`` rows: id, step, the state columns, action, source."""
        cols = ", ".join(("id", "step", *self._state_columns, "action", "source"))
        return self._db.execute(f"SELECT {cols} FROM demonstrations ORDER BY id").fetchall()


class SessionStore(_SessionFile):
    """A teaching session stored in an SQLite file (WAL, ``synchronous=FULL``).

    Opening a path that does not exist creates a new session; opening an existing session file
    reads it back. Writes commit before the method returns, each in one transaction; group
    several writes, or a write and the work that must succeed with it, in :meth:`transaction`.

    Parameters
    ----------
    path : str or os.PathLike
        The session file.
    seed : int, optional
        Root seed of a *new* session (default 0). An existing session keeps its own seed; a
        different value is logged and ignored.
    options : bool, default True
        Whether a new session starts with option classes on.
    env_kwargs : dict, optional
        Keyword arguments of the :class:`~choicelfd.envs.ObstacleAvoidanceEnv` of a new session.

    Raises
    ------
    SessionInUseError
        If another store (another ``choicelfd teach``) has the file open.
    SessionError
        If the file cannot be used: it is not a session file of a version this code reads, it
        is damaged, read-only, or its directory does not exist. A subclass of ``ValueError``.
    """

    _version = SESSION_VERSION
    _outcomes = OUTCOMES
    _state_columns = ("x", "y")
    _step_columns = ("x", "y", "true_x", "true_y")
    _final_columns = ("final_x", "final_y", "final_true_x", "final_true_y")

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        seed: int | None = None,
        options: bool = True,
        env_kwargs: dict[str, float] | None = None,
    ) -> None:
        self._new_options = bool(options)
        self._new_env_kwargs = dict(env_kwargs or {})
        super().__init__(path, seed=seed)

    def _create(self, seed: int) -> None:
        from choicelfd import __version__

        options, env_kwargs = self._new_options, self._new_env_kwargs

        meta = {
            "format": SESSION_FORMAT,
            "version": str(SESSION_VERSION),
            "seed": str(seed),
            "options": "1" if options else "0",
            "env_kwargs": json.dumps({k: float(v) for k, v in env_kwargs.items()}),
            "created": repr(time.time()),
            "choicelfd": __version__,
        }
        self._write_schema(_SCHEMA, meta)
        logger.info("created session %s (seed %d)", self.path, seed)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the session's environment."""
        return dict(json.loads(self._meta("env_kwargs")))

    def end_trial(
        self,
        trial: int,
        outcome: str,
        final_state: ArrayLike | None = None,
        final_true_state: ArrayLike | None = None,
    ) -> None:
        """Store how ``trial`` ended (one of :data:`OUTCOMES`) and where the robot was."""
        fs = (None, None) if final_state is None else _pair(final_state, "final_state")
        ft = (
            (None, None)
            if final_true_state is None
            else _pair(final_true_state, "final_true_state")
        )
        self._end_trial(trial, outcome, (*fs, *ft))

    def trials(self) -> list[StoredTrial]:
        """Every trial, in order."""
        return [
            StoredTrial(
                int(r[0]),
                int(r[1]),
                float(r[2]),
                r[3],
                None if r[4] is None else (float(r[4]), float(r[5])),
                None if r[6] is None else (float(r[6]), float(r[7])),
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
        true_state: ArrayLike,
        action: Action | str,
        source: str,
        valid_actions: frozenset[Action],
        policy_action: Action | str | None = None,
        confidence: float = 0.0,
        threshold: float = 0.0,
        label: str = "",
        reason: str = "",
        policy_version: int = 0,
    ) -> int:
        """Store an executed step; a ``ce`` step stores its demonstration too. Return the id."""
        self._check_source(source)
        x, y = _pair(state, "state")
        tx, ty = _pair(true_state, "true_state")
        act = _action(action, "action")
        pol = None if policy_action is None else _action(policy_action, "policy_action").name
        return self._insert_step(
            {
                "trial": int(trial),
                "t": int(t),
                "x": x,
                "y": y,
                "true_x": tx,
                "true_y": ty,
                "action": act.name,
                "source": source,
                "policy_action": pol,
                **self._judgement(confidence, threshold, label, reason),
                "valid": _letters(valid_actions),
                "policy_version": int(policy_version),
            }
        )

    def correct_step(self, step_id: int, action: Action | str) -> None:
        """Turn autonomous step ``step_id`` into a corrective demonstration with ``action``.

        The step keeps its decision-time state; its ``action`` becomes the correction, its
        ``source`` ``cd``, and the demonstration is appended to the learner's data.
        """
        self._correct_step(step_id, _action(action, "action").name)

    def steps(self, trial: int | None = None) -> list[StoredStep]:
        """Every executed step (of ``trial`` only, when given), in order of execution."""
        return [
            StoredStep(
                **fields,
                state=(float(x), float(y)),
                true_state=(float(tx), float(ty)),
                action=Action[act],
                policy_action=None if pol is None else Action[pol],
                valid_actions=frozenset(Action[c] for c in valid),
            )
            for fields, (x, y, tx, ty, act, pol, valid) in self._step_rows(trial)
        ]

    def demonstrations(self) -> list[StoredDemonstration]:
        """Every demonstration, in the order the learner received them."""
        return [
            StoredDemonstration(
                int(r[0]), int(r[1]), (float(r[2]), float(r[3])), Action[r[4]], str(r[5])
            )
            for r in self._demonstration_rows()
        ]

    def training_data(self) -> tuple[NDArray[np.float64], list[Action]]:
        """The demonstrations as ``(X, y)`` for :meth:`CBALearner.add_demonstrations`."""
        demos = self.demonstrations()
        X = np.array([d.state for d in demos], dtype=np.float64).reshape(-1, 2)
        return X, [d.action for d in demos]

    def training_context(self) -> tuple[list[int], list[Action | None]]:
        """What the learner knew of each demonstration besides ``(X, y)``: its trial, and for a
        correction the robot's action it replaced (``trials`` and ``corrects`` of
        :meth:`CBALearner.add_demonstrations`)."""
        trials, corrects = self._demonstration_context()
        return trials, [None if c is None else Action[c] for c in corrects]

    def policy(self) -> ConfidencePolicy | None:
        """The session's trained policy, as the console acts with it; ``None`` before any answer.

        The console's policy (:func:`~choicelfd.web.console.make_policy`: option classes as the
        session has them, its seed) fitted on every stored demonstration in the order the
        learner received them, with the trial of each and the robot's action each correction
        replaced, which is what a console started on this file resumes. The
        result is the console's :attr:`CBALearner.policy_ <choicelfd.CBALearner>`: run it alone
        with ``policy.episode()``, or share it with :func:`choicelfd.save_policy`.
        """
        from choicelfd.learner import CBALearner
        from choicelfd.web.console import make_policy

        X, y = self.training_data()
        if not y:
            return None
        learner = CBALearner(
            make_policy(self.options, self.seed), actions=list(Action), random_state=self.seed
        )
        trials, corrects = self.training_context()
        learner.add_demonstrations(X, y, trials, corrects=corrects)
        return learner.policy_

    # -- export ----------------------------------------------------------------------------------

    def to_library(self) -> TrialLibrary:
        """The session's trials in the library format of :mod:`choicelfd.data.library`.

        Every trial with at least one step becomes a :class:`~choicelfd.data.Trial` whose steps
        are the executed ones: the state the robot saw, where it truly was, the action taken (the
        teacher's demonstration, the correction, or the robot's own action that the teacher let
        stand) and the oracle's valid actions. A trial that did not end by passing or colliding
        (abandoned, interrupted, still running, or cut by the time limit) is marked
        ``truncated``. The library can be saved as JSON Lines and replayed like a recorded one.
        """
        by_trial: dict[int, list[StoredStep]] = {}
        for s in self.steps():
            by_trial.setdefault(s.trial, []).append(s)
        trials: list[Trial] = []
        for tr in self.trials():
            steps = by_trial.get(tr.trial, [])
            if not steps:
                continue
            trials.append(
                Trial(
                    steps=tuple(
                        Step(s.state, s.true_state, s.action, s.valid_actions) for s in steps
                    ),
                    side=committed_side(s.action for s in steps),
                    collided=tr.outcome == "collided",
                    passed=tr.outcome == "passed",
                    truncated=tr.outcome not in ("passed", "collided"),
                    index=len(trials),
                    seed=tr.seed,
                    final_state=tr.final_state,
                    final_true_state=tr.final_true_state,
                )
            )
        config = {
            "source": "choicelfd teach",
            "session": self.path.name,
            "env_id": ENV_ID,
            "env_kwargs": self.env_kwargs,
            "seed": self.seed,
            "options": self.options,
            "n_trials": len(trials),
        }
        return TrialLibrary(tuple(trials), config)

    def export(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_library` to ``path`` as ``choicelfd-trials`` JSON Lines."""
        return self.to_library().save(path)
