"""Reading and writing the ``choicelfd-trials`` JSON Lines format (:mod:`choicelfd.data.library`).

This module knows the file and nothing above it: it reads a file into a library's columns (a dict
of arrays, :data:`~choicelfd.data._jsonl.COLUMNS` and the trials' fields) and the header's
metadata (``config``, the action names), and writes columns back in version 4. Versions 1 to 3,
the obstacle domain's own, are read through :mod:`choicelfd.data._legacy`.

The reader streams: one line at a time is parsed and checked, then copied into growing arrays,
so memory stays about the size of the library's arrays whatever the file's size.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from collections.abc import Iterator
from itertools import chain
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from choicelfd._files import write_in_place
from choicelfd.data._jsonl import (
    DECLARED,
    DIGEST,
    FORMAT_NAME,
    FORMAT_VERSION,
    HEADER_KEYS,
    MAX_ACTIONS,
    MID,
    MIN_STEP_BYTES,
    PAYLOAD,
    PREFIX,
    READ_VERSIONS,
    TRIAL_KEYS,
    ZERO,
    Batch,
    Columns,
    Reader,
    Steps,
    dump,
    mask_dtype,
    sha,
    short,
)
from choicelfd.data._legacy import LegacySteps

__all__ = ["AnySteps", "load", "read", "save", "write"]


def read(
    f: BinaryIO, source: str, size: int, *, stacklevel: int = 2
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Parse a library file opened in binary mode; return its columns and its metadata.

    The metadata holds ``config`` and ``actions`` (the action names). A version 1 file that
    holds steps whose action is not valid loads with a ``UserWarning`` (its format cannot
    declare them); ``stacklevel`` points the warning at the caller.
    """
    r = Reader(source)
    lines: Iterator[bytes] = iter(f)

    def line(lineno: int) -> bytes | None:
        raw = next(lines, None)
        if raw is not None and not raw.endswith(b"\n"):
            raise r.fail(lineno, "does not end with a newline: the file is truncated")
        return None if raw is None else raw[:-1]

    first = line(1)
    if first is None:
        raise ValueError(f"{source}: the file is empty, expected a {FORMAT_NAME} header line")
    header = _header(r, r.json(first, 1, header=True), size)
    cols = Columns(r, header["steps"], header["capacity"], header["n_invalid"])
    digests = _trial_lines(r, line, header, cols)
    extra = sum(1 for _ in lines)
    result = cols.finish()
    n = header["n_trials"]
    if extra:
        raise ValueError(
            f"{source}: the header announces {n} trials but the file has {n + extra}: the file "
            "is truncated or has extra lines"
        )
    _check_totals(r, header, cols, digests, stacklevel)
    return result, {"config": header["config"], "actions": header["steps"].names}


def _header(r: Reader, header: dict[str, Any], size: int) -> dict[str, Any]:
    """Check the header line; return what reading the trials needs."""
    if header.get("format") != FORMAT_NAME:
        raise r.fail(1, f"format is {short(header.get('format'))}, expected {FORMAT_NAME!r}")
    version = header.get("version")
    if type(version) is not int or version not in READ_VERSIONS:
        raise r.fail(
            1,
            f"format version {short(version)} is not supported; this choicelfd reads versions "
            f"{', '.join(map(str, READ_VERSIONS))}",
        )
    r.keys(header, sorted(HEADER_KEYS[version]), 1, " in the header")
    if version >= 2:
        claimed = header["sha256"]
        if claimed != sha(dump({k: v for k, v in header.items() if k != "sha256"}).encode()):
            raise r.fail(1, "the header's sha256 does not match it: the header was changed")
    config = header["config"]
    if type(config) is not dict:
        raise r.fail(1, f"field 'config' is {short(config)}, expected an object")
    out: dict[str, Any] = {
        "version": version,
        "config": config,
        "n_trials": r.count(header["n_trials"], "n_trials", 1),
        "n_steps": 0,
        "n_invalid": None,
        "trials_sha": "",
        "steps": LegacySteps(version) if version < 4 else _steps_of(r, header),
    }
    max_steps = size // MIN_STEP_BYTES
    if version >= 2:
        out["n_steps"] = r.count(header["n_steps"], "n_steps", 1, max_steps)
        out["n_invalid"] = r.count(
            header["n_invalid_actions"], "n_invalid_actions", 1, out["n_steps"]
        )
        out["trials_sha"] = header["trials_sha256"]
        if type(out["trials_sha"]) is not str or len(out["trials_sha"]) != 64:
            raise r.fail(1, f"field 'trials_sha256' is {short(out['trials_sha'])}, expected 64 hex")
    out["capacity"] = out["n_steps"] if version >= 2 else min(max_steps, 1 << 16)
    return out


def _steps_of(r: Reader, header: dict[str, Any]) -> Steps:
    names = header["actions"]
    if (
        type(names) is not list
        or not 1 <= len(names) <= MAX_ACTIONS
        or not all(type(n) is str and n for n in names)
        or len(set(names)) != len(names)
    ):
        raise r.fail(
            1,
            f"field 'actions' is {short(names)}, expected 1 to {MAX_ACTIONS} distinct names",
        )
    d = r.count(header["n_features"], "n_features", 1, 1 << 20)
    if d < 1:
        raise r.fail(1, "field 'n_features' is 0, expected a state of at least one number")
    d_true = r.count(header["n_true_features"], "n_true_features", 1, 1 << 20)
    tolerated = r.flag(header["tolerated"], "tolerated", 1)
    return AnySteps(tuple(names), d, d_true, tolerated)


def _trial_lines(r: Reader, line: Any, header: dict[str, Any], cols: Columns) -> Any:
    """Read the trial lines into ``cols``; return the running digest of their checksums."""
    n, version = header["n_trials"], header["version"]
    digests = hashlib.sha256()
    first_line: dict[int, int] = {}
    for i in range(n):
        lineno = i + 2
        try:
            body = line(lineno)
            if body is None:
                raise ValueError(
                    f"{r.source}: the header announces {n} trials but the file has {i}: the "
                    "file is truncated or has extra lines"
                )
            trial = header["steps"].trial(
                r, _trial_object(r, body, lineno, version, digests), lineno
            )
            index = trial["index"]
            if index in first_line:
                raise r.fail(
                    lineno, f"trial index {index} is repeated (first on line {first_line[index]})"
                )
        except ValueError as exc:
            cols.flush()  # an earlier line's wrong step comes first
            raise exc from None
        first_line[index] = lineno
        cols.add(trial)
    return digests


def _trial_object(
    r: Reader, body: bytes, lineno: int, version: int, digests: Any
) -> dict[str, Any]:
    if version < 2:
        return r.json(body, lineno)
    if not (
        body.startswith(PREFIX)
        and body[DIGEST.stop : PAYLOAD] == MID
        and body.endswith(b"}")
        and len(body) > PAYLOAD + 1
    ):
        raise r.fail(lineno, 'not a trial line, expected {"sha256":"<64 hex>","trial":{...}}')
    digest, payload = body[DIGEST], body[PAYLOAD:-1]
    if sha(payload).encode() != digest:
        raise r.fail(lineno, "the trial's sha256 does not match it: the trial was changed")
    digests.update(digest)
    return r.json(payload, lineno)


def _check_totals(
    r: Reader, header: dict[str, Any], cols: Columns, digests: Any, stacklevel: int
) -> None:
    """The header's counts and trial digest against what the trials held."""
    version = header["version"]
    if version >= 2:
        if cols.m != header["n_steps"]:
            raise r.fail(
                1, f"the header announces {header['n_steps']} steps but the trials hold {cols.m}"
            )
        if cols.invalid != header["n_invalid"]:
            raise r.fail(
                1,
                f"the header counts {header['n_invalid']} steps whose action is not valid, the "
                f"trials hold {cols.invalid}",
            )
        if digests.hexdigest() != header["trials_sha"]:
            raise r.fail(
                1, "trials_sha256 does not match the trial lines: lines were moved or replaced"
            )
    elif cols.first_invalid is not None:
        lineno, j, act, valid = cols.first_invalid
        warnings.warn(
            f"{r.source}: {cols.invalid} steps execute an action that is not among their valid "
            f"actions (the first on line {lineno}: step {j}'s action {act!r}, valid {valid!r}), "
            f"and a version {version} file does not declare them: a teacher's mistakes "
            "in a teaching session, or a damaged file. Check them (Step.action_is_valid); "
            "saving the library declares them",
            UserWarning,
            stacklevel=stacklevel,
        )


class AnySteps:
    """The step columns of version 4: states of ``n_features`` numbers, actions by position.

    ``action`` holds each step's action as its position in the header's ``actions``; ``valid``
    (and ``tolerated``, when the header says the library has it) each step's actions as a
    bitmask, bit ``i`` for ``actions[i]``; ``true_state`` (when ``n_true_features`` > 0) the
    true states.
    """

    def __init__(self, names: tuple[str, ...], d: int, d_true: int, tolerated: bool) -> None:
        self.names = names
        self.widths = (d, d_true)
        self.tolerated = tolerated
        self._side: dict[Any, int] = {None: -1, **{n: i for i, n in enumerate(names)}}
        self._steps = (
            ("action", "state", "valid")
            + (("true_state",) if d_true else ())
            + (("tolerated",) if tolerated else ())
        )
        self._full = (1 << len(names)) - 1

    def trial(self, r: Reader, obj: dict[str, Any], lineno: int) -> dict[str, Any]:
        r.keys(obj, (*TRIAL_KEYS, DECLARED), lineno, "")
        steps = obj["steps"]
        if type(steps) is not dict:
            raise r.fail(lineno, f"field 'steps' is {short(steps)}, expected an object")
        r.keys(steps, self._steps, lineno, " in steps")
        for name in self._steps:
            if type(steps[name]) is not list:
                raise r.fail(
                    lineno, f"steps field {name!r} is {short(steps[name])}, expected a list"
                )
        lengths = {name: len(steps[name]) for name in self._steps}
        if len(set(lengths.values())) != 1:
            got = ", ".join(f"{k} {v}" for k, v in lengths.items())
            raise r.fail(lineno, f"the step columns have different lengths ({got})")
        n = lengths["action"]
        d, d_true = self.widths
        return {
            **r.meta(obj, lineno, self._side),
            "lineno": lineno,
            "n": n,
            "declared": r.declared(obj[DECLARED], n, lineno),
            "final_state": r.vector(obj["final_state"], "final_state", lineno, d),
            "final_true_state": r.vector(
                obj["final_true_state"], "final_true_state", lineno, d_true
            ),
            **{f"raw_{k}": steps.get(k) for k in ("state", "true_state", "action", "valid")},
            "raw_tolerated": steps.get("tolerated"),
        }

    def convert(self, batch: list[dict[str, Any]]) -> Batch | None:
        d, d_true = self.widths
        k = sum(t["n"] for t in batch)
        states = _matrix([t["raw_state"] for t in batch], k, d)
        trues = _matrix([t["raw_true_state"] for t in batch], k, d_true) if d_true else None
        if states is None or (d_true and trues is None):
            return None
        actions = _ints([t["raw_action"] for t in batch], k, len(self.names) - 1)
        valid = _ints([t["raw_valid"] for t in batch], k, self._full)
        if actions is None or valid is None or (valid == 0).any():
            return None
        dtype = mask_dtype(len(self.names))
        tolerated = None
        if self.tolerated:
            tol = _ints([t["raw_tolerated"] for t in batch], k, self._full)
            if tol is None or ((tol & valid) != valid).any():
                return None
            tolerated = tol.astype(dtype)
        return states, trues, actions.astype(np.int8), valid.astype(dtype), tolerated

    def check(self, r: Reader, trial: dict[str, Any]) -> None:
        lineno = trial["lineno"]
        d, d_true = self.widths
        for name, width in (("state", d), ("true_state", d_true)):
            for j, row in enumerate(trial[f"raw_{name}"] or ()):
                if _matrix([[row]], 1, width) is None:
                    raise r.fail(
                        lineno,
                        f"{name} of step {j} is {short(row)}, expected {width} finite numbers",
                    )
        k = len(self.names)
        for j, code in enumerate(trial["raw_action"]):
            if type(code) is not int or not 0 <= code < k:
                raise r.fail(
                    lineno,
                    f"action of step {j} is {short(code)}, expected a position in 0..{k - 1}",
                )
        for name in ("valid", "tolerated"):
            for j, mask in enumerate(trial[f"raw_{name}"] or ()):
                if type(mask) is not int or not 1 <= mask <= self._full:
                    raise r.fail(
                        lineno,
                        f"{name} actions of step {j} are {short(mask)}, expected a bitmask in "
                        f"1..{self._full} (bit i for the header's actions[i])",
                    )
                if name == "tolerated" and mask & trial["raw_valid"][j] != trial["raw_valid"][j]:
                    raise r.fail(
                        lineno, f"tolerated actions of step {j} do not hold its valid actions"
                    )


def _matrix(parts: list[list[Any]], k: int, width: int) -> NDArray[np.float64] | None:
    """Rows of ``width`` finite numbers from the lists ``parts`` (``k`` rows), or ``None``."""
    rows = list(chain.from_iterable(parts))
    if not k:
        return np.zeros((0, width))
    try:
        if not all(type(row) is list and len(row) == width for row in rows):
            return None
        if not set(map(type, chain.from_iterable(rows))) <= {int, float}:
            return None
        arr = np.array(rows, dtype=float).reshape(k, width)
    except (TypeError, ValueError, OverflowError):
        return None
    return arr if np.isfinite(arr).all() else None


def _ints(parts: list[list[Any]], k: int, maximum: int) -> NDArray[np.uint64] | None:
    values = list(chain.from_iterable(parts))
    if len(values) != k or not all(type(v) is int for v in values):
        return None
    if values and (min(values) < 0 or max(values) > maximum):
        return None
    return np.array(values, dtype=np.uint64)


def load(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read the library file at ``path``; see :meth:`TrialLibrary.load`."""
    if path.is_dir():
        raise ValueError(f"{path}: is a directory, expected a {FORMAT_NAME} file")
    with path.open("rb") as f:
        return read(f, str(path), os.fstat(f.fileno()).st_size, stacklevel=4)


def _vectors(arr: NDArray[np.float64]) -> list[Any]:
    return [None if math.isnan(row[0]) else row for row in arr.tolist()] if arr.shape[1] else []


def _trial_json(cols: dict[str, Any], names: tuple[str, ...], i: int) -> dict[str, Any]:
    a, b = int(cols["offsets"][i]), int(cols["offsets"][i + 1])
    actions = cols["actions"][a:b]
    valid = cols["valid"][a:b]
    invalid = (valid >> actions.astype(valid.dtype)) & 1 == 0
    avoid = float(cols["avoid_distance"][i])
    side = int(cols["side"][i])
    steps: dict[str, Any] = {
        "state": cols["states"][a:b].tolist(),
        "action": actions.tolist(),
        "valid": valid.tolist(),
    }
    if cols["true_states"] is not None:
        steps["true_state"] = cols["true_states"][a:b].tolist()
    if cols["tolerated"] is not None:
        steps["tolerated"] = cols["tolerated"][a:b].tolist()
    final_true = cols["final_true_state"]
    return {
        "index": int(cols["index"][i]),
        "seed": cols["seed"][i],
        "side": None if side < 0 else names[side],
        "passed": bool(cols["passed"][i]),
        "collided": bool(cols["collided"][i]),
        "truncated": bool(cols["truncated"][i]),
        "avoid_distance": None if math.isnan(avoid) else avoid,
        "final_state": _vectors(cols["final_state"][i : i + 1])[0],
        "final_true_state": None if final_true is None else _vectors(final_true[i : i + 1])[0],
        DECLARED: np.flatnonzero(invalid).tolist(),
        "steps": steps,
    }


def _header_line(header: dict[str, Any]) -> bytes:
    body = {k: v for k, v in header.items() if k != "sha256"}
    return dump({**body, "sha256": sha(dump(body).encode())}).encode("ascii") + b"\n"


def write(cols: dict[str, Any], meta: dict[str, Any], f: BinaryIO) -> None:
    """Write a library's columns to the seekable binary file ``f`` in format version 4.

    ``meta`` holds the library's ``config`` and its ``actions`` (names).
    """
    names = tuple(meta["actions"])
    n = len(cols["index"])
    actions, valid = cols["actions"], cols["valid"]
    trues = cols["true_states"]
    header = {
        "actions": list(names),
        "config": meta["config"],
        "format": FORMAT_NAME,
        "n_features": int(cols["states"].shape[1]),
        "n_invalid_actions": int(np.count_nonzero((valid >> actions.astype(valid.dtype)) & 1 == 0)),
        "n_steps": int(cols["offsets"][-1]),
        "n_trials": n,
        "n_true_features": 0 if trues is None else int(trues.shape[1]),
        "tolerated": cols["tolerated"] is not None,
        "trials_sha256": ZERO,
        "version": FORMAT_VERSION,
    }
    start = f.tell()
    placeholder = dump({**header, "sha256": ZERO}).encode("ascii") + b"\n"
    f.write(placeholder)
    digests = hashlib.sha256()
    for i in range(n):
        payload = dump(_trial_json(cols, names, i)).encode("ascii")
        digest = sha(payload).encode("ascii")
        digests.update(digest)
        f.write(b"".join((PREFIX, digest, MID, payload, b"}\n")))
    header["trials_sha256"] = digests.hexdigest()
    line = _header_line(header)
    if len(line) != len(placeholder):  # pragma: no cover - the digests are fixed-width
        raise AssertionError("the header changed length")
    end = f.tell()
    f.seek(start)
    f.write(line)
    f.seek(end)


def save(cols: dict[str, Any], meta: dict[str, Any], path: Path) -> None:
    """Write a library to ``path`` through a temporary file in the same directory."""
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory; give a file name to save the library")
    write_in_place(path, lambda f: write(cols, meta, f))
