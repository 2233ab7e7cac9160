"""Declarative parameter constraints shared by the policy and its parts (scikit-learn style)."""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.utils._param_validation import Interval

__all__ = [
    "Default",
    "Number",
    "ParamNamesOnce",
    "action_kind",
    "check_action_names",
    "check_actions",
    "check_float_matrix",
    "check_squares",
    "check_state",
    "correct_codes",
    "order_actions",
    "part",
    "seed_of",
]


class Number(Interval):
    """:class:`sklearn.utils._param_validation.Interval` that refuses booleans.

    ``True`` is an ``int`` to Python, but ``k=True`` or ``scale=True`` is a mistake, not 1.
    """

    def is_satisfied_by(self, val: Any) -> bool:
        if isinstance(val, (bool, np.bool_)):
            return False
        return bool(super().is_satisfied_by(val))


#: Each estimator class's parameter names, read from its constructor once (ParamNamesOnce).
_PARAM_NAMES: dict[type, list[str]] = {}


class ParamNamesOnce:
    """An estimator whose parameter names are read from its constructor's signature once per
    class. scikit-learn reads the signature at every ``get_params``, which ``clone`` and
    parameter validation call for the policy and each of its parts at every retrain (the cost:
    docs, Performance). Put it before ``BaseEstimator`` among the bases."""

    @classmethod
    def _get_param_names(cls) -> list[str]:
        names = _PARAM_NAMES.get(cls)
        if names is None:
            names = _PARAM_NAMES[cls] = super()._get_param_names()  # type: ignore[misc]
        return list(names)


class Default:
    """A constructor default that builds a fresh part per policy (never one shared instance).

    Its repr is the part's, so the signature reads ``options=InseparableOptions()``.
    """

    def __init__(self, factory: Callable[[], Any]) -> None:
        self.factory = factory

    def __repr__(self) -> str:
        return repr(self.factory())


def part(value: Any) -> Any:
    return value.factory() if isinstance(value, Default) else value


def _refuse_text(X: Any, name: str) -> None:
    """A TypeError for strings or bytes given as coordinates (numpy would parse "1.5")."""
    kind = getattr(getattr(X, "dtype", None), "kind", None)
    if kind is None and not isinstance(X, np.ndarray):
        try:
            kind = np.asarray(X).dtype.kind
        except (TypeError, ValueError):
            return
    if kind in ("U", "S"):
        raise TypeError(
            f"{name} must be an array of numbers; got an array of strings ({name}.dtype kind "
            f"{kind!r}): convert the coordinates to numbers first"
        )


def action_kind(a: Any) -> Any:
    """What kind of action ``a`` is, for telling apart actions that compare equal."""
    if isinstance(a, (bool, np.bool_)):
        return bool
    if isinstance(a, (int, np.integer)):
        return int
    if isinstance(a, (float, np.floating)):
        return float
    return type(a)


def check_actions(y: Sequence[Any], name: str) -> None:
    """Refuse actions that are None, NaN, unhashable, or equal though of different kinds."""
    # Actions of one type that cannot be NaN (the usual case: all strings, all ints) pass when
    # they hash: nothing below can refuse them. One pass in C instead of the loop's per-action
    # checks (measured: docs/performance.md).
    kinds = set(map(type, y))
    if len(kinds) == 1:
        (only,) = kinds
        if only is not type(None) and not issubclass(only, (float, np.floating, complex)):
            try:
                set(y)
            except TypeError:
                pass  # unhashable: the loop names the first
            else:
                return
    seen: dict[Any, tuple[int, Any]] = {}
    has_bool = has_number = False
    for i, a in enumerate(y):
        if a is None or not isinstance(a, Hashable):
            raise TypeError(f"{name}[{i}] = {a!r} is not a valid action (a hashable, not None)")
        if isinstance(a, (float, np.floating)) and a != a:
            raise ValueError(f"{name}[{i}] is NaN, not an action: remove or label that state")
        kind = action_kind(a)
        has_bool |= kind is bool
        has_number |= kind in (int, float) or isinstance(a, complex)
        if has_bool and has_number:
            raise TypeError(
                f"{name} mixes booleans and numbers ({name}[{i}] = {a!r}); True == 1 to Python, "
                "so they would merge into one action: use one type"
            )
        first = seen.setdefault(a, (i, kind))
        if first[1] is not kind:
            raise TypeError(
                f"{name}[{first[0]}] = {y[first[0]]!r} and {name}[{i}] = {a!r} are equal but of "
                "different types, so they would merge into one action: use one type"
            )


def check_float_matrix(X: ArrayLike, name: str, n_features: int | None = None) -> NDArray:
    _refuse_text(X, name)
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be an array of numbers; got {type(X).__name__}") from exc
    if arr.ndim != 2:
        raise ValueError(
            f"{name} must be 2-D, of shape (n_samples, n_features); got shape {arr.shape}"
        )
    if arr.shape[0] == 0:
        # Without n_features the rows are demonstrations to fit; with it, states to classify.
        what = "demonstration" if n_features is None else "state"
        raise ValueError(f"{name} is empty: at least one {what} is needed")
    if n_features is not None and arr.shape[1] != n_features:
        raise ValueError(
            f"{name} has {arr.shape[1]} features per state, but the policy was fitted "
            f"with {n_features}"
        )
    if arr.shape[1] == 0:
        raise ValueError(f"{name} has no features: states need at least one coordinate")
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(f"{name} contains NaN or infinity (first at row {row}: {arr[row]})")
    return arr


def order_actions(y: Sequence[Hashable]) -> list[Hashable]:
    """Distinct actions, sorted when they are comparable, else in order of first appearance."""
    distinct = list(dict.fromkeys(y))
    try:
        return sorted(distinct)  # type: ignore[type-var]
    except TypeError:
        return distinct


def check_state(state: ArrayLike, n_features: int) -> NDArray[np.float64]:
    """One state of ``n_features`` finite coordinates, as a float vector."""
    if (
        type(state) is np.ndarray
        and state.dtype == np.float64
        and state.shape == (n_features,)
        and math.isfinite(float(state @ state))
    ):
        # The common case in a control loop, in one product: a sum of squares is finite only
        # when every coordinate is (an overflow to infinity takes the full check below).
        return state
    if isinstance(state, np.ndarray) and state.dtype.kind not in "fiub":
        _refuse_text(state, "state")
        state = np.asarray(state, dtype=np.float64)
    try:
        arr = np.asarray(state, dtype=np.float64) if not isinstance(state, np.ndarray) else state
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"state must be {n_features} numbers; got {type(state).__name__}: {state!r:.80}"
        ) from exc
    if arr.ndim == 2 and arr.shape[0] == 1:
        arr = arr[0]
    elif arr.ndim == 0 and n_features == 1:  # a scalar observation of a one-feature policy
        arr = arr.reshape(1)
    if arr.ndim != 1 or arr.shape[0] != n_features:
        raise ValueError(
            f"state must be one state of {n_features} coordinates; got shape {np.shape(state)}"
        )
    if not np.isfinite(arr).all():
        raise ValueError(f"state contains NaN or infinity: {arr}")
    arr = arr.astype(np.float64, copy=False)
    check_squares(arr[None, :], "state")
    return arr


def check_squares(X: NDArray[np.float64], name: str) -> None:
    """Refuse states (rows of ``X``) whose squared coordinates overflow float64: no distance
    to or between them can be measured (the nearest-neighbour rules would read garbage)."""
    with np.errstate(over="ignore"):
        overflow = ~np.isfinite(np.einsum("ij,ij->i", X, X))
    if overflow.any():
        row = int(np.flatnonzero(overflow)[0])
        where = "" if X.shape[0] == 1 else f" (first at row {row})"
        raise ValueError(
            f"{name} has coordinates too large to measure distances between states (their squares "
            f"overflow float64){where}: {X[row]}; rescale the features"
        )


def seed_of(
    random_state: int | np.random.Generator | np.random.RandomState | None,
) -> int | None:
    """An integer seed from ``random_state`` (a draw from it when it is a generator).

    ``None`` stays ``None``: the fit draws fresh entropy, so it cannot be repeated.
    """
    if random_state is None:
        return None
    if isinstance(random_state, np.random.Generator):
        return int(random_state.integers(np.iinfo(np.int32).max))
    if isinstance(random_state, np.random.RandomState):
        return int(random_state.randint(np.iinfo(np.int32).max))
    return int(random_state)


def action_array(actions: list[Hashable]) -> NDArray:
    """The actions as an array: of int64 or float64 when all are plain numbers, else of object.

    Enum members (an ``IntEnum`` too) stay objects.
    """
    kinds = {type(a) for a in actions}
    if kinds <= {int, np.int64, np.int32, np.int16, np.int8, np.uint8, np.uint16, np.uint32}:
        try:
            return np.array(actions, dtype=np.int64)
        except OverflowError:
            pass
    elif kinds <= {float, np.float64, np.float32}:
        return np.array(actions, dtype=np.float64)
    out = np.empty(len(actions), dtype=object)
    out[:] = actions
    return out


def check_commitment(
    commitment: Any,
    actions: Sequence[Hashable],
    code_of: dict[Hashable, int],
    binding: Any,
) -> None:
    """Refuse a commitment that cannot be an action of a policy's trials.

    One of the policy's ``actions`` is accepted, and so is an action not demonstrated yet (a
    trial may be committed to it): one of the commitment rule's ``binding`` actions when it
    names them, else any of the same kind as the policy's actions.
    """
    try:
        code = code_of.get(commitment)
    except TypeError:
        code = None
    kind = action_kind(commitment)
    if code is not None and kind == action_kind(actions[code]):
        return
    if binding is None:
        ok = code is None and kind in {action_kind(a) for a in actions}
        try:
            hash(commitment)
        except TypeError:
            ok = False
    else:
        ok = any(commitment == b and kind == action_kind(b) for b in binding)
    if not ok:
        raise ValueError(
            f"commitment={commitment!r} is not an action of this policy; expected None, "
            f"one of {list(actions)} or another action of their kind"
            + ("" if binding is None else f" that binds (commitment.actions={binding!r})")
        )


def check_action_names(names: Any) -> dict[Hashable, str] | None:
    """``fit(action_names=)`` as a dict of action to str (``None`` stays ``None``)."""
    if names is None:
        return None
    if not isinstance(names, Mapping) or not all(isinstance(v, str) for v in names.values()):
        raise TypeError(
            f"action_names must map each action to its name (a str), such as "
            f"{{1: 'DOWN', 2: 'RIGHT'}}; got {names!r:.80}"
        )
    return dict(names)


def correct_codes(
    corrects: Sequence[Hashable | None], code_of: dict[Any, int], n: int
) -> NDArray[np.intp]:
    """``fit(corrects=)`` as action codes: -1 for ``None`` and for an action never demonstrated
    (no option can hold it)."""
    if isinstance(corrects, (str, bytes)) or not hasattr(corrects, "__len__"):
        raise TypeError(
            f"corrects must be a sequence with one entry per demonstration; got {corrects!r:.80}"
        )
    values = corrects.tolist() if isinstance(corrects, np.ndarray) else list(corrects)
    if len(values) != n:
        raise ValueError(f"corrects must give one entry per demonstration ({n}); got {len(values)}")
    out = np.full(n, -1, dtype=np.intp)
    for i, a in enumerate(values):
        if a is None:
            continue
        try:
            out[i] = code_of.get(a, -1)
        except TypeError:
            raise TypeError(
                f"corrects[{i}] must be an action (hashable) or None; got {a!r:.80}"
            ) from None
    return out
