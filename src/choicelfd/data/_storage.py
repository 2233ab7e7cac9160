"""Reading and writing the ``choicelfd-trials`` JSON Lines format (:mod:`choicelfd.data.library`).

The reader streams: one line at a time is parsed and checked, then copied into growing arrays,
so memory stays about the size of the library's arrays whatever the file's size.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from collections.abc import Iterable, Iterator
from itertools import chain, pairwise
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from choicelfd.data.library import FORMAT_NAME, FORMAT_VERSION, READ_VERSIONS

if TYPE_CHECKING:
    from choicelfd.data.library import TrialLibrary

__all__ = ["load", "read", "save", "write"]

_PREFIX = b'{"sha256":"'
_MID = b'","trial":'
_DIGEST = slice(len(_PREFIX), len(_PREFIX) + 64)
_PAYLOAD = len(_PREFIX) + 64 + len(_MID)
_ZERO = "0" * 64

_SIGNED_HEADER = frozenset(
    {
        "config",
        "format",
        "n_invalid_actions",
        "n_steps",
        "n_trials",
        "sha256",
        "trials_sha256",
        "version",
    }
)
_HEADER_KEYS = {
    1: frozenset({"config", "format", "n_trials", "version"}),
    2: _SIGNED_HEADER,
    3: _SIGNED_HEADER,
}
_TRIAL_KEYS = (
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
#: Version 3 declares, in each trial, the steps whose action is not among their valid actions.
_DECLARED = "invalid_steps"
_STEP_KEYS = ("action", "state", "true_state", "valid")
_MAX_DIGITS = 100
#: Fewest bytes a step takes in a file ("[0,0]," twice, one letter, '"F",'): bounds a header's
#: step count by the file's size before anything is allocated for it.
_MIN_STEP_BYTES = 16

_LETTERS = np.frombuffer(b"FLR", dtype=np.uint8)
_ACTION_OF = np.full(256, -1, dtype=np.int8)
_ACTION_OF[_LETTERS] = np.arange(3, dtype=np.int8)
_CODE_OF = {
    "".join(letter for a, letter in enumerate("FLR") if code >> a & 1): code for code in range(1, 8)
}
_LETTERS_OF = {code: letters for letters, code in _CODE_OF.items()}
_SIDE_OF = {None: -1, "L": 1, "R": 2}
_SIDE_NAME = {-1: None, 1: "L", 2: "R"}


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
        raise _NumberError(f"the number {_short(text, quote=False)} is out of the range of a float")
    return value


_DECODER = json.JSONDecoder(parse_constant=_constant, parse_int=_int)
_HEADER_DECODER = json.JSONDecoder(parse_constant=_constant, parse_int=_int, parse_float=_float)


def _short(value: Any, limit: int = 60, *, quote: bool = True) -> str:
    text = repr(value) if quote or not isinstance(value, str) else value
    return text if len(text) <= limit else f"{text[: limit - 20]}...({len(text)} characters)"


def _dump(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class _Reader:
    """Checks and collects one file's lines; every error names the source and the line."""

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
            raise self.fail(lineno, f"not valid JSON ({_short(str(exc), 120)})") from None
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
            raise self.fail(lineno, f"unknown field {_short(extra[0])}{what}")

    def integer(self, value: Any, name: str, lineno: int, *, nullable: bool = False) -> Any:
        if value is None and nullable:
            return None
        if type(value) is not int:
            raise self.fail(lineno, f"field {name!r} is {_short(value)}, expected an int")
        return value

    def count(self, value: Any, name: str, lineno: int, maximum: int = 2**63 - 1) -> int:
        value = self.integer(value, name, lineno)
        if not 0 <= value <= maximum:
            raise self.fail(lineno, f"field {name!r} is {value}, expected an int in 0..{maximum}")
        return int(value)

    def flag(self, value: Any, name: str, lineno: int) -> bool:
        if type(value) is not bool:
            raise self.fail(lineno, f"field {name!r} is {_short(value)}, expected true or false")
        return value

    def number(self, value: Any, name: str, lineno: int) -> float:
        if value is None:
            return math.nan
        if type(value) not in (int, float) or not math.isfinite(value):
            raise self.fail(lineno, f"field {name!r} is {_short(value)}, expected a finite number")
        return float(value)

    def pair(
        self, value: Any, name: str, lineno: int, *, nullable: bool = True
    ) -> tuple[float, float]:
        if value is None and nullable:
            return (math.nan, math.nan)
        if (
            type(value) is not list
            or len(value) != 2
            or not all(type(v) in (int, float) and math.isfinite(v) for v in value)
        ):
            raise self.fail(
                lineno, f"field {name!r} is {_short(value)}, expected [x, y], two finite numbers"
            )
        return (float(value[0]), float(value[1]))

    def points(self, value: Any, name: str, lineno: int) -> NDArray[np.float64]:
        if type(value) is not list:
            raise self.fail(
                lineno, f"steps field {name!r} is {_short(value)}, expected a list of [x, y]"
            )
        if not value:
            return np.zeros((0, 2))
        try:
            kinds = set(map(type, chain.from_iterable(value)))
            ok = kinds <= {int, float}
            arr = np.array(value, dtype=float) if ok else None
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (len(value), 2) or not np.isfinite(arr).all():
            for j, p in enumerate(value):
                try:
                    self.pair(p, name, lineno, nullable=False)
                except ValueError:
                    raise self.fail(
                        lineno,
                        f"{name} of step {j} is {_short(p)}, expected [x, y], two finite numbers",
                    ) from None
            raise self.fail(lineno, f"steps field {name!r} is not a list of [x, y] pairs")
        return arr

    def trial(self, obj: dict[str, Any], lineno: int, version: int) -> dict[str, Any]:
        """Check a trial's fields; its step columns are checked in batches by :class:`_Columns`."""
        self.keys(obj, _TRIAL_KEYS + ((_DECLARED,) if version >= 3 else ()), lineno, "")
        steps = obj["steps"]
        if type(steps) is not dict:
            raise self.fail(lineno, f"field 'steps' is {_short(steps)}, expected an object")
        self.keys(steps, _STEP_KEYS, lineno, " in steps")
        states, trues, action, valid = (
            steps[k] for k in ("state", "true_state", "action", "valid")
        )
        for name, value in (("state", states), ("true_state", trues), ("valid", valid)):
            if type(value) is not list:
                raise self.fail(lineno, f"steps field {name!r} is {_short(value)}, expected a list")
        if type(action) is not str:
            raise self.fail(lineno, f"steps field 'action' is {_short(action)}, expected letters")
        if not len(states) == len(trues) == len(action) == len(valid):
            raise self.fail(
                lineno,
                f"the step columns have different lengths (state {len(states)}, true_state "
                f"{len(trues)}, action {len(action)}, valid {len(valid)})",
            )
        passed = self.flag(obj["passed"], "passed", lineno)
        collided = self.flag(obj["collided"], "collided", lineno)
        if passed and collided:
            raise self.fail(lineno, "passed and collided are both true: a trial ends one way")
        side = obj["side"]
        if type(side) not in (str, type(None)) or side not in _SIDE_OF:
            raise self.fail(lineno, f"field 'side' is {_short(side)}, expected 'L', 'R' or null")
        declared = obj.get(_DECLARED)
        if version >= 3 and not (
            type(declared) is list
            and all(type(j) is int for j in declared)
            and all(0 <= j < len(action) for j in declared)
            and all(a < b for a, b in pairwise(declared))
        ):
            raise self.fail(
                lineno,
                f"field {_DECLARED!r} is {_short(declared)}, expected the increasing indices of "
                f"the steps whose action is not among their valid actions (below {len(action)})",
            )
        return {
            "lineno": lineno,
            "declared": declared,
            "state": states,
            "true_state": trues,
            "action": action,
            "valid": valid,
            "index": self.count(obj["index"], "index", lineno),
            "seed": self.integer(obj["seed"], "seed", lineno, nullable=True),
            "side": _SIDE_OF[side],
            "passed": passed,
            "collided": collided,
            "truncated": self.flag(obj["truncated"], "truncated", lineno),
            "avoid_distance": self.number(obj["avoid_distance"], "avoid_distance", lineno),
            "final_state": self.pair(obj["final_state"], "final_state", lineno),
            "final_true_state": self.pair(obj["final_true_state"], "final_true_state", lineno),
        }

    def steps(self, trial: dict[str, Any]) -> None:
        """Check one trial's step columns step by step; raise naming the first bad step."""
        lineno, action, valid = trial["lineno"], trial["action"], trial["valid"]
        self.points(trial["state"], "state", lineno)
        self.points(trial["true_state"], "true_state", lineno)
        for j, c in enumerate(action):
            if c not in "FLR":
                raise self.fail(
                    lineno, f"unknown action {_short(c)} at step {j}, expected F, L or R"
                )
        for j, v in enumerate(valid):
            if type(v) is not str or v not in _CODE_OF:
                raise self.fail(
                    lineno,
                    f"valid actions of step {j} are {_short(v)}, expected some of the letters "
                    "F, L, R in that order (e.g. 'FL')",
                )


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


def _convert(
    states: list[Any], trues: list[Any], action: str, valid: list[Any]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int8], NDArray[np.uint8]] | None:
    """The step columns of a batch of trials as arrays, or ``None`` if any value is wrong."""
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
    return s, t, actions, masks


class _Columns:
    """Growing step arrays and trial lists; the step columns are converted in batches.

    Converting a batch of trials at once keeps numpy's per-call cost off every line; a batch
    that holds a wrong value is checked again trial by trial for a precise message.
    """

    BATCH = 1 << 14  # steps

    def __init__(
        self, reader: _Reader, capacity: int, n_invalid: int | None, *, per_step: bool = False
    ) -> None:
        self.r = reader
        self.claim = n_invalid
        self.per_step = per_step
        self.invalid = 0
        #: (line, step, action, valid letters) of the first step whose action is not valid.
        self.first_invalid: tuple[int, int, str, str] | None = None
        self.m = 0
        self.steps: dict[str, NDArray[Any]] = {}
        self._alloc(max(capacity, 16))
        self.trials: dict[str, list[Any]] = {k: [] for k in _META}
        self.lengths: list[int] = []
        self.pending: list[dict[str, Any]] = []
        self.pending_steps = 0

    def _alloc(self, capacity: int) -> None:
        new: dict[str, NDArray[Any]] = {
            "states": np.empty((capacity, 2)),
            "true_states": np.empty((capacity, 2)),
            "actions": np.empty(capacity, dtype=np.int8),
            "valid": np.empty(capacity, dtype=np.uint8),
        }
        for key, arr in self.steps.items():
            new[key][: self.m] = arr[: self.m]
        self.steps = new

    def add(self, trial: dict[str, Any]) -> None:
        self.pending.append(trial)
        self.pending_steps += len(trial["action"])
        self.lengths.append(len(trial["action"]))
        for key, values in self.trials.items():
            values.append(trial[key])
        if self.pending_steps >= self.BATCH:
            self.flush()

    def flush(self) -> None:
        batch = self.pending
        if not batch:
            return
        out = _convert(
            list(chain.from_iterable(t["state"] for t in batch)),
            list(chain.from_iterable(t["true_state"] for t in batch)),
            "".join(t["action"] for t in batch),
            list(chain.from_iterable(t["valid"] for t in batch)),
        )
        if out is None:
            for trial in batch:
                self.r.steps(trial)
            raise AssertionError("a wrong step value was not found")  # pragma: no cover
        states, trues, actions, masks = out
        bad = (masks >> actions.astype(np.uint8)) & 1 == 0
        ends = np.cumsum([len(t["action"]) for t in batch])

        def where(first: int) -> tuple[int, int, str, str]:
            i = int(np.searchsorted(ends, first, side="right"))
            j = first - (int(ends[i - 1]) if i else 0)
            act, valid = "FLR"[int(actions[first])], _LETTERS_OF[int(masks[first])]
            return int(batch[i]["lineno"]), j, act, valid

        if self.per_step:
            declared = np.zeros(len(actions), dtype=bool)
            for t, start in zip(batch, chain([0], ends[:-1].tolist()), strict=True):
                declared[np.asarray(t["declared"], dtype=np.intp) + int(start)] = True
            wrong = np.flatnonzero(declared != bad)
            if wrong.size:
                lineno, j, act, valid = where(int(wrong[0]))
                if bad[wrong[0]]:
                    raise self.r.fail(
                        lineno,
                        f"step {j}'s action {act!r} is not among its valid actions {valid!r}, "
                        f"and the trial does not declare it ({_DECLARED})",
                    )
                raise self.r.fail(
                    lineno,
                    f"step {j} is declared in {_DECLARED}, but its action {act!r} is among its "
                    f"valid actions {valid!r}",
                )
        if self.claim is not None and self.invalid + np.count_nonzero(bad) > self.claim:
            first = int(np.flatnonzero(self.invalid + np.cumsum(bad) > self.claim)[0])
            lineno, j, act, valid = where(first)
            raise self.r.fail(
                lineno,
                f"step {j}'s action {act!r} is not among its valid actions {valid!r}, but the "
                f"header counts only {self.claim} such steps (n_invalid_actions)",
            )
        if self.first_invalid is None and bad.any():
            self.first_invalid = where(int(np.flatnonzero(bad)[0]))
        self.invalid += int(np.count_nonzero(bad))
        k = len(actions)
        if self.m + k > len(self.steps["actions"]):
            self._alloc(max(2 * len(self.steps["actions"]), self.m + k))
        for key, arr in zip(
            ("states", "true_states", "actions", "valid"),
            (states, trues, actions, masks),
            strict=True,
        ):
            self.steps[key][self.m : self.m + k] = arr
        self.m += k
        self.pending, self.pending_steps = [], 0

    def finish(self) -> dict[str, Any]:
        self.flush()
        m = self.m
        out: dict[str, Any] = {
            k: (a if len(a) == m else a[:m].copy()) for k, a in self.steps.items()
        }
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
        for key in ("final_state", "final_true_state"):
            out[key] = np.array(t[key], dtype=float).reshape(n, 2)
        return out


def read(
    f: BinaryIO, source: str, size: int, *, stacklevel: int = 2
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Parse a library file opened in binary mode; return its columns and config.

    A version 1 file that holds steps whose action is not valid loads with a ``UserWarning``
    (its format cannot declare them); ``stacklevel`` points the warning at the caller.
    """
    r = _Reader(source)
    lines: Iterator[bytes] = iter(f)

    def line(lineno: int) -> bytes | None:
        raw = next(lines, None)
        if raw is not None and not raw.endswith(b"\n"):
            raise r.fail(lineno, "does not end with a newline: the file is truncated")
        return None if raw is None else raw[:-1]

    first = line(1)
    if first is None:
        raise ValueError(f"{source}: the file is empty, expected a {FORMAT_NAME} header line")
    header = r.json(first, 1, header=True)
    if header.get("format") != FORMAT_NAME:
        raise r.fail(1, f"format is {_short(header.get('format'))}, expected {FORMAT_NAME!r}")
    version = header.get("version")
    if type(version) is not int or version not in READ_VERSIONS:
        raise r.fail(
            1,
            f"format version {_short(version)} is not supported; this choicelfd reads versions "
            f"{', '.join(map(str, READ_VERSIONS))}",
        )
    r.keys(header, sorted(_HEADER_KEYS[version]), 1, " in the header")
    if version >= 2:
        claimed = header["sha256"]
        if claimed != _sha(_dump({k: v for k, v in header.items() if k != "sha256"}).encode()):
            raise r.fail(1, "the header's sha256 does not match it: the header was changed")
    n = r.count(header["n_trials"], "n_trials", 1)
    config = header["config"]
    if type(config) is not dict:
        raise r.fail(1, f"field 'config' is {_short(config)}, expected an object")
    max_steps = size // _MIN_STEP_BYTES
    n_steps = 0
    n_invalid: int | None = None
    trials_sha = ""
    if version >= 2:
        n_steps = r.count(header["n_steps"], "n_steps", 1, max_steps)
        n_invalid = r.count(header["n_invalid_actions"], "n_invalid_actions", 1, n_steps)
        trials_sha = header["trials_sha256"]
        if type(trials_sha) is not str or len(trials_sha) != 64:
            raise r.fail(1, f"field 'trials_sha256' is {_short(trials_sha)}, expected 64 hex")
    capacity = n_steps if version >= 2 else min(max_steps, 1 << 16)
    cols = _Columns(r, capacity, n_invalid, per_step=version >= 3)
    digests = hashlib.sha256()
    first_line: dict[int, int] = {}
    for i in range(n):
        lineno = i + 2
        try:
            trial = _trial_line(r, line(lineno), lineno, version, digests)
            if trial is None:
                raise ValueError(
                    f"{source}: the header announces {n} trials but the file has {i}: the file "
                    "is truncated or has extra lines"
                )
            index = trial["index"]
            if index in first_line:
                raise r.fail(
                    lineno, f"trial index {index} is repeated (first on line {first_line[index]})"
                )
        except ValueError as exc:
            error = exc
        else:
            first_line[index] = lineno
            cols.add(trial)
            continue
        cols.flush()  # an earlier line's wrong step comes first
        raise error
    extra = sum(1 for _ in lines)
    result = cols.finish()
    if extra:
        raise ValueError(
            f"{source}: the header announces {n} trials but the file has {n + extra}: the file "
            "is truncated or has extra lines"
        )
    if version >= 2:
        if cols.m != n_steps:
            raise r.fail(1, f"the header announces {n_steps} steps but the trials hold {cols.m}")
        if cols.invalid != n_invalid:
            raise r.fail(
                1,
                f"the header counts {n_invalid} steps whose action is not valid, the trials hold "
                f"{cols.invalid}",
            )
        if digests.hexdigest() != trials_sha:
            raise r.fail(
                1, "trials_sha256 does not match the trial lines: lines were moved or replaced"
            )
    elif cols.first_invalid is not None:
        lineno, j, act, valid = cols.first_invalid
        warnings.warn(
            f"{source}: {cols.invalid} steps execute an action that is not among their valid "
            f"actions (the first on line {lineno}: step {j}'s action {act!r}, valid {valid!r}), "
            f"and a version {version} file does not declare them: a teacher's mistakes "
            "in a teaching session, or a damaged file. Check them (Step.action_is_valid); "
            "saving the library declares them",
            UserWarning,
            stacklevel=stacklevel,
        )
    return result, config


def _trial_line(
    r: _Reader, body: bytes | None, lineno: int, version: int, digests: Any
) -> dict[str, Any] | None:
    if body is None:
        return None
    if version < 2:
        return r.trial(r.json(body, lineno), lineno, version)
    if not (
        body.startswith(_PREFIX)
        and body[_DIGEST.stop : _PAYLOAD] == _MID
        and body.endswith(b"}")
        and len(body) > _PAYLOAD + 1
    ):
        raise r.fail(lineno, 'not a trial line, expected {"sha256":"<64 hex>","trial":{...}}')
    digest, payload = body[_DIGEST], body[_PAYLOAD:-1]
    if _sha(payload).encode() != digest:
        raise r.fail(lineno, "the trial's sha256 does not match it: the trial was changed")
    digests.update(digest)
    return r.trial(r.json(payload, lineno), lineno, version)


def load(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read the library file at ``path``; see :meth:`TrialLibrary.load`."""
    if path.is_dir():
        raise ValueError(f"{path}: is a directory, expected a {FORMAT_NAME} file")
    with path.open("rb") as f:
        return read(f, str(path), os.fstat(f.fileno()).st_size, stacklevel=4)


def _trial_json(cols: dict[str, Any], i: int) -> dict[str, Any]:
    a, b = int(cols["offsets"][i]), int(cols["offsets"][i + 1])
    actions = cols["actions"][a:b]
    invalid = (cols["valid"][a:b] >> actions.astype(np.uint8)) & 1 == 0
    avoid = float(cols["avoid_distance"][i])
    final, final_true = cols["final_state"][i].tolist(), cols["final_true_state"][i].tolist()
    return {
        "index": int(cols["index"][i]),
        "seed": cols["seed"][i],
        "side": _SIDE_NAME[int(cols["side"][i])],
        "passed": bool(cols["passed"][i]),
        "collided": bool(cols["collided"][i]),
        "truncated": bool(cols["truncated"][i]),
        "avoid_distance": None if math.isnan(avoid) else avoid,
        "final_state": None if math.isnan(final[0]) else final,
        "final_true_state": None if math.isnan(final_true[0]) else final_true,
        _DECLARED: np.flatnonzero(invalid).tolist(),
        "steps": {
            "state": cols["states"][a:b].tolist(),
            "true_state": cols["true_states"][a:b].tolist(),
            "action": _LETTERS[actions].tobytes().decode("ascii"),
            "valid": [_LETTERS_OF[v] for v in cols["valid"][a:b].tolist()],
        },
    }


def _header_line(header: dict[str, Any]) -> bytes:
    body = {k: v for k, v in header.items() if k != "sha256"}
    return _dump({**body, "sha256": _sha(_dump(body).encode())}).encode("ascii") + b"\n"


def write(library: TrialLibrary, f: BinaryIO) -> None:
    """Write ``library`` to the seekable binary file ``f`` in format version 3."""
    cols = library._cols
    header = {
        "config": library.config,
        "format": FORMAT_NAME,
        "n_invalid_actions": library.n_invalid_actions,
        "n_steps": library.n_steps,
        "n_trials": len(library),
        "trials_sha256": _ZERO,
        "version": FORMAT_VERSION,
    }
    start = f.tell()
    placeholder = _dump({**header, "sha256": _ZERO}).encode("ascii") + b"\n"
    f.write(placeholder)
    digests = hashlib.sha256()
    for i in range(len(library)):
        payload = _dump(_trial_json(cols, i)).encode("ascii")
        digest = _sha(payload).encode("ascii")
        digests.update(digest)
        f.write(b"".join((_PREFIX, digest, _MID, payload, b"}\n")))
    header["trials_sha256"] = digests.hexdigest()
    line = _header_line(header)
    if len(line) != len(placeholder):  # pragma: no cover - the digests are fixed-width
        raise AssertionError("the header changed length")
    end = f.tell()
    f.seek(start)
    f.write(line)
    f.seek(end)


def save(library: TrialLibrary, path: Path) -> None:
    """Write ``library`` to ``path`` through a temporary file in the same directory."""
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory; give a file name to save the library")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        with os.fdopen(fd, "wb") as f:
            write(library, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
