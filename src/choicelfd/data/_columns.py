"""A library's columns: its trials' steps as arrays, built from :class:`~choicelfd.data.Trial`\\ s.

The columns are a dict of arrays, the form :mod:`choicelfd.data._storage` reads and writes:
``states`` ``(N, d)``, ``true_states`` ``(N, e)`` or ``None``, ``actions`` (each step's action as
its position among the library's actions), ``valid`` and ``tolerated`` (bitmasks; ``tolerated``
``None`` where not recorded), ``offsets`` (each trial's first step), and one entry per trial
field (``index``, ``seed``, ``side``, ``passed``, ``collided``, ``truncated``,
``avoid_distance``, ``final_state``, ``final_true_state``).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from choicelfd.data._jsonl import mask_dtype

__all__ = ["columns_of", "same", "take"]

_STEP_KEYS = ("states", "true_states", "actions", "valid", "tolerated")


def _width(rows: list[Any], what: str) -> int | None:
    """The common length of ``rows`` (``None`` when every row is ``None``)."""
    present = [r for r in rows if r is not None]
    if not present:
        return None
    if len(present) != len(rows):
        raise ValueError(f"every step needs {what}, or none does: some steps have none")
    widths = {len(r) for r in present}
    if len(widths) != 1:
        raise ValueError(f"every {what} must have the same length; got lengths {sorted(widths)}")
    return widths.pop()


def _codes(
    sets: Sequence[frozenset[Hashable]], position: dict[Hashable, int], what: str
) -> list[int]:
    out = []
    for chosen in sets:
        unknown = [a for a in chosen if a not in position]
        if unknown:
            raise ValueError(f"{what} {unknown[0]!r} is not among the library's actions")
        out.append(sum(1 << position[a] for a in chosen))
    return out


def columns_of(trials: Sequence[Any], values: tuple[Hashable, ...]) -> dict[str, Any]:
    """The columns of ``trials`` (a sequence of ``Trial``) over the actions ``values``."""
    position = {a: i for i, a in enumerate(values)}
    steps = [s for t in trials for s in t.steps]
    d = _width([s.state for s in steps], "state") or 2
    d_true = _width([s.true_state for s in steps], "true state")
    tolerated = [s.tolerated_actions is not None for s in steps]
    if any(tolerated) and not all(tolerated):
        raise ValueError("every step needs tolerated actions, or none does: some steps have none")
    has_tolerated = bool(tolerated) and all(tolerated)
    if not steps:
        d_true = 2  # an empty library: the obstacle domain's shape, as before
    for s in steps:
        if s.action not in position:
            raise ValueError(f"action {s.action!r} is not among the library's actions")
    dtype = mask_dtype(len(values))
    n = len(trials)
    cols: dict[str, Any] = {
        "offsets": np.concatenate([[0], np.cumsum([len(t) for t in trials], dtype=np.int64)]),
        "states": np.array([s.state for s in steps], dtype=float).reshape(-1, d),
        "true_states": None
        if d_true is None
        else np.array([s.true_state for s in steps], dtype=float).reshape(-1, d_true),
        "actions": np.array([position[s.action] for s in steps], dtype=np.int8),
        "valid": np.array(
            _codes([s.valid_actions for s in steps], position, "valid action"), dtype
        ),
        "tolerated": np.array(
            _codes([s.tolerated_actions for s in steps], position, "tolerated action"), dtype
        )
        if has_tolerated
        else None,
        **_trial_columns(trials, position, d, d_true),
    }
    cols["offsets"] = cols["offsets"].astype(np.int64)
    assert len(cols["index"]) == n
    return cols


def _finals(trials: Sequence[Any], name: str, width: int | None) -> NDArray[np.float64] | None:
    if width is None:
        if any(getattr(t, name) is not None for t in trials):
            raise ValueError(f"{name} is given, but the steps have no true state")
        return None
    rows = []
    for t in trials:
        value = getattr(t, name)
        if value is not None and len(value) != width:
            raise ValueError(
                f"trial {t.index}: {name} has {len(value)} numbers, the states {width}"
            )
        rows.append((np.nan,) * width if value is None else value)
    return np.array(rows, dtype=float).reshape(len(trials), width)


def _trial_columns(
    trials: Sequence[Any], position: dict[Hashable, int], d: int, d_true: int | None
) -> dict[str, Any]:
    for t in trials:
        if t.side is not None and t.side not in position:
            raise ValueError(f"trial {t.index}: side {t.side!r} is not among the library's actions")
    return {
        "index": np.array([t.index for t in trials], dtype=np.int64),
        "seed": [t.seed for t in trials],
        "side": np.array([-1 if t.side is None else position[t.side] for t in trials], np.int8),
        "passed": np.array([t.passed for t in trials], dtype=bool),
        "collided": np.array([t.collided for t in trials], dtype=bool),
        "truncated": np.array([t.truncated for t in trials], dtype=bool),
        "avoid_distance": np.array(
            [np.nan if t.avoid_distance is None else t.avoid_distance for t in trials], float
        ),
        "final_state": _finals(trials, "final_state", d),
        "final_true_state": _finals(trials, "final_true_state", d_true),
    }


def take(cols: dict[str, Any], rows: NDArray[np.intp]) -> dict[str, Any]:
    """The columns of the trials ``rows`` (positions), in that order."""
    starts, ends = cols["offsets"][rows], cols["offsets"][rows + 1]
    steps = (
        np.concatenate([np.arange(a, b) for a, b in zip(starts, ends, strict=True)])
        if len(rows)
        else np.zeros(0, dtype=np.intp)
    )
    out: dict[str, Any] = {
        "offsets": np.concatenate([[0], np.cumsum(ends - starts)]).astype(np.int64)
    }
    for key in _STEP_KEYS:
        out[key] = None if cols[key] is None else cols[key][steps]
    for key, value in cols.items():
        if key not in out:
            if value is None:
                out[key] = None
            else:
                out[key] = [value[r] for r in rows] if key == "seed" else value[rows]
    return out


def same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two libraries' columns hold the same steps and trials."""
    if a.keys() != b.keys():
        return False
    for key in a:
        x, y = a[key], b[key]
        if key == "seed":
            if x != y:
                return False
        elif x is None or y is None:
            if x is not y:
                return False
        elif x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype == float):
            return False
    return True
