"""Trained policies in a file that loads without pickle: for sharing, and for files not trusted.

``pickle`` and ``joblib`` store a fitted :class:`~choicelfd.ConfidencePolicy` whole and fast, with
any classifier, but loading a pickle runs whatever code the file names: use them on one machine,
for files you made. :func:`save_policy` writes a file that holds only data: the policy's
parameters as a spec (class names from a fixed list of choicelfd parts and scikit-learn
classifiers, never imported by a path the file gives), its training data, and a fingerprint of the
fitted policy. :func:`load_policy` rebuilds the policy by fitting it again on those data with the
stored integer seed, and refuses it unless it matches the fingerprint, so the loaded policy
decides as the saved one did.

File format ``choicelfd-policy``, version 1
-------------------------------------------
One UTF-8 JSON object on one line (keys sorted, no spaces, ASCII, a final ``\\n``):

* ``format`` (``"choicelfd-policy"``), ``version`` (1), ``written_by`` (the versions of
  choicelfd, numpy, scipy and scikit-learn that wrote it).
* ``policy``: the spec, ``{"estimator": "choicelfd.ConfidencePolicy", "params": {...}}``. A
  parameter is JSON data, or one of the tagged objects ``{"estimator": NAME, "params": {...}}``
  (NAME one of :data:`ALLOWED_CLASSES`), ``{"tuple": [...]}``, ``{"set": [...]}``,
  ``{"frozenset": [...]}``, ``{"dict": {...}}``, ``{"float": "inf"}`` (or ``"-inf"``, ``"nan"``)
  and ``{"enum": CLASS, "name": MEMBER}``.
* ``data``: ``X`` (the training states, a list of rows of finite numbers), ``classes`` (the
  actions in the order of ``classes_``), ``kind`` (``"str"``, ``"int"``, ``"float"``, ``"bool"``
  or ``"enum"``), ``enum`` (the enum class of enum actions, else null; actions are then written
  by their member names), ``y`` (each state's action as an index into ``classes``),
  ``feature_names_in`` (a list of str, or null), ``groups`` (each state's trial, or null) and,
  only for a policy fitted with ``corrects`` (a learner's), ``corrects`` (the action each
  demonstration corrected as an index into ``classes``, -1 for none) and, only for a policy
  fitted with ``action_names``, ``action_names`` (each action's name in the order of
  ``classes``, null for an action without one).
* ``rng``: the state of the policy's stream of choices (``choice_rng_``) when saved, so the
  loaded policy draws the same next choices; null when it is not numpy's default PCG64.
* ``fingerprint``: ``label_names``, ``thresholds``, ``option_classes`` (``[name, n_points]``
  pairs), ``train_labels_sha256`` (the SHA-256 of the label index ``classify`` gives each training
  state, as little-endian int64) and ``decisions`` at a few ``states``: ``[action index, label,
  reason, autonomous, confidence]``, each decided with ``rng=numpy.random.default_rng(i)``.
* ``sha256``: the SHA-256 of the object without its ``sha256`` key, written by the rules above:
  the file's own bytes without the ``"sha256":"…",`` field and the final newline. It is checked
  on those bytes, so a changed byte is refused even where it reads back as the same value (a
  last digit that rounds to the same float). A number JSON allows but a float cannot hold
  (``1e999``) is refused too.

Loading builds only those classes, with parameters that are JSON data: it imports nothing the
file names, writes no files (a ``memory`` parameter must be null) and starts at most one process
per core (``n_jobs``). It does fit the policy, so a file with much data or a large ensemble takes
long to load.

A policy fitted with ``random_state=None`` (or a ``RandomState``) drew its seeds at fit time and
did not keep them, so it cannot be rebuilt: :func:`save_policy` refuses it (refit it with an
integer ``random_state`` first).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from collections.abc import Hashable
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.exceptions import NotFittedError

from choicelfd._files import write_in_place
from choicelfd._policy_spec import (
    _USE_PICKLE,
    ALLOWED_CLASSES,
    ALLOWED_ENUMS,
    _action_kind,
    _clip,
    _Decoder,
    _dump,
    _encode,
    _encode_action,
    _enum_name,
    _Refused,
    _short,
)
from choicelfd.policy import ConfidencePolicy

__all__ = [
    "ALLOWED_CLASSES",
    "ALLOWED_ENUMS",
    "POLICY_FORMAT",
    "POLICY_VERSION",
    "load_policy",
    "save_policy",
]

#: The ``format`` field of a policy file.
POLICY_FORMAT = "choicelfd-policy"
#: The version of the policy file format this module writes and reads.
POLICY_VERSION = 1

_KEYS = ("data", "fingerprint", "format", "policy", "rng", "sha256", "version", "written_by")
_DATA_KEYS = ("X", "classes", "enum", "feature_names_in", "groups", "kind", "y")
# Written only for a policy fitted with ``corrects`` (a learner's), or with ``action_names``,
# so that every other file reads as before.
_OPTIONAL_DATA_KEYS = ("action_names", "corrects")
_PRINT_KEYS = (
    "decisions",
    "label_names",
    "option_classes",
    "states",
    "thresholds",
    "train_labels_sha256",
)
_KINDS = ("str", "int", "float", "bool", "enum")
_MAX_DIGITS = 100
_N_PROBES = 16
# Loaded and saved fingerprints agree to this (the fit is the same arithmetic; rounding may
# differ where numpy's summation order does).
_RTOL, _ATOL = 1e-9, 1e-12


# -- the fingerprint ------------------------------------------------------------------------------


def _probe_states(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """A few training states and a few states around them, where decisions are compared."""
    n = X.shape[0]
    picked = X[np.unique(np.linspace(0, n - 1, min(n, _N_PROBES)).astype(np.intp))]
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    around = np.random.default_rng(0).uniform(
        lo - 0.1 * span, hi + 0.1 * span, (_N_PROBES, X.shape[1])
    )
    return np.concatenate([picked, around])


def _fingerprint(policy: ConfidencePolicy, X: NDArray[np.float64], states: NDArray) -> dict:
    code = {a: i for i, a in enumerate(policy.classes_.tolist())}
    with warnings.catch_warnings():  # X is an array whatever the policy was fitted on
        warnings.filterwarnings("ignore", message="X does not have valid feature names")
        labels = np.asarray(policy.classify(X).label, dtype="<i8")
    decisions = []
    for i, s in enumerate(states):
        d = policy.decide(s, rng=np.random.default_rng(i))
        decisions.append([code[d.action], d.label, d.reason, bool(d.autonomous), d.confidence])
    return {
        "label_names": list(policy.label_names_),
        "thresholds": [float(t) for t in policy.thresholds_],
        "option_classes": [[o.name, len(o.indices)] for o in policy.option_classes_],
        "train_labels_sha256": hashlib.sha256(labels.tobytes()).hexdigest(),
        "states": states.tolist(),
        "decisions": decisions,
    }


def _difference(want: dict, got: dict) -> str | None:
    """What differs between two fingerprints (of the same states), or None."""
    for key in ("label_names", "option_classes", "train_labels_sha256"):
        if want[key] != got[key]:
            return f"{key} {_short(got[key])} instead of {_short(want[key])}"
    a, b = np.asarray(want["thresholds"]), np.asarray(got["thresholds"])
    if a.shape != b.shape or not np.allclose(a, b, rtol=_RTOL, atol=_ATOL):
        return f"thresholds_ {_short(b.tolist())} instead of {_short(a.tolist())}"
    for i, (w, g) in enumerate(zip(want["decisions"], got["decisions"], strict=True)):
        if w[:4] != g[:4] or not math.isclose(w[4], g[4], rel_tol=_RTOL, abs_tol=_ATOL):
            return f"the decision at state {want['states'][i]} is {g} instead of {w}"
    return None


# -- files ----------------------------------------------------------------------------------------


def _versions() -> dict[str, str]:
    import scipy
    import sklearn

    from choicelfd._version import __version__

    return {
        "choicelfd": __version__,
        "numpy": np.__version__,
        "scikit-learn": sklearn.__version__,
        "scipy": scipy.__version__,
    }


def _training_data(policy: ConfidencePolicy) -> tuple[NDArray[np.float64], list[Hashable]]:
    """The states and actions the policy was fitted on, in their order."""
    nb = policy.neighbourhood_
    X = np.array(nb.states, dtype=np.float64)
    scale = getattr(policy, "scale_", None)
    if scale is not None:
        X = X * scale  # the scales are powers of two: the raw states, exactly
    actions = list(nb.actions)
    y = [actions[int(c)] for c in nb.codes]
    if X.shape != (policy.n_samples_, policy.n_features_in_) or len(y) != X.shape[0]:
        raise _Refused("", "the policy's training data cannot be read back from it")
    return X, y


def _corrects(policy: ConfidencePolicy) -> list[int] | None:
    """The actions the policy's demonstrations corrected, as indices into its classes (-1: none;
    ``None``: fitted without them)."""
    corrects = getattr(policy, "corrects_", None)
    return None if corrects is None else [int(c) for c in corrects]


def _groups(policy: ConfidencePolicy) -> list[int] | None:
    """The trials the policy was fitted with, as plain ints (``None`` without)."""
    groups = getattr(policy, "groups_", None)
    return None if groups is None else [int(g) for g in groups]


def _rebuild(
    spec: Any,
    X: NDArray[np.float64],
    y: list[Hashable],
    names: Any,
    decoder: _Decoder,
    groups: list[int] | None = None,
    corrects: list[Hashable | None] | None = None,
    action_names: dict[Hashable, str] | None = None,
) -> ConfidencePolicy:
    policy = decoder.value(spec, "policy")
    if type(policy) is not ConfidencePolicy:
        raise _Refused("policy", "the spec is not a choicelfd.ConfidencePolicy")
    policy.fit(X, y, groups=groups, corrects=corrects, action_names=action_names)
    if names is not None:
        policy.feature_names_in_ = np.asarray(names, dtype=object)
    return policy


def save_policy(policy: ConfidencePolicy, path: str | os.PathLike[str]) -> Path:
    """Write a fitted policy to ``path`` in the ``choicelfd-policy`` format (no pickle).

    The file holds the policy's parameters, its training data and a fingerprint of it (module
    docstring); :func:`load_policy` fits it again from them. Before writing, the policy is
    rebuilt that way here and compared with ``policy``, so a written file always loads. The file
    is written next to ``path`` and moved into place: a failed save leaves any file already at
    ``path`` as it was.

    Parameters
    ----------
    policy : ConfidencePolicy
        Fitted, with an integer ``random_state`` (a policy fitted with ``None`` or a
        ``RandomState`` drew its seeds and did not keep them, so it cannot be rebuilt), parts and a
        classifier from :data:`ALLOWED_CLASSES`, and actions that are all str, int, float, bool
        or members of one enum.
    path : str or os.PathLike
        The file to write (conventionally ``*.json``).

    Returns
    -------
    Path

    Raises
    ------
    NotFittedError
        If ``policy`` is not fitted.
    ValueError
        If the policy cannot be stored this way (a custom classifier, a seed that is not an
        int, actions of other types, or parameters changed since it was fitted); the message
        says why. Such a policy is shared with pickle or joblib.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from choicelfd import ConfidencePolicy, load_policy, save_policy
    >>> X, y = [[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [5.1, 5.0]], ["F", "F", "L", "L"]
    >>> policy = ConfidencePolicy(random_state=0).fit(X, y)
    >>> path = save_policy(policy, pathlib.Path(tempfile.mkdtemp()) / "policy.json")
    >>> load_policy(path).decide([5.0, 5.1]).action
    'L'
    """
    if not isinstance(policy, ConfidencePolicy):
        raise TypeError(f"policy must be a ConfidencePolicy; got {type(policy).__name__}")
    if not hasattr(policy, "classifier_"):
        raise NotFittedError(
            "This ConfidencePolicy is not fitted yet: fit it (or take a learner's policy_) "
            "before save_policy"
        )
    seed = policy.random_state
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(
            f"save_policy needs a policy fitted with an integer random_state, got "
            f"random_state={_short(seed)}: its seed was drawn at fit time and not kept, so it "
            "cannot be rebuilt; refit it with set_params(random_state=0)"
        )
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory; give a file name to save the policy")
    X, y = _training_data(policy)
    kind, enum_cls = _action_kind(policy.classes_.tolist())
    spec = _encode(policy, "policy")
    data = _data_of(policy, X, y, kind, enum_cls)
    states = _probe_states(X)
    fingerprint = _fingerprint(policy, X, states)
    _check_rebuilds(spec, data, enum_cls, fingerprint, states)
    bg = policy.choice_rng_.bit_generator
    rng = bg.state if type(bg) is np.random.PCG64 else None
    body = {
        "data": data,
        "fingerprint": fingerprint,
        "format": POLICY_FORMAT,
        "policy": spec,
        "rng": rng,
        "version": POLICY_VERSION,
        "written_by": _versions(),
    }
    text = _dump({**body, "sha256": hashlib.sha256(_dump(body).encode()).hexdigest()}) + "\n"
    write_in_place(path, lambda f: f.write(text.encode("ascii")))
    return path


def _data_of(
    policy: ConfidencePolicy,
    X: NDArray[np.float64],
    y: list[Hashable],
    kind: str,
    enum_cls: type | None,
) -> dict[str, Any]:
    """The file's ``data``: the training states and actions, and what the fit was given."""
    classes = policy.classes_.tolist()
    code = {a: i for i, a in enumerate(classes)}
    names = getattr(policy, "feature_names_in_", None)
    data = {
        "X": X.tolist(),
        "classes": [_encode_action(a, kind) for a in classes],
        "enum": None if enum_cls is None else _enum_name(enum_cls),
        "feature_names_in": None if names is None else [str(n) for n in names],
        "kind": kind,
        "y": [code[a] for a in y],
        "groups": _groups(policy),
    }
    corrects = _corrects(policy)
    if corrects is not None:
        data["corrects"] = corrects
    named = getattr(policy, "action_names_", None)
    if named is not None:
        data["action_names"] = [named.get(a) for a in classes]
    return data


def _check_rebuilds(
    spec: Any,
    data: dict[str, Any],
    enum_cls: type | None,
    fingerprint: dict[str, Any],
    states: NDArray[np.float64],
) -> None:
    """Rebuild the policy as :func:`load_policy` will, from the data as they will be read
    back, and refuse to save it unless it decides as the fingerprint says."""
    decoder = _Decoder(enum_cls)
    actions = _decode_classes(data, decoder)
    X = np.asarray(data["X"], dtype=np.float64)
    again = _rebuild(
        spec,
        X,
        [actions[c] for c in data["y"]],
        data["feature_names_in"],
        decoder,
        data["groups"],
        _corrected_actions(data.get("corrects"), actions),
        _action_names(data.get("action_names"), actions),
    )
    diff = _difference(fingerprint, _fingerprint(again, X, states))
    if diff is not None:
        raise ValueError(
            "save_policy: the policy fitted again from its parameters and training data does "
            f"not decide as this one ({diff}): were its parameters changed after fit? Refit it, "
            "or " + _USE_PICKLE
        )


def _decode_classes(data: dict[str, Any], decoder: _Decoder) -> list[Hashable]:
    kind, classes = data["kind"], data["classes"]
    if kind not in _KINDS:
        raise _Refused("data.kind", f"{_short(kind)} is not one of {', '.join(_KINDS)}")
    if type(classes) is not list or not classes:
        raise _Refused("data.classes", f"{_short(classes)} is not a non-empty list")
    if kind == "enum":
        cls = decoder.enum_class(data["enum"], "data.enum")
        out: list[Hashable] = [decoder.member(cls, a, "data.classes") for a in classes]
    else:
        if data["enum"] is not None:
            raise _Refused("data.enum", f"is {_short(data['enum'])} for {kind} actions")
        want = {"str": (str,), "int": (int,), "float": (float,), "bool": (bool,)}[kind]
        for a in classes:
            if type(a) not in want:
                raise _Refused("data.classes", f"{_short(a)} is not a {kind} action")
        out = list(classes)
    if len(set(out)) != len(out):
        raise _Refused("data.classes", "an action is repeated")
    return out


def _constant(name: str) -> Any:
    raise _Refused("", f"{name} is not a number JSON allows")


def _int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_DIGITS:
        raise _Refused("", f"a {len(text)}-digit integer is too long (at most {_MAX_DIGITS})")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _Refused("", f"the number {_short(text, 40)} is out of range for a float")
    return value


_DECODER = json.JSONDecoder(parse_constant=_constant, parse_int=_int, parse_float=_float)


def _check_digest(raw: bytes, digest: Any) -> None:
    """Refuse the file unless ``digest`` is the SHA-256 of its bytes without that field."""
    if type(digest) is not str or len(digest) != 64 or digest.strip("0123456789abcdef"):
        raise _Refused("sha256", f"is {_short(digest)}, expected 64 hexadecimal digits")
    field = b'"sha256":"' + digest.encode() + b'",'
    body = raw[:-1] if raw.endswith(b"\n") else raw
    if body.count(field) != 1 or hashlib.sha256(body.replace(field, b"")).hexdigest() != digest:
        raise _Refused("", "its sha256 does not match its contents: the file was changed")


def _read(path: Path) -> dict[str, Any]:
    if path.is_dir():
        raise _Refused("", f"is a directory, expected a {POLICY_FORMAT} file")
    raw = path.read_bytes()
    try:
        obj = _DECODER.decode(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise _Refused("", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise _Refused("", f"not valid JSON ({exc.msg} at column {exc.colno})") from None
    except RecursionError:
        raise _Refused("", "not valid here: JSON nested too deeply") from None
    except _Refused:
        raise
    except ValueError as exc:  # what else the JSON decoder may raise on hostile input
        raise _Refused("", f"not valid JSON ({_short(str(exc), 120)})") from None
    if type(obj) is not dict:
        raise _Refused("", f"expected a JSON object, got {type(obj).__name__}")
    if obj.get("format") != POLICY_FORMAT:
        raise _Refused("", f"format is {_short(obj.get('format'))}, expected {POLICY_FORMAT!r}")
    if obj.get("version") != POLICY_VERSION or type(obj.get("version")) is not int:
        raise _Refused(
            "",
            f"format version {_short(obj.get('version'))} is not supported; this choicelfd "
            f"reads version {POLICY_VERSION}",
        )
    _keys(obj, _KEYS, "the file")
    _check_digest(raw, obj["sha256"])
    for key, keys in (("data", _DATA_KEYS), ("fingerprint", _PRINT_KEYS)):
        if type(obj[key]) is not dict:
            raise _Refused(key, f"is {_short(obj[key])}, expected an object")
        _keys(obj[key], keys, key, _OPTIONAL_DATA_KEYS if key == "data" else ())
    return obj


def _action_names(names: Any, actions: list[Hashable]) -> dict[Hashable, str] | None:
    """``data.action_names`` as ``fit(action_names=)`` takes them (``None``: absent or null)."""
    if names is None:
        return None
    if type(names) is not list or len(names) != len(actions):
        raise _Refused("data.action_names", f"expected null or {len(actions)} names")
    if not all(n is None or type(n) is str for n in names):
        raise _Refused("data.action_names", "expected each name a string or null")
    return {a: n for a, n in zip(actions, names, strict=True) if n is not None}


def _corrected_actions(
    corrects: list[int] | None, actions: list[Hashable]
) -> list[Hashable | None] | None:
    return None if corrects is None else [None if c < 0 else actions[c] for c in corrects]


def _keys(
    obj: dict[str, Any], expected: tuple[str, ...], what: str, optional: tuple[str, ...] = ()
) -> None:
    for key in expected:
        if key not in obj:
            raise _Refused("", f"{what} has no field {key!r}")
    extra = sorted(set(obj) - set(expected) - set(optional))
    if extra:
        raise _Refused("", f"{what} has an unknown field {_short(extra[0])}")


def _states(X: Any) -> NDArray[np.float64]:
    ok = type(X) is list and X and all(type(r) is list for r in X)
    if ok:
        ok = all(type(v) in (int, float) for r in X for v in r)
    arr = np.array(X, dtype=np.float64) if ok else None
    if arr is None or arr.ndim != 2 or arr.shape[1] == 0 or not np.isfinite(arr).all():
        raise _Refused("data.X", "expected a non-empty list of rows of finite numbers, all as long")
    return arr


def _optional_list(data: dict[str, Any], key: str, n: int, kind: type, what: str) -> Any:
    """``data[key]``: null (or absent, for an optional field), or a list of ``n`` values of
    exactly type ``kind``."""
    value = data.get(key)
    if value is not None and (
        type(value) is not list or len(value) != n or not all(type(v) is kind for v in value)
    ):
        raise _Refused(f"data.{key}", f"expected null or {n} {what}")
    return value


def _check_fingerprint(fp: dict[str, Any], n_features: int) -> None:
    states = fp["states"]
    decisions = fp["decisions"]
    ok = (
        type(fp["label_names"]) is list
        and type(fp["option_classes"]) is list
        and type(fp["train_labels_sha256"]) is str
        and type(fp["thresholds"]) is list
        and all(type(t) in (int, float) for t in fp["thresholds"])
        and type(decisions) is list
        and type(states) is list
        and len(states) == len(decisions)
        and all(type(d) is list and len(d) == 5 and type(d[4]) in (int, float) for d in decisions)
    )
    if ok:
        try:
            ok = np.array(states, dtype=np.float64).shape == (len(states), n_features)
        except (TypeError, ValueError):
            ok = False
    if not ok:
        raise _Refused("fingerprint", "is not a fingerprint of this policy's shape")


def load_policy(
    path: str | os.PathLike[str], *, enum: type[Enum] | None = None
) -> ConfidencePolicy:
    """Read a policy written by :func:`save_policy`: fit it again and check it is the same.

    Nothing in the file is executed or imported by a name it gives: the parts are built from
    :data:`ALLOWED_CLASSES`, the policy is fitted on the stored data with the stored seed, and
    it must match the stored fingerprint (labels, thresholds, option classes, the training
    states' labels and a few decisions). Its stream of choices continues where the saved
    policy's stood. Loading costs one fit.

    Parameters
    ----------
    path : str or os.PathLike
        A ``choicelfd-policy`` file.
    enum : Enum class, optional
        The class of the actions when they are members of an enum of your own (the file names
        it; choicelfd's own action enums need no argument).

    Returns
    -------
    ConfidencePolicy
        Fitted; integer actions come back as Python ints, enum members as members of their class.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ValueError
        If the file is not an intact policy file (a changed byte, a broken rule, a class it may
        not name), or the policy fitted again does not match its fingerprint (for instance under
        another scikit-learn version than the one that wrote it); the message names the file
        and the problem.
    """
    path = Path(path)
    if enum is not None and not (isinstance(enum, type) and issubclass(enum, Enum)):
        raise TypeError(f"enum must be an Enum class or None; got {_short(enum)}")
    try:
        obj = _read(path)
        decoder = _Decoder(enum)
        data, fp = obj["data"], obj["fingerprint"]
        X = _states(data["X"])
        actions = _decode_classes(data, decoder)
        y = data["y"]
        if type(y) is not list or len(y) != X.shape[0]:
            raise _Refused("data.y", f"expected a list of {X.shape[0]} action indices")
        if not all(type(c) is int and 0 <= c < len(actions) for c in y):
            raise _Refused("data.y", f"expected indices into data.classes (0..{len(actions) - 1})")
        names = _optional_list(data, "feature_names_in", X.shape[1], str, "strings")
        groups = _optional_list(data, "groups", X.shape[0], int, "trial numbers")
        corrects = _optional_list(data, "corrects", X.shape[0], int, "action indices")
        if corrects is not None and not all(-1 <= c < len(actions) for c in corrects):
            raise _Refused(
                "data.corrects",
                f"expected indices into data.classes (0..{len(actions) - 1}) or -1 (none)",
            )
        _check_fingerprint(fp, X.shape[1])
        try:
            policy = _rebuild(
                obj["policy"],
                X,
                [actions[c] for c in y],
                names,
                decoder,
                groups,
                _corrected_actions(corrects, actions),
                _action_names(data.get("action_names"), actions),
            )
        except _Refused:
            raise
        except (TypeError, ValueError) as exc:
            raise _Refused(
                "policy", f"the policy cannot be fitted from the file: {_clip(str(exc))}"
            ) from None
        states = np.array(fp["states"], dtype=np.float64)
        diff = _difference(fp, _fingerprint(policy, X, states))
        if diff is not None:
            written = obj["written_by"]
            now = _versions()
            versions = (
                ""
                if written == now
                else f"; it was written by {_short(written, 200)}, this is {now}"
            )
            raise _Refused(
                "",
                f"the policy fitted again does not match the file's fingerprint ({diff}): the "
                f"file was edited, or this installation fits differently{versions}",
            )
        _restore_rng(policy, obj["rng"])
    except _Refused as exc:
        raise ValueError(f"{path}: {exc}") from None
    except RecursionError:
        raise ValueError(f"{path}: not valid here: values nested too deeply") from None
    except (ValueError, TypeError, KeyError, IndexError, OverflowError) as exc:
        # a file this module's checks let through: still one error that names it
        raise ValueError(
            f"{path}: cannot be read as a {POLICY_FORMAT} file ({type(exc).__name__}: "
            f"{_clip(str(exc))})"
        ) from None
    return policy


def _restore_rng(policy: ConfidencePolicy, state: Any) -> None:
    if state is None:
        return
    bg = policy.choice_rng_.bit_generator
    try:
        if type(state) is not dict or state.get("bit_generator") != "PCG64":
            raise ValueError
        bg.state = state
    except (TypeError, ValueError, KeyError, OverflowError):
        raise _Refused("rng", f"{_short(state)} is not the state of a PCG64 generator") from None
