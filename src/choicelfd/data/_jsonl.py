"""The envelope of the ``choicelfd-trials`` format, which every version shares.

A header line, then one line per trial (checksummed from version 2 on), read one at a time and
checked, the step columns converted in batches into growing arrays (:class:`Columns`). How a
version's trial lines hold their steps is a :class:`Steps` of its own:
:class:`~choicelfd.data._storage.AnySteps` for version 4, the obstacle domain's
:class:`~choicelfd.data._legacy.LegacySteps` for versions 1 to 3.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable
from itertools import pairwise
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "COLUMNS",
    "DECLARED",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MAX_ACTIONS",
    "READ_VERSIONS",
    "TRIAL_KEYS",
    "Batch",
    "Columns",
    "Reader",
    "Steps",
    "mask_dtype",
    "short",
]

#: The ``format`` field of a library file's header.
FORMAT_NAME = "choicelfd-trials"
#: The version of the file format :func:`write` writes.
FORMAT_VERSION = 4
#: The versions :func:`read` reads.
READ_VERSIONS = (1, 2, 3, 4)
#: The most actions a library holds (a step's valid actions are a 64-bit mask).
MAX_ACTIONS = 64

PREFIX = b'{"sha256":"'
MID = b'","trial":'
DIGEST = slice(len(PREFIX), len(PREFIX) + 64)
PAYLOAD = len(PREFIX) + 64 + len(MID)
ZERO = "0" * 64

_SIGNED = ("config", "format", "n_invalid_actions", "n_steps", "n_trials", "sha256")
HEADER_KEYS = {
    1: frozenset({"config", "format", "n_trials", "version"}),
    2: frozenset({*_SIGNED, "trials_sha256", "version"}),
    3: frozenset({*_SIGNED, "trials_sha256", "version"}),
    4: frozenset(
        {*_SIGNED, "trials_sha256", "version", "actions", "n_features", "n_true_features"}
        | {"tolerated"}
    ),
}
#: Each trial declares the steps whose action is not among their valid actions (version 3 on).
DECLARED = "invalid_steps"
TRIAL_KEYS = (
    "avoid_distance",
    "collided",
    "final_state",
    "final_true_state",
    "index",
    "passed",
    "seed",
    "side",
    "steps",
    "truncated",
)
_MAX_DIGITS = 100
#: Fewest bytes a step takes in a file: bounds a header's step count by the file's size before
#: anything is allocated for it.
MIN_STEP_BYTES = 12
_META = (
    "index",
    "seed",
    "side",
    "passed",
    "collided",
    "truncated",
    "avoid_distance",
    "final_state",
    "final_true_state",
)
#: The step columns of a library, in the order a batch converter returns them.
COLUMNS = ("states", "true_states", "actions", "valid", "tolerated")


def mask_dtype(n_actions: int) -> type[np.unsignedinteger[Any]]:
    """The smallest unsigned integer type holding a bitmask of ``n_actions`` actions."""
    for dtype in (np.uint8, np.uint16, np.uint32, np.uint64):
        if n_actions <= 8 * np.dtype(dtype).itemsize:
            return dtype
    raise ValueError(f"a library holds at most {MAX_ACTIONS} actions; got {n_actions}")


class _NumberError(ValueError):
    pass


def _constant(name: str) -> Any:
    raise _NumberError(f"{name} is not a number JSON allows (the format writes finite numbers)")


def _int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > _MAX_DIGITS:
        raise _NumberError(f"a {digits}-digit integer is too long (at most {_MAX_DIGITS} digits)")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _NumberError(f"the number {short(text, quote=False)} is out of the range of a float")
    return value


_DECODER = json.JSONDecoder(parse_constant=_constant, parse_int=_int)
_HEADER_DECODER = json.JSONDecoder(parse_constant=_constant, parse_int=_int, parse_float=_float)


def short(value: Any, limit: int = 60, *, quote: bool = True) -> str:
    """``repr(value)`` (or the text itself), cut to ``limit`` characters."""
    text = repr(value) if quote or not isinstance(value, str) else value
    return text if len(text) <= limit else f"{text[: limit - 20]}...({len(text)} characters)"


def dump(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class Reader:
    """Checks one file's values; every error names the source and the line."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, lineno: int, message: str) -> ValueError:
        return ValueError(f"{self.source}: line {lineno}: {message}")

    def json(self, data: bytes, lineno: int, *, header: bool = False) -> dict[str, Any]:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise self.fail(lineno, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        try:
            obj = (_HEADER_DECODER if header else _DECODER).decode(text)
        except _NumberError as exc:
            raise self.fail(lineno, str(exc)) from None
        except json.JSONDecodeError as exc:
            raise self.fail(lineno, f"not valid JSON ({exc.msg} at column {exc.colno})") from None
        except RecursionError:
            raise self.fail(lineno, "not valid here: JSON nested too deeply") from None
        except ValueError as exc:  # what else json.loads may raise on hostile input
            raise self.fail(lineno, f"not valid JSON ({short(str(exc), 120)})") from None
        if not isinstance(obj, dict):
            raise self.fail(lineno, f"expected a JSON object, got {type(obj).__name__}")
        return obj

    def keys(self, obj: dict[str, Any], expected: Iterable[str], lineno: int, what: str) -> None:
        expected = tuple(expected)
        for key in expected:
            if key not in obj:
                raise self.fail(lineno, f"missing field {key!r}{what}")
        extra = sorted(set(obj) - set(expected))
        if extra:
            raise self.fail(lineno, f"unknown field {short(extra[0])}{what}")

    def integer(self, value: Any, name: str, lineno: int, *, nullable: bool = False) -> Any:
        if value is None and nullable:
            return None
        if type(value) is not int:
            raise self.fail(lineno, f"field {name!r} is {short(value)}, expected an int")
        return value

    def count(self, value: Any, name: str, lineno: int, maximum: int = 2**63 - 1) -> int:
        value = self.integer(value, name, lineno)
        if not 0 <= value <= maximum:
            raise self.fail(lineno, f"field {name!r} is {value}, expected an int in 0..{maximum}")
        return int(value)

    def flag(self, value: Any, name: str, lineno: int) -> bool:
        if type(value) is not bool:
            raise self.fail(lineno, f"field {name!r} is {short(value)}, expected true or false")
        return value

    def number(self, value: Any, name: str, lineno: int) -> float:
        if value is None:
            return math.nan
        if type(value) not in (int, float) or not math.isfinite(value):
            raise self.fail(lineno, f"field {name!r} is {short(value)}, expected a finite number")
        return float(value)

    def vector(self, value: Any, name: str, lineno: int, width: int) -> tuple[float, ...]:
        """A list of ``width`` finite numbers, or null (NaNs)."""
        if value is None:
            return (math.nan,) * width
        if (
            type(value) is not list
            or len(value) != width
            or not all(type(v) in (int, float) and math.isfinite(v) for v in value)
        ):
            raise self.fail(
                lineno, f"field {name!r} is {short(value)}, expected {width} finite numbers"
            )
        return tuple(float(v) for v in value)

    def meta(self, obj: dict[str, Any], lineno: int, side: dict[Any, int]) -> dict[str, Any]:
        """A trial's fields other than its steps; ``side`` maps a side's value to its code."""
        passed = self.flag(obj["passed"], "passed", lineno)
        collided = self.flag(obj["collided"], "collided", lineno)
        if passed and collided:
            raise self.fail(lineno, "passed and collided are both true: a trial ends one way")
        value = obj["side"]
        if type(value) not in (str, type(None)) or value not in side:
            names = ", ".join(repr(k) for k in side if k is not None)
            raise self.fail(lineno, f"field 'side' is {short(value)}, expected {names} or null")
        return {
            "index": self.count(obj["index"], "index", lineno),
            "seed": self.integer(obj["seed"], "seed", lineno, nullable=True),
            "side": side[value],
            "passed": passed,
            "collided": collided,
            "truncated": self.flag(obj["truncated"], "truncated", lineno),
            "avoid_distance": self.number(obj["avoid_distance"], "avoid_distance", lineno),
        }

    def declared(self, value: Any, n_steps: int, lineno: int) -> list[int]:
        if not (
            type(value) is list
            and all(type(j) is int for j in value)
            and all(0 <= j < n_steps for j in value)
            and all(a < b for a, b in pairwise(value))
        ):
            raise self.fail(
                lineno,
                f"field {DECLARED!r} is {short(value)}, expected the increasing indices of "
                f"the steps whose action is not among their valid actions (below {n_steps})",
            )
        return value


Batch = tuple[
    NDArray[np.float64],
    NDArray[np.float64] | None,
    NDArray[np.int8],
    NDArray[np.unsignedinteger[Any]],
    NDArray[np.unsignedinteger[Any]] | None,
]


class Steps(Protocol):
    """How one version's trial lines are read: the fields, then the step columns in batches."""

    names: tuple[str, ...]
    widths: tuple[int, int]
    tolerated: bool

    def trial(self, r: Reader, obj: dict[str, Any], lineno: int) -> dict[str, Any]:
        """The trial's fields (checked) and its raw step columns (``n``: its length)."""
        ...

    def convert(self, batch: list[dict[str, Any]]) -> Batch | None:
        """A batch of trials' step columns as arrays, or ``None`` if any value is wrong."""
        ...

    def check(self, r: Reader, trial: dict[str, Any]) -> None:
        """Raise naming the first wrong step of ``trial``."""
        ...


class Columns:
    """Growing step arrays and trial lists; the step columns are converted in batches.

    Converting a batch of trials at once keeps numpy's per-call cost off every line; a batch
    that holds a wrong value is checked again trial by trial for a precise message.
    """

    BATCH = 1 << 14  # steps

    def __init__(self, r: Reader, steps: Steps, capacity: int, n_invalid: int | None) -> None:
        self.r, self.format = r, steps
        self.claim = n_invalid
        self.invalid = 0
        #: (line, step, action, valid actions) of the first step whose action is not valid.
        self.first_invalid: tuple[int, int, str, str] | None = None
        self.m = 0
        self.arrays: dict[str, NDArray[Any]] = {}
        self._alloc(max(capacity, 16))
        self.trials: dict[str, list[Any]] = {k: [] for k in _META}
        self.lengths: list[int] = []
        self.pending: list[dict[str, Any]] = []
        self.pending_steps = 0

    def _alloc(self, capacity: int) -> None:
        d, d_true = self.format.widths
        k = len(self.format.names)
        new: dict[str, NDArray[Any]] = {
            "states": np.empty((capacity, d)),
            "true_states": np.empty((capacity, d_true)),
            "actions": np.empty(capacity, dtype=np.int8),
            "valid": np.empty(capacity, dtype=mask_dtype(k)),
            "tolerated": np.empty(capacity if self.format.tolerated else 0, dtype=mask_dtype(k)),
        }
        for key, arr in self.arrays.items():
            if len(new[key]):
                new[key][: self.m] = arr[: self.m]
        self.arrays = new

    def add(self, trial: dict[str, Any]) -> None:
        self.pending.append(trial)
        self.pending_steps += trial["n"]
        self.lengths.append(trial["n"])
        for key, values in self.trials.items():
            values.append(trial[key])
        if self.pending_steps >= self.BATCH:
            self.flush()

    def _where(self, batch: list[dict[str, Any]], first: int, out: Batch) -> tuple[Any, ...]:
        ends = np.cumsum([t["n"] for t in batch])
        i = int(np.searchsorted(ends, first, side="right"))
        j = first - (int(ends[i - 1]) if i else 0)
        names = self.format.names
        mask = int(out[3][first])
        valid = "".join(n for b, n in enumerate(names) if mask >> b & 1)
        if max(map(len, names)) > 1:
            valid = "/".join(n for b, n in enumerate(names) if mask >> b & 1)
        return int(batch[i]["lineno"]), j, names[int(out[2][first])], valid

    def flush(self) -> None:
        batch = self.pending
        if not batch:
            return
        out = self.format.convert(batch)
        if out is None:
            for trial in batch:
                self.format.check(self.r, trial)
            raise AssertionError("a wrong step value was not found")  # pragma: no cover
        actions, masks = out[2], out[3]
        bad = (masks >> actions.astype(masks.dtype)) & 1 == 0
        self._check_declared(batch, bad, out)
        if self.claim is not None and self.invalid + np.count_nonzero(bad) > self.claim:
            first = int(np.flatnonzero(self.invalid + np.cumsum(bad) > self.claim)[0])
            lineno, j, act, valid = self._where(batch, first, out)
            raise self.r.fail(
                lineno,
                f"step {j}'s action {act!r} is not among its valid actions {valid!r}, but the "
                f"header counts only {self.claim} such steps (n_invalid_actions)",
            )
        if self.first_invalid is None and bad.any():
            self.first_invalid = self._where(batch, int(np.flatnonzero(bad)[0]), out)
        self.invalid += int(np.count_nonzero(bad))
        self._append(out)
        self.pending, self.pending_steps = [], 0

    def _check_declared(
        self, batch: list[dict[str, Any]], bad: NDArray[np.bool_], out: Batch
    ) -> None:
        if batch[0].get("declared") is None:
            return
        declared = np.zeros(len(bad), dtype=bool)
        start = 0
        for t in batch:
            declared[np.asarray(t["declared"], dtype=np.intp) + start] = True
            start += t["n"]
        wrong = np.flatnonzero(declared != bad)
        if not wrong.size:
            return
        lineno, j, act, valid = self._where(batch, int(wrong[0]), out)
        if bad[wrong[0]]:
            raise self.r.fail(
                lineno,
                f"step {j}'s action {act!r} is not among its valid actions {valid!r}, and the "
                f"trial does not declare it ({DECLARED})",
            )
        raise self.r.fail(
            lineno,
            f"step {j} is declared in {DECLARED}, but its action {act!r} is among its valid "
            f"actions {valid!r}",
        )

    def _append(self, out: Batch) -> None:
        k = len(out[2])
        if self.m + k > len(self.arrays["actions"]):
            self._alloc(max(2 * len(self.arrays["actions"]), self.m + k))
        for key, arr in zip(COLUMNS, out, strict=True):
            if arr is not None and len(self.arrays[key]):
                self.arrays[key][self.m : self.m + k] = arr
        self.m += k

    def finish(self) -> dict[str, Any]:
        self.flush()
        m = self.m
        out: dict[str, Any] = {
            k: (a if len(a) == m else a[:m].copy()) for k, a in self.arrays.items()
        }
        d, d_true = self.format.widths
        if not d_true:
            out["true_states"] = None
        if not self.format.tolerated:
            out["tolerated"] = None
        out["offsets"] = np.concatenate([[0], np.cumsum(self.lengths, dtype=np.int64)]).astype(
            np.int64
        )
        t = self.trials
        n = len(self.lengths)
        out["index"] = np.array(t["index"], dtype=np.int64)
        out["seed"] = t["seed"]
        out["side"] = np.array(t["side"], dtype=np.int8)
        for key in ("passed", "collided", "truncated"):
            out[key] = np.array(t[key], dtype=bool)
        out["avoid_distance"] = np.array(t["avoid_distance"], dtype=float)
        out["final_state"] = np.array(t["final_state"], dtype=float).reshape(n, d)
        final_true = np.array(t["final_true_state"], dtype=float).reshape(n, d_true)
        out["final_true_state"] = final_true if d_true else None
        return out
