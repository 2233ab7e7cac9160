"""The three layouts of a session file: how each version keeps states, actions and outcomes.

A :class:`~choicelfd.web.session.SessionStore` reads and writes every version through one of
these, so the store itself speaks one vocabulary: states as tuples of floats, actions by name,
valid actions as sets of names, the outcomes of :data:`OUTCOMES`. New files are version 3;
files of versions 1 and 2 are read, and written, in their own layout (never converted).

* Version 1 (the obstacle domain until now): ``x, y`` and ``true_x, true_y`` columns in mm, the
  actions as the letters F, L, R, the valid actions as letters in that order (``"FL"``), the
  outcomes ``passed`` and ``collided`` for what the others call ``succeeded`` and ``failed``; the
  domain (``obstacle``) and its actions are implied.
* Version 2 (any other task until now): every state a JSON array, no true state, the actions by
  name, the valid actions a JSON array of names (or null without an oracle).
* Version 3 (every domain now): version 2 with the true state and the final true state (JSON
  arrays, or null where the domain does not know them) and the actions a lenient teacher lets
  pass at each step (``tolerated``, a JSON array of names, or null).

Numbers are written with Python's shortest round-trip ``repr``, so a state reads back exactly.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["LAYOUTS", "OUTCOMES", "SOURCES", "Layout", "vector"]

#: How a trial may end, in every version's vocabulary.
OUTCOMES = ("succeeded", "failed", "truncated", "abandoned", "interrupted")
#: Where a step's action came from.
SOURCES = ("ce", "cd", "autonomous")
#: The obstacle domain's actions, by name, as version 1 implies them.
OBSTACLE_NAMES = ("F", "L", "R")


def vector(value: ArrayLike, name: str) -> tuple[float, ...]:
    """A finite, non-empty state as a tuple of floats."""
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 0 or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be a non-empty vector of finite numbers; got {value!r}")
    return tuple(float(v) for v in arr)


def _json_vector(value: tuple[float, ...] | None) -> str | None:
    return None if value is None else json.dumps(list(value))


def _read_json_vector(text: str | None) -> tuple[float, ...] | None:
    return None if text is None else tuple(float(v) for v in json.loads(text))


@dataclass(frozen=True)
class Layout:
    """One version's columns and how values are written into them."""

    version: int
    #: The columns of ``steps`` (and ``demonstrations``) that hold the state.
    state_columns: tuple[str, ...]
    #: The columns of ``steps`` that hold the true state (none: it is not kept).
    true_columns: tuple[str, ...]
    #: The columns of ``trials`` that hold the final state, then the final true state.
    final_columns: tuple[str, ...]
    #: Whether ``steps`` has a ``tolerated`` column.
    tolerated: bool
    #: Stored outcome names that differ from :data:`OUTCOMES` (stored -> common).
    renamed: tuple[tuple[str, str], ...] = ()

    # -- states --------------------------------------------------------------------------------

    def state(self, value: tuple[float, ...]) -> tuple[Any, ...]:
        """A state as the values of :attr:`state_columns`."""
        if len(self.state_columns) == 1:
            return (_json_vector(value),)
        if len(value) != len(self.state_columns):
            raise ValueError(f"a version {self.version} session holds (x, y) states; got {value}")
        return value

    def read_state(self, row: Sequence[Any]) -> tuple[float, ...]:
        if len(self.state_columns) == 1:
            out = _read_json_vector(row[0])
            assert out is not None
            return out
        return tuple(float(v) for v in row)

    def true_state(self, value: tuple[float, ...] | None) -> tuple[Any, ...]:
        if not self.true_columns:
            return ()
        if len(self.true_columns) == 1:
            return (_json_vector(value),)
        if value is None or len(value) != len(self.true_columns):
            raise ValueError(f"a version {self.version} session needs the true (x, y) state")
        return value

    def read_true_state(self, row: Sequence[Any]) -> tuple[float, ...] | None:
        if not self.true_columns:
            return None
        if len(self.true_columns) == 1:
            return _read_json_vector(row[0])
        return tuple(float(v) for v in row)

    def finals(
        self, final: tuple[float, ...] | None, final_true: tuple[float, ...] | None
    ) -> tuple[Any, ...]:
        """Where a trial ended, as the values of :attr:`final_columns`."""
        if self.version == 1:
            pairs: list[float | None] = []
            for value in (final, final_true):
                if value is not None and len(value) != 2:
                    raise ValueError(f"a version 1 session holds (x, y) states; got {value}")
                pairs += [None, None] if value is None else list(value)
            return tuple(pairs)
        if self.version == 2:
            return (_json_vector(final),)
        return (_json_vector(final), _json_vector(final_true))

    def read_finals(
        self, row: Sequence[Any]
    ) -> tuple[tuple[float, ...] | None, tuple[float, ...] | None]:
        if self.version == 1:
            final = None if row[0] is None else (float(row[0]), float(row[1]))
            final_true = None if row[2] is None else (float(row[2]), float(row[3]))
            return final, final_true
        if self.version == 2:
            return _read_json_vector(row[0]), None
        return _read_json_vector(row[0]), _read_json_vector(row[1])

    # -- actions and outcomes ------------------------------------------------------------------

    def names(self, chosen: Iterable[str] | None, order: Sequence[str]) -> str | None:
        """A set of action names as stored (in the task's ``order``)."""
        if chosen is None:
            if self.version == 1:
                raise ValueError("a version 1 session needs the valid actions of every step")
            return None
        picked = set(chosen)
        ordered = [a for a in order if a in picked]
        return "".join(ordered) if self.version == 1 else json.dumps(ordered)

    def read_names(self, text: str | None) -> frozenset[str] | None:
        if text is None:
            return None
        return frozenset(text) if self.version == 1 else frozenset(json.loads(text))

    def outcome(self, common: str | None) -> str | None:
        """An outcome of :data:`OUTCOMES` as this version stores it."""
        for stored, name in self.renamed:
            if name == common:
                return stored
        return common

    def read_outcome(self, stored: str | None) -> str | None:
        return dict(self.renamed).get(stored, stored) if stored is not None else None


_V1 = Layout(
    1,
    ("x", "y"),
    ("true_x", "true_y"),
    ("final_x", "final_y", "final_true_x", "final_true_y"),
    tolerated=False,
    renamed=(("passed", "succeeded"), ("collided", "failed")),
)
_V2 = Layout(2, ("state",), (), ("final_state",), tolerated=False)
_V3 = Layout(3, ("state",), ("true_state",), ("final_state", "final_true_state"), tolerated=True)
#: The layouts by version.
LAYOUTS = {1: _V1, 2: _V2, 3: _V3}

#: The schema of a new session file (version 3).
SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE trials (
    trial            INTEGER PRIMARY KEY,
    seed             INTEGER NOT NULL,
    started          REAL    NOT NULL,
    outcome          TEXT CHECK (outcome IN ('succeeded', 'failed', 'truncated', 'abandoned',
                                             'interrupted')),
    final_state      TEXT,
    final_true_state TEXT
);
CREATE TABLE steps (
    id             INTEGER PRIMARY KEY,
    trial          INTEGER NOT NULL REFERENCES trials (trial),
    t              INTEGER NOT NULL,
    state          TEXT    NOT NULL,
    true_state     TEXT,
    action         TEXT    NOT NULL,
    source         TEXT    NOT NULL CHECK (source IN ('ce', 'cd', 'autonomous')),
    policy_action  TEXT,
    confidence     REAL    NOT NULL,
    threshold      REAL    NOT NULL,
    label          TEXT    NOT NULL,
    reason         TEXT    NOT NULL,
    valid          TEXT,
    tolerated      TEXT,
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
