"""Versions 1 to 3 of the ``choicelfd-trials`` format: the obstacle domain's trial lines.

Before version 4 a library could only hold the obstacle domain, and its step columns said so:
``state`` and ``true_state`` lists of ``[x, y]`` pairs in mm, ``action`` a string of one letter a
step (``F``, ``L``, ``R``), ``valid`` a list of strings, each the step's valid actions as letters
in the order F, L, R (``"FL"``), and ``side`` ``"L"``, ``"R"`` or null. Such files still load,
with every rule their version checked, as libraries of the actions F, L, R.
"""

from __future__ import annotations

import math
from itertools import chain
from typing import Any

import numpy as np
from numpy.typing import NDArray

from choicelfd.data._jsonl import DECLARED, TRIAL_KEYS, Batch, Reader, short

__all__ = ["NAMES", "LegacySteps"]

#: The actions of a version 1 to 3 library, by name, in the order of their codes.
NAMES = ("F", "L", "R")
_STEP_KEYS = ("action", "state", "true_state", "valid")
_ACTION_OF = np.full(256, -1, dtype=np.int8)
_ACTION_OF[np.frombuffer(b"FLR", dtype=np.uint8)] = np.arange(3, dtype=np.int8)
_CODE_OF = {
    "".join(letter for a, letter in enumerate("FLR") if code >> a & 1): code for code in range(1, 8)
}
_SIDE_OF = {None: -1, "L": 1, "R": 2}


class LegacySteps:
    """The trial lines of version ``version`` (1, 2 or 3): see the module docstring."""

    names = NAMES
    widths = (2, 2)
    tolerated = False

    def __init__(self, version: int) -> None:
        self.version = version

    def trial(self, r: Reader, obj: dict[str, Any], lineno: int) -> dict[str, Any]:
        """Check a trial's fields; its step columns are checked in batches (:meth:`convert`)."""
        r.keys(obj, TRIAL_KEYS + ((DECLARED,) if self.version >= 3 else ()), lineno, "")
        steps = obj["steps"]
        if type(steps) is not dict:
            raise r.fail(lineno, f"field 'steps' is {short(steps)}, expected an object")
        r.keys(steps, _STEP_KEYS, lineno, " in steps")
        states, trues, action, valid = (
            steps[k] for k in ("state", "true_state", "action", "valid")
        )
        for name, value in (("state", states), ("true_state", trues), ("valid", valid)):
            if type(value) is not list:
                raise r.fail(lineno, f"steps field {name!r} is {short(value)}, expected a list")
        if type(action) is not str:
            raise r.fail(lineno, f"steps field 'action' is {short(action)}, expected letters")
        if not len(states) == len(trues) == len(action) == len(valid):
            raise r.fail(
                lineno,
                f"the step columns have different lengths (state {len(states)}, true_state "
                f"{len(trues)}, action {len(action)}, valid {len(valid)})",
            )
        meta = r.meta(obj, lineno, _SIDE_OF)
        declared = None
        if self.version >= 3:
            declared = r.declared(obj.get(DECLARED), len(action), lineno)
        return {
            **meta,
            "lineno": lineno,
            "n": len(action),
            "declared": declared,
            "state": states,
            "true_state": trues,
            "action": action,
            "valid": valid,
            "final_state": _pair(r, obj["final_state"], "final_state", lineno),
            "final_true_state": _pair(r, obj["final_true_state"], "final_true_state", lineno),
        }

    def convert(self, batch: list[dict[str, Any]]) -> Batch | None:
        """The step columns of a batch of trials as arrays, or ``None`` if any value is wrong."""
        states = list(chain.from_iterable(t["state"] for t in batch))
        trues = list(chain.from_iterable(t["true_state"] for t in batch))
        action = "".join(t["action"] for t in batch)
        valid = list(chain.from_iterable(t["valid"] for t in batch))
        k = len(action)
        try:
            kinds = set(map(type, chain.from_iterable(states)))
            kinds.update(map(type, chain.from_iterable(trues)))
            if not kinds <= {int, float}:
                return None
            s = np.array(states, dtype=float).reshape(-1, 2) if k else np.zeros((0, 2))
            t = np.array(trues, dtype=float).reshape(-1, 2) if k else np.zeros((0, 2))
        except (TypeError, ValueError):
            return None
        if (
            s.shape != (k, 2)
            or t.shape != (k, 2)
            or not (np.isfinite(s).all() and np.isfinite(t).all())
        ):
            return None
        codes = np.frombuffer(action.encode("utf-8", errors="replace"), dtype=np.uint8)
        if len(codes) != k:
            return None
        actions = _ACTION_OF[codes]
        masks = np.array([_CODE_OF.get(v, 0) if type(v) is str else 0 for v in valid], np.uint8)
        if (actions < 0).any() or (masks == 0).any():
            return None
        return s, t, actions, masks, None

    def check(self, r: Reader, trial: dict[str, Any]) -> None:
        """Check one trial's step columns step by step; raise naming the first bad step."""
        lineno, action, valid = trial["lineno"], trial["action"], trial["valid"]
        _points(r, trial["state"], "state", lineno)
        _points(r, trial["true_state"], "true_state", lineno)
        for j, c in enumerate(action):
            if c not in "FLR":
                raise r.fail(lineno, f"unknown action {short(c)} at step {j}, expected F, L or R")
        for j, v in enumerate(valid):
            if type(v) is not str or v not in _CODE_OF:
                raise r.fail(
                    lineno,
                    f"valid actions of step {j} are {short(v)}, expected some of the letters "
                    "F, L, R in that order (e.g. 'FL')",
                )


def _pair(
    r: Reader, value: Any, name: str, lineno: int, *, nullable: bool = True
) -> tuple[float, float]:
    if value is None and nullable:
        return (math.nan, math.nan)
    if (
        type(value) is not list
        or len(value) != 2
        or not all(type(v) in (int, float) and math.isfinite(v) for v in value)
    ):
        raise r.fail(
            lineno, f"field {name!r} is {short(value)}, expected [x, y], two finite numbers"
        )
    return (float(value[0]), float(value[1]))


def _points(r: Reader, value: Any, name: str, lineno: int) -> NDArray[np.float64]:
    if type(value) is not list:
        raise r.fail(lineno, f"steps field {name!r} is {short(value)}, expected a list of [x, y]")
    if not value:
        return np.zeros((0, 2))
    try:
        ok = set(map(type, chain.from_iterable(value))) <= {int, float}
        arr = np.array(value, dtype=float) if ok else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (len(value), 2) or not np.isfinite(arr).all():
        for j, p in enumerate(value):
            try:
                _pair(r, p, name, lineno, nullable=False)
            except ValueError:
                raise r.fail(
                    lineno,
                    f"{name} of step {j} is {short(p)}, expected [x, y], two finite numbers",
                ) from None
        raise r.fail(lineno, f"steps field {name!r} is not a list of [x, y] pairs")
    return arr
