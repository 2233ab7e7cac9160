"""The parameter spec of a policy file: values and estimators as JSON data, and back again.

Only the classes of :data:`ALLOWED_CLASSES` (choicelfd's parts and some scikit-learn
classifiers) and the enums of :data:`ALLOWED_ENUMS` are named, each imported from the module
the list gives, never from one the file names (:mod:`choicelfd.policy_file`).
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Hashable
from enum import Enum
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator

__all__ = ["ALLOWED_CLASSES", "ALLOWED_ENUMS"]

#: The classes a policy file may name, and the module each is imported from.
ALLOWED_CLASSES: dict[str, str] = {
    "choicelfd.ConfidencePolicy": "choicelfd.policy",
    "choicelfd.Algorithm1Options": "choicelfd.options",
    "choicelfd.InseparableOptions": "choicelfd.options",
    "choicelfd.ChoiceOptions": "choicelfd.options",
    "choicelfd.ClassShares": "choicelfd.choice",
    "choicelfd.NeighbourShares": "choicelfd.choice",
    "choicelfd.LocalPosterior": "choicelfd.choice",
    "choicelfd.ClassifierAction": "choicelfd.choice",
    "choicelfd.NearestDemonstrations": "choicelfd.choice",
    "choicelfd.Keep": "choicelfd.commitment",
    "choicelfd.NoReverse": "choicelfd.commitment",
    "choicelfd.Hold": "choicelfd.commitment",
    "choicelfd.PaperThresholds": "choicelfd.thresholds",
    "choicelfd.RiskThresholds": "choicelfd.thresholds",
    "choicelfd.GMMClassifier": "choicelfd.classifiers.gmm",
    "choicelfd.AdaptiveGMMClassifier": "choicelfd.classifiers.adaptive",
    "choicelfd.ProbabilisticClassifier": "choicelfd.classifiers.adapter",
    "sklearn.KNeighborsClassifier": "sklearn.neighbors",
    "sklearn.LogisticRegression": "sklearn.linear_model",
    "sklearn.GaussianNB": "sklearn.naive_bayes",
    "sklearn.DecisionTreeClassifier": "sklearn.tree",
    "sklearn.RandomForestClassifier": "sklearn.ensemble",
    "sklearn.ExtraTreesClassifier": "sklearn.ensemble",
    "sklearn.GradientBoostingClassifier": "sklearn.ensemble",
    "sklearn.HistGradientBoostingClassifier": "sklearn.ensemble",
    "sklearn.SVC": "sklearn.svm",
    "sklearn.CalibratedClassifierCV": "sklearn.calibration",
    "sklearn.MLPClassifier": "sklearn.neural_network",
    "sklearn.Pipeline": "sklearn.pipeline",
    "sklearn.StandardScaler": "sklearn.preprocessing",
    "sklearn.MinMaxScaler": "sklearn.preprocessing",
}

#: The enum classes whose members a policy file may name without ``load_policy(enum=...)``.
ALLOWED_ENUMS: dict[str, str] = {
    "choicelfd.envs.domain.Action": "choicelfd.envs.domain",
    "choicelfd.tasks.minigrid.GridAction": "choicelfd.tasks.minigrid",
    "choicelfd.tasks.highway.DriveAction": "choicelfd.tasks.highway",
}

_TAGS = {"tuple", "set", "frozenset", "dict", "float"}
_USE_PICKLE = "share such a policy with pickle or joblib instead (files you trust only)"


class _Refused(ValueError):
    """A value the policy file cannot hold, or a file that breaks the format; ``where`` names it."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}" if where else message)


def _name_of(cls: type) -> str | None:
    """The allowed name of ``cls`` (exactly that class, not a subclass), or None."""
    for name, module in ALLOWED_CLASSES.items():
        if cls.__name__ == name.rpartition(".")[2] and _import(module, cls.__name__) is cls:
            return name
    return None


def _import(module: str, attr: str) -> Any:
    return getattr(importlib.import_module(module), attr, None)


def _enum_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


# -- encoding -------------------------------------------------------------------------------------


def _encode(value: Any, where: str) -> Any:
    """``value`` as the file's JSON (the module docstring's tags); refuse what it cannot hold."""
    if value is None or isinstance(value, (bool, np.bool_)):
        return None if value is None else bool(value)
    if isinstance(value, Enum):
        return {"enum": _enum_name(type(value)), "name": value.name}
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else {"float": repr(v)}
    if isinstance(value, str):
        return str(value)
    if isinstance(value, list):
        return [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, tuple):
        return {"tuple": [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]}
    if isinstance(value, (set, frozenset)):
        items = [_encode(v, f"{where} item") for v in value]
        tag = "frozenset" if isinstance(value, frozenset) else "set"
        return {tag: sorted(items, key=_dump)}
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {"dict": {k: _encode(v, f"{where}[{k!r}]") for k, v in value.items()}}
    if isinstance(value, BaseEstimator):
        name = _name_of(type(value))
        if name is None:
            raise _Refused(
                where,
                f"{type(value).__module__}.{type(value).__qualname__} is not one of the classes a "
                f"policy file may name (choicelfd's parts and {_sklearn_names()}); " + _USE_PICKLE,
            )
        params = value.get_params(deep=False)
        return {
            "estimator": name,
            "params": {k: _encode(v, f"{where}.{k}") for k, v in sorted(params.items())},
        }
    if isinstance(value, (np.random.Generator, np.random.RandomState)):
        raise _Refused(
            where, f"a {type(value).__name__} cannot be stored: give an integer seed instead"
        )
    raise _Refused(
        where,
        f"{type(value).__name__} values ({_short(value)}) cannot be stored in a policy file; "
        + _USE_PICKLE,
    )


def _sklearn_names() -> str:
    return ", ".join(n.partition(".")[2] for n in ALLOWED_CLASSES if n.startswith("sklearn."))


def _action_kind(actions: list[Hashable]) -> tuple[str, type | None]:
    """The ``kind`` of the actions and, for enum members, their class; refuse other actions."""
    types = {type(a) for a in actions}
    if all(isinstance(a, Enum) for a in actions) and len(types) == 1:
        return "enum", types.pop()
    if all(isinstance(a, (bool, np.bool_)) for a in actions):
        return "bool", None
    if all(isinstance(a, (int, np.integer)) and not isinstance(a, Enum) for a in actions):
        return "int", None
    if all(isinstance(a, (float, np.floating)) for a in actions):
        return "float", None
    if all(isinstance(a, str) and not isinstance(a, Enum) for a in actions):
        return "str", None
    names = ", ".join(sorted({t.__name__ for t in types}))
    raise _Refused(
        "",
        f"the policy's actions are of type {names}: a policy file stores actions that are all "
        "str, all int, all float, all bool or all members of one enum; " + _USE_PICKLE,
    )


def _encode_action(a: Hashable, kind: str) -> Any:
    if kind == "enum":
        return a.name  # type: ignore[attr-defined]
    return {"str": str, "int": int, "float": float, "bool": bool}[kind](a)


# -- decoding -------------------------------------------------------------------------------------


class _Decoder:
    """The file's JSON back into values; enum classes from the allowed list or ``enum``."""

    def __init__(self, enum: type[Enum] | None) -> None:
        self.enum = enum

    def enum_class(self, name: Any, where: str) -> type[Enum]:
        if type(name) is not str:
            raise _Refused(where, f"the enum class is {_short(name)}, expected its name")
        if self.enum is not None and _enum_name(self.enum) == name:
            return self.enum
        if name in ALLOWED_ENUMS:
            cls = _import(ALLOWED_ENUMS[name], name.rpartition(".")[2])
            if isinstance(cls, type) and issubclass(cls, Enum):
                return cls
        given = "" if self.enum is None else f" (enum={_enum_name(self.enum)} was given)"
        raise _Refused(
            where,
            f"the actions are members of {name}, which a policy file does not import by itself"
            f"{given}: pass that class, load_policy(path, enum={name.rpartition('.')[2]})",
        )

    def member(self, cls: type[Enum], name: Any, where: str) -> Enum:
        if type(name) is not str or name not in cls.__members__:
            raise _Refused(where, f"{_short(name)} is not a member of {_enum_name(cls)}")
        return cls[name]

    def value(self, obj: Any, where: str) -> Any:
        if obj is None or type(obj) in (bool, int, str):
            return obj
        if type(obj) is float:
            return obj
        if type(obj) is list:
            return [self.value(v, f"{where}[{i}]") for i, v in enumerate(obj)]
        if type(obj) is not dict:
            raise _Refused(where, f"{_short(obj)} is not a value a policy file holds")
        keys = set(obj)
        if keys == {"estimator", "params"}:
            return self.estimator(obj, where)
        if keys == {"enum", "name"}:
            return self.member(self.enum_class(obj["enum"], where), obj["name"], where)
        if len(keys) == 1 and keys <= _TAGS:
            (tag,) = keys
            inner = obj[tag]
            if tag == "float":
                if inner not in ("inf", "-inf", "nan"):
                    raise _Refused(where, f"float {_short(inner)} is not 'inf', '-inf' or 'nan'")
                return float(inner)
            if tag == "dict":
                if type(inner) is not dict:
                    raise _Refused(where, f"dict {_short(inner)} is not an object")
                return {k: self.value(v, f"{where}[{k!r}]") for k, v in inner.items()}
            if type(inner) is not list:
                raise _Refused(where, f"{tag} {_short(inner)} is not a list")
            items = [self.value(v, f"{where}[{i}]") for i, v in enumerate(inner)]
            try:
                return {"tuple": tuple, "set": set, "frozenset": frozenset}[tag](items)
            except TypeError:
                raise _Refused(where, f"{tag} of unhashable items") from None
        raise _Refused(where, f"an object with keys {sorted(keys)!r} is not a value it holds")

    def estimator(self, obj: dict[str, Any], where: str) -> Any:
        name, params = obj["estimator"], obj["params"]
        if type(name) is not str or name not in ALLOWED_CLASSES:
            raise _Refused(
                where,
                f"class {_short(name)} is not one a policy file may name (allowed: "
                f"{', '.join(ALLOWED_CLASSES)}); a policy with another class is shared with "
                "pickle or joblib",
            )
        if type(params) is not dict:
            raise _Refused(where, f"params {_short(params)} is not an object")
        cls = _import(ALLOWED_CLASSES[name], name.rpartition(".")[2])
        kwargs = {k: self.value(v, f"{where}.{k}") for k, v in params.items()}
        _check_side_effects(kwargs, where)
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise _Refused(where, f"{name} refuses its parameters: {exc}") from None


def _check_side_effects(kwargs: dict[str, Any], where: str) -> None:
    """Refuse parameters that would make loading write files or start many processes."""
    if kwargs.get("memory") is not None:
        raise _Refused(
            f"{where}.memory", "must be null: loading a policy file writes no cache files"
        )
    jobs = kwargs.get("n_jobs")
    cores = os.cpu_count() or 1
    if jobs is not None and not (type(jobs) is int and 0 < abs(jobs) <= cores):
        raise _Refused(
            f"{where}.n_jobs",
            f"is {_short(jobs)}: loading a policy file starts at most one process per core "
            f"(null, or -{cores}..{cores} but 0)",
        )


# -- text ----------------------------------------------------------------------------------------


def _dump(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 20]}...({len(text)} characters)"


def _clip(text: str, limit: int = 300) -> str:
    return text if len(text) <= limit else f"{text[: limit - 30]}...({len(text)} characters)"
