"""The session file itself: its lock, WAL with ``synchronous=FULL``, the checks on opening,
transactions, the ``meta`` table and the trials' bookkeeping.

:class:`SessionFile` is the lower half of :class:`~choicelfd.web.session.SessionStore`: it knows
the file and its layout (:mod:`choicelfd.web._layouts`), not what a step means.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from numpy.typing import ArrayLike

from choicelfd.web._files import (
    SIDE_FILES,
    FileLock,
    SessionError,
    is_sqlite,
    no_new_side_files,
    read_only,
)
from choicelfd.web._layouts import LAYOUTS, OUTCOMES, SCHEMA, SOURCES, Layout, vector

__all__ = ["SESSION_FORMAT", "SESSION_VERSION", "SessionFile"]

logger = logging.getLogger(__name__)

#: The ``format`` value in a session file's ``meta`` table.
SESSION_FORMAT = "choicelfd-session"
#: The version of the session format a new file is written in.
SESSION_VERSION = 3


def _choicelfd_version() -> str:
    try:
        return metadata.version("choicelfd")
    except metadata.PackageNotFoundError:  # pragma: no cover - a source tree not installed
        return "unknown"


class _Probe(Exception):
    """Rolls back the write probe of :meth:`SessionFile._check_writable`."""


class SessionFile:
    """A session file opened for writing (see :class:`~choicelfd.web.session.SessionStore`).

    A subclass checks an existing file's ``meta`` in :meth:`_check_meta` and gives a new file's
    in :meth:`_new_meta` (from parameters it sets before calling ``__init__``).
    """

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
        self.layout: Layout = LAYOUTS[SESSION_VERSION]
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
        """Write the schema and ``meta`` of a new file (version :data:`SESSION_VERSION`)."""
        meta = {
            "format": SESSION_FORMAT,
            "version": str(SESSION_VERSION),
            "seed": str(seed),
            "created": repr(time.time()),
            "choicelfd": _choicelfd_version(),
            **self._new_meta(),
        }
        with self.transaction():
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    self._db.execute(statement)
            self._db.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())
        logger.info("created session %s (seed %d)", self.path, seed)

    def _new_meta(self) -> dict[str, str]:
        """The ``meta`` entries of a new file besides format, version, seed and dates."""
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
        layout = next((lay for lay in LAYOUTS.values() if str(lay.version) == version), None)
        if layout is None:
            raise SessionError(
                f"{self.path}: session format version {version!r} is not supported; this "
                f"choicelfd reads versions {', '.join(map(str, LAYOUTS))}"
            )
        self.layout = layout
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

    def _meta(self, key: str, default: str | None = None) -> str:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            if default is not None:
                return default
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

    @property
    def version(self) -> int:
        """The format version the file is written in."""
        return self.layout.version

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
        """Steps by source, demonstrations and trials by outcome (:data:`OUTCOMES`)."""
        by_source = dict(
            self._db.execute("SELECT source, COUNT(*) FROM steps GROUP BY source").fetchall()
        )
        by_outcome = dict(
            self._db.execute(
                "SELECT COALESCE(outcome, 'running'), COUNT(*) FROM trials GROUP BY outcome"
            ).fetchall()
        )
        (n_demos,) = self._db.execute("SELECT COUNT(*) FROM demonstrations").fetchone()
        out = {s: int(by_source.get(s, 0)) for s in SOURCES}
        out["steps"] = sum(out[s] for s in SOURCES)
        out["demonstrations"] = int(n_demos)
        out["trials"] = sum(int(v) for v in by_outcome.values())
        for o in (*OUTCOMES, "running"):
            stored = self.layout.outcome(o)
            out[o] = int(by_outcome.get(stored, 0))
        return out

    def end_trial(
        self,
        trial: int,
        outcome: str,
        final_state: ArrayLike | None = None,
        final_true_state: ArrayLike | None = None,
    ) -> None:
        """Store how ``trial`` ended (one of :data:`OUTCOMES`) and where: the state after its
        last step, and the true state where the domain knows it."""
        if outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}; got {outcome!r}")
        final = None if final_state is None else vector(final_state, "final_state")
        true = None if final_true_state is None else vector(final_true_state, "final_true_state")
        values = self.layout.finals(final, true)
        sets = ", ".join(f"{c} = ?" for c in ("outcome", *self.layout.final_columns))
        with self.transaction():
            self._db.execute(
                f"UPDATE trials SET {sets} WHERE trial = ?",
                (self.layout.outcome(outcome), *values, int(trial)),
            )

    def reopen_trial(self, trial: int) -> None:
        """Mark ``trial`` as running again (its last step was corrected after it ended)."""
        sets = ", ".join(f"{c} = NULL" for c in ("outcome", *self.layout.final_columns))
        with self.transaction():
            self._db.execute(f"UPDATE trials SET {sets} WHERE trial = ?", (int(trial),))

    def _trial_rows(self) -> list[tuple[int, int, float, str | None, Any, Any]]:
        """``trials`` rows: trial, seed, started, outcome, final state, final true state."""
        cols = ", ".join(("trial", "seed", "started", "outcome", *self.layout.final_columns))
        rows = self._db.execute(f"SELECT {cols} FROM trials ORDER BY trial").fetchall()
        out = []
        for r in rows:
            final, final_true = self.layout.read_finals(r[4:])
            outcome = self.layout.read_outcome(r[3])
            out.append((int(r[0]), int(r[1]), float(r[2]), outcome, final, final_true))
        return out
