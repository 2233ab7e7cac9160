"""The policy decides as recorded: the behaviour-level contract of every fast path.

``pinned_behaviour.json`` holds, for many configurations (the research study's methods, the
policy's variants, both threshold rules, the mixtures and a forest, with and without option
classes, in 2, 8 and 32 features), the fitted policy and its decisions on a set of states, as
the policy of main at 2a6e01d made them. Every later version must give:

- the same labels, option classes (names and sizes), training labels and misclassified points;
- on every state, the same classification (label, boundary, confident, novel) and the same
  decision for each commitment (label, the action set ``choices``, reason, autonomous);
- confidences, thresholds, distances and option weights equal to ``rtol=1e-9`` (``atol=1e-12``).

The action drawn inside an option class is random: it is not pinned draw for draw. Its
distribution is (:func:`test_option_draws_keep_their_distribution`): many draws at a few states,
against the counts recorded there, by a chi-squared test of homogeneity.

Run this file as a script with ``--record`` to write the reference anew (only when the contract
itself changes, with the reason in the commit).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.stats import chi2_contingency
from sklearn.base import clone
from sklearn.ensemble import RandomForestClassifier

from choicelfd import (
    Algorithm1Options,
    ClassifierAction,
    ConfidencePolicy,
    GMMClassifier,
    Hold,
    InseparableOptions,
    Keep,
    LocalPosterior,
    NearestDemonstrations,
    NeighbourShares,
    NoReverse,
    PaperThresholds,
    RiskThresholds,
    paper_policy,
)
from choicelfd.accel.cache import FitCache
from choicelfd.datasets import make_random_band
from choicelfd.experiments.research import METHODS
from choicelfd.experiments.table1 import Table1Config, run_table1

PINNED_FILE = Path(__file__).with_name("pinned_behaviour.json")
SIDES = ("L", "R")
RTOL, ATOL = 1e-9, 1e-12


# -- the data --


def _trials(n: int, per: int = 15) -> np.ndarray:
    """Each demonstration's trial: ``per`` consecutive demonstrations of a shuffled order."""
    return np.arange(n) // per


def _corrections(rng: np.random.Generator, y: list[str]) -> list[str | None]:
    """A tenth of the demonstrations correct another action than their own."""
    out: list[str | None] = []
    for a in y:
        if rng.random() < 0.1:
            out.append(str(rng.choice([b for b in "FLR" if b != a])))
        else:
            out.append(None)
    return out


def _shuffled(rng: np.random.Generator, X: np.ndarray, y: Any) -> tuple[np.ndarray, list[str]]:
    order = rng.permutation(len(X))
    return np.asarray(X, dtype=np.float64)[order], [str(a) for a in np.asarray(y)[order]]


Dataset = dict[str, Any]


def _datasets() -> dict[str, Dataset]:
    """The demonstrations: (X, y, groups, corrects) by name."""
    rng = np.random.default_rng(20081)
    out: dict[str, Dataset] = {}
    X, y = _shuffled(rng, *make_random_band(60, 90, random_state=rng)[:2])
    out["band"] = {"X": X, "y": y, "groups": _trials(len(X)), "corrects": _corrections(rng, y)}
    X2 = rng.normal(size=(150, 2)) * [300.0, 150.0] + [800.0, 0.0]
    y2 = np.where(X2[:, 0] > 900, "F", np.where(X2[:, 1] > 0, "L", "R")).astype(object)
    mixed = rng.random(150) < 0.2
    y2[mixed] = rng.choice(["L", "R"], mixed.sum())
    out["mixed"] = {"X": X2, "y": [str(a) for a in y2], "groups": None, "corrects": None}
    # Discrete states (grid cells and a heading): the classifier "auto" takes a forest there,
    # and equal distances abound.
    cells = np.column_stack(
        [rng.integers(0, 6, 240), rng.integers(0, 6, 240), rng.integers(0, 4, 240)]
    )
    yc = np.where(
        cells[:, 0] < 2, "F", np.where(cells[:, 2] == 1, "L", rng.choice(["L", "R"], 240))
    )
    out["cells"] = {
        "X": cells.astype(np.float64),
        "y": [str(a) for a in yc],
        "groups": _trials(240, 20),
        "corrects": None,
    }
    # The band in more features: its two, then noise of a tenth of their spread.
    for d in (8, 32):
        Xb, yb = _shuffled(rng, *make_random_band(90, 120, random_state=rng)[:2])
        noise = rng.normal(scale=0.3, size=(len(Xb), d - 2))
        out[f"band{d}"] = {
            "X": np.hstack([Xb, noise]),
            "y": yb,
            "groups": _trials(len(Xb)),
            "corrects": _corrections(rng, yb),
        }
    return out


DATA = _datasets()


def _states(X: np.ndarray) -> np.ndarray:
    """Where the policy is asked: a padded grid (2-D) or states near and far from the data,
    and a few demonstrated states themselves."""
    rng = np.random.default_rng(7)
    lo, hi = X.min(axis=0), X.max(axis=0)
    if X.shape[1] == 2:
        pad = 0.3 * (hi - lo)
        xs = np.linspace(lo[0] - pad[0], hi[0] + pad[0], 7)
        ys = np.linspace(lo[1] - pad[1], hi[1] + pad[1], 7)
        around = np.array([[a, b] for a in xs for b in ys])
    else:
        spread = X.std(axis=0)
        near = X[rng.integers(0, len(X), 30)] + rng.normal(size=(30, X.shape[1])) * 0.2 * spread
        far = X.mean(axis=0) + rng.normal(size=(8, X.shape[1])) * 6 * spread
        around = np.vstack([near, far])
    return np.vstack([around, X[rng.integers(0, len(X), 6)]])


# -- the configurations --


def _study(params: tuple[tuple[str, Any], ...], **extra: Any) -> ConfidencePolicy:
    """A research method as Table1Config builds it, with string actions binding."""
    policy = paper_policy(commitment__actions=SIDES)
    policy.set_params(**{k: clone(v) if hasattr(v, "get_params") else v for k, v in params})
    return policy.set_params(**extra)


def _forest(**params: Any) -> ConfidencePolicy:
    return ConfidencePolicy(classifier=RandomForestClassifier(n_estimators=20), **params)


CONFIGS: dict[str, Callable[[], ConfidencePolicy]] = {
    **{f"study:{m}": (lambda p=p: _study(p)) for m, p in METHODS.items()},
    "study-CE:literal": lambda: _study((), options=None),
    "study-CE:split": lambda: _study(METHODS["split"], options=None),
    "paper": lambda: paper_policy(),
    "paper:risk": lambda: paper_policy(thresholds=RiskThresholds()),
    "default": lambda: ConfidencePolicy(),
    "default:paper-thresholds": lambda: ConfidencePolicy(thresholds=PaperThresholds()),
    "default:risk-0.2": lambda: ConfidencePolicy(thresholds=RiskThresholds(0.2, folds=3)),
    "default:no-options": lambda: ConfidencePolicy(options=None),
    "default:mixtures": lambda: ConfidencePolicy(classifier=None),
    "default:keep": lambda: ConfidencePolicy(commitment=Keep(SIDES)),
    "default:hold": lambda: ConfidencePolicy(commitment=Hold(SIDES)),
    "default:free": lambda: ConfidencePolicy(commitment=None),
    "default:all-bind": lambda: ConfidencePolicy(commitment=NoReverse()),
    "default:local": lambda: ConfidencePolicy(choice=LocalPosterior()),
    "novel-classifier-no-options": lambda: ConfidencePolicy(
        novel=ClassifierAction(options_in_novel_states=False)
    ),
    "component-both-2": lambda: ConfidencePolicy(
        options=Algorithm1Options(members="both", passes=2),
        classifier=GMMClassifier(confidence="component"),
    ),
    "no-distance": lambda: ConfidencePolicy(distance_multiplier=None),
    "literal-grow": lambda: _study((("options__growth", True),)),
    "insep-min5-k3": lambda: ConfidencePolicy(
        options=InseparableOptions(6, min_size=5, scale=2.5),
        choice=NeighbourShares(6),
        novel=NearestDemonstrations(6),
        classifier=GMMClassifier(2),
    ),
    "forest": lambda: _forest(),
    "forest:no-options": lambda: _forest(options=None),
    "forest:paper-thresholds": lambda: _forest(thresholds=PaperThresholds()),
    "forest:paper": lambda: paper_policy(classifier=RandomForestClassifier(n_estimators=20)),
}

#: The data sets each configuration is fitted on.
FEATURES = (
    "default",
    "default:no-options",
    "default:mixtures",
    "paper",
    "forest",
    "forest:no-options",
    "study:library, choice finder",
)
CELLS = ("default", "default:no-options", "paper", "study:library", "forest:paper")


def _cases() -> list[str]:
    cases = [f"band|{name}" for name in CONFIGS]
    cases += [f"mixed|{name}" for name in CONFIGS if not name.startswith("study:")]
    cases += [f"mixed|study:{m}" for m in ("literal", "split", "library", "inseparable")]
    cases += [f"band{d}|{name}" for d in (8, 32) for name in FEATURES]
    cases += [f"cells|{name}" for name in CELLS]
    return cases


CASES = _cases()


def _fit(
    key: str, cache: FitCache | None = None, upto: int | None = None, **params: Any
) -> ConfidencePolicy:
    data, name = key.split("|", 1)
    d = DATA[data]
    n = len(d["y"]) if upto is None else upto
    groups = None if d["groups"] is None else d["groups"][:n]
    corrects = None if d["corrects"] is None else d["corrects"][:n]
    policy = CONFIGS[name]().set_params(random_state=3, **params)
    return policy.fit(d["X"][:n], d["y"][:n], groups=groups, corrects=corrects, fit_cache=cache)


# -- the fingerprint --


def _num(v: float) -> float | str:
    """A float as the file keeps it: 13 significant digits (far inside the tolerance)."""
    v = float(v)
    return float(f"{v:.13g}") if np.isfinite(v) else str(v)


def _nums(values: Any) -> list[float | str]:
    return [_num(v) for v in np.asarray(values, dtype=np.float64).ravel()]


def _commitments(policy: ConfidencePolicy) -> tuple[str | None, ...]:
    return (None, "L") if "L" in policy.classes_.tolist() else (None,)


def fingerprint(policy: ConfidencePolicy, X: np.ndarray) -> dict[str, Any]:
    """What the contract compares, from the public API alone."""
    out: dict[str, Any] = {
        "labels": list(policy.label_names_),
        "thresholds": _nums(policy.thresholds_),
        "options": [[o.name, len(o.indices)] for o in policy.option_classes_],
        "option_weights": [_nums(list(o.weights.values())) for o in policy.option_classes_],
        "train_labels": "".join(f"{int(k)}," for k in policy.train_labels_),
        "misclassified": "".join("1" if m else "0" for m in policy.misclassified_),
    }
    states = _states(X)
    res = policy.classify(states)
    out["classify"] = {
        "label": [int(k) for k in res.label],
        "boundary": [int(b) for b in res.boundary],
        "confident": "".join("1" if c else "0" for c in res.confident),
        "novel": "".join("1" if c else "0" for c in res.novel),
        "confidence": _nums(res.confidence),
        "threshold": _nums(res.threshold),
        "distance": _nums(res.distance),
    }
    decided: dict[str, list[Any]] = {
        "confidence": [],
        "threshold": [],
        "distance": [],
        "boundary": [],
        "decisions": [],
    }
    rng = np.random.default_rng(0)
    for s in states:
        for i, c in enumerate(_commitments(policy)):
            d = policy.decide(s, commitment=c, rng=rng)
            assert d.action in d.choices
            if i == 0:
                decided["confidence"].append(_num(d.confidence))
                decided["threshold"].append(_num(d.threshold))
                decided["distance"].append(_num(d.distance))
                decided["boundary"].append(int(d.boundary))
            choices = "".join(sorted(map(str, d.choices)))
            decided["decisions"].append(
                f"{d.label},{choices},{d.reason},{'a' if d.autonomous else 'h'}"
            )
    out["decide"] = decided
    return out


def _close(got: list[Any], want: list[Any], what: str) -> None:
    assert len(got) == len(want), what
    g = np.array([float(v) for v in got])
    w = np.array([float(v) for v in want])
    np.testing.assert_allclose(g, w, rtol=RTOL, atol=ATOL, err_msg=what)


def assert_same_behaviour(got: dict[str, Any], want: dict[str, Any]) -> None:
    """The contract: discrete fields equal, floats equal to ``rtol=1e-9``."""
    for field in ("labels", "options", "train_labels", "misclassified"):
        assert got[field] == want[field], field
    _close(got["thresholds"], want["thresholds"], "thresholds")
    for a, b in zip(got["option_weights"], want["option_weights"], strict=True):
        _close(a, b, "option weights")
    for field in ("label", "boundary", "confident", "novel"):
        assert got["classify"][field] == want["classify"][field], f"classify {field}"
    for field in ("confidence", "threshold", "distance"):
        _close(got["classify"][field], want["classify"][field], f"classify {field}")
    for field in ("confidence", "threshold", "distance"):
        _close(got["decide"][field], want["decide"][field], f"decide {field}")
    assert got["decide"]["boundary"] == want["decide"]["boundary"], "decide boundary"
    gd, wd = got["decide"]["decisions"], want["decide"]["decisions"]
    assert len(gd) == len(wd)
    diff = [(i, a, b) for i, (a, b) in enumerate(zip(gd, wd, strict=True)) if a != b]
    assert not diff, f"decisions differ at {len(diff)} of {len(wd)}: {diff[:5]}"


# -- the draws --

#: The cases whose option draws are tested by distribution: each choice rule, a commitment that
#: narrows the draw, the novel-state rule by neighbours.
DRAW_CASES = (
    "band|paper",
    "band|default",
    "band|default:local",
    "band|default:free",
    "mixed|default",
    "band8|default",
)
DRAWS = 3000


def _draw_states(policy: ConfidencePolicy, X: np.ndarray) -> list[tuple[int, str | None]]:
    """Up to three (state, commitment) of the contract's states where the robot chooses."""
    found = []
    states = _states(X)
    for i, s in enumerate(states):
        for c in _commitments(policy):
            d = policy.decide(s, commitment=c, rng=np.random.default_rng(0))
            if len(d.choices) > 1 and len(found) < 3:
                found.append((i, c))
    return found


def draw_counts(policy: ConfidencePolicy, X: np.ndarray, seed: int) -> list[dict[str, Any]]:
    """Counts of each action over many decisions at the chosen states."""
    out = []
    states = _states(X)
    for i, c in _draw_states(policy, X):
        rng = np.random.default_rng(seed + i)
        counts: dict[str, int] = {}
        for _ in range(DRAWS):
            a = str(policy.decide(states[i], commitment=c, rng=rng).action)
            counts[a] = counts.get(a, 0) + 1
        out.append({"state": i, "commitment": c, "counts": counts})
    return out


# -- recording and tests --


def record() -> dict[str, Any]:
    policies = {}
    for key in CASES:
        policies[key] = fingerprint(_fit(key), DATA[key.split("|")[0]]["X"])
    draws = {}
    for key in DRAW_CASES:
        draws[key] = draw_counts(_fit(key), DATA[key.split("|")[0]]["X"], seed=1000)
    old = json.loads(PINNED_FILE.read_text()) if PINNED_FILE.exists() else {}
    return {"policies": policies, "draws": draws, "table1": old.get("table1", {})}


def _pinned() -> dict[str, Any]:
    return json.loads(PINNED_FILE.read_text())


PINNED = _pinned() if PINNED_FILE.exists() else {"policies": {}, "draws": {}, "table1": {}}


@pytest.mark.parametrize("key", CASES)
def test_policy_decides_as_pinned(key: str) -> None:
    got = fingerprint(_fit(key), DATA[key.split("|")[0]]["X"])
    assert_same_behaviour(got, PINNED["policies"][key])


#: The cases every neighbour route is checked on (the cubes where they apply: at most three
#: features, and a novelty test).
ROUTE_CASES = (
    "band|default",
    "band|paper",
    "band|study:split",
    "band|forest",
    "band|no-distance",
    "mixed|default:local",
    "band8|default",
    "band32|paper",
    "cells|default",
    "cells|paper",
)


def _routes() -> list[tuple[str, str]]:
    out = []
    for key in ROUTE_CASES:
        d = DATA[key.split("|")[0]]["X"].shape[1]
        for algorithm in ("brute", "kd_tree", "pca_tree", "cubes"):
            if algorithm != "cubes" or (d <= 3 and not key.endswith("no-distance")):
                out.append((key, algorithm))
    return out


@pytest.mark.parametrize(("key", "algorithm"), _routes())
def test_every_neighbour_route_decides_as_pinned(key: str, algorithm: str) -> None:
    policy = _fit(key, neighbour_algorithm=algorithm)
    index = policy.neighbourhood_.index
    assert (index.algorithm_, index.batch_algorithm_) == (
        "kd_tree" if algorithm == "pca_tree" else algorithm,
        algorithm,
    )
    got = fingerprint(policy, DATA[key.split("|")[0]]["X"])
    assert_same_behaviour(got, PINNED["policies"][key])


@pytest.mark.parametrize(
    "key", ["band|default", "band|paper", "band|forest", "band8|default", "cells|default"]
)
def test_a_retrained_policy_decides_as_a_cold_fit(key: str) -> None:
    """Retrained after each of the last demonstrations through one fit cache, as a learner
    retrains: the cold fit's behaviour."""
    n = len(DATA[key.split("|")[0]]["y"])
    cache = FitCache()
    for upto in range(n - 4, n + 1):
        policy = _fit(key, cache=cache, upto=upto)
    assert_same_behaviour(
        fingerprint(policy, DATA[key.split("|")[0]]["X"]), PINNED["policies"][key]
    )


@pytest.mark.parametrize("key", DRAW_CASES)
def test_option_draws_keep_their_distribution(key: str) -> None:
    """Many draws at a state where the robot chooses follow the recorded distribution
    (chi-squared test of homogeneity against the recorded counts, another stream)."""
    got = draw_counts(_fit(key), DATA[key.split("|")[0]]["X"], seed=2000)
    want = PINNED["draws"][key]
    assert [(g["state"], g["commitment"]) for g in got] == [
        (w["state"], w["commitment"]) for w in want
    ]
    assert want, "the case should have states where the robot chooses"
    for g, w in zip(got, want, strict=True):
        actions = sorted(set(g["counts"]) | set(w["counts"]))
        table = np.array([[c.get(a, 0) for a in actions] for c in (g["counts"], w["counts"])])
        if len(actions) < 2:
            assert g["counts"] == w["counts"]
            continue
        p = chi2_contingency(table)[1]
        assert p > 1e-3, (key, g, w)


@pytest.mark.parametrize("method", ["paper", "library"])
def test_small_table1_rows_are_as_pinned(method: str) -> None:
    library = ConfidencePolicy().get_params(deep=False)
    library["options"] = clone(library["options"]).set_params(confirm=None, refute=False)
    library["thresholds"] = PaperThresholds()  # the rule of the time of the pins
    parts = (
        ()
        if method == "paper"
        else tuple((k, library[k]) for k in ("options", "choice", "novel", "thresholds"))
    )
    config = Table1Config(
        seed=0, evaluations=2, trials=8, closed_loop_episodes=3, policy_params=parts
    )
    result = run_table1(config, jobs=1, progress=False)
    for e, want in zip(result.evaluations, PINNED["table1"][method], strict=True):
        row = e.row()
        for k in ("total", "ce", "cd", "or", "order", "option_classes", "closed_loop"):
            assert row[k] == want[k], k
        for k in ("complete", "behavioural_complete", "misclassified", "demos_per_trial"):
            assert row[k] == want[k], k
        for k in ("final_autonomy", "final_wrong", "closed_loop_success"):
            assert row[k] == pytest.approx(want[k], rel=1e-5), k
        thresholds = [float(t) for t in e.policy.thresholds_]
        assert thresholds == pytest.approx(want["thresholds"], rel=1e-4)


if __name__ == "__main__":
    if "--record" in sys.argv:
        PINNED_FILE.write_text(json.dumps(record(), sort_keys=True) + "\n")
        print(f"wrote {PINNED_FILE}")
