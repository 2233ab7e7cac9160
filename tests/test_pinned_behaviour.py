"""The policy's parts decide as the policy did before they were parts.

``pinned_behaviour.json`` was recorded from the earlier, single-class ``ConfidencePolicy`` (string
switches for every variant): for each of the research study's methods and the policy's variants,
on two fixed data sets, the labels, thresholds, option classes and the decisions on a grid of
states (with and without a commitment), and the rows of a small Table I for the paper's method and
the library's. The same configurations built from parts must give the same numbers.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.base import clone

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
    paper_policy,
)
from choicelfd.datasets import make_random_band
from choicelfd.experiments.research import METHODS
from choicelfd.experiments.table1 import Table1Config, run_table1

PINNED = json.loads((Path(__file__).with_name("pinned_behaviour.json")).read_text())
SIDES = ("L", "R")


def _r(v: float, digits: int = 6) -> Any:
    v = float(v)
    return str(v) if not np.isfinite(v) else float(f"{v:.{digits}g}")


def _datasets() -> dict[str, tuple[np.ndarray, list[str]]]:
    rng = np.random.default_rng(20081)
    X1, y1 = make_random_band(60, 90, random_state=rng)[:2]
    X2 = rng.normal(size=(150, 2)) * [300.0, 150.0] + [800.0, 0.0]
    y2 = np.where(X2[:, 0] > 900, "F", np.where(X2[:, 1] > 0, "L", "R")).astype(object)
    mixed = rng.random(150) < 0.2
    y2[mixed] = rng.choice(["L", "R"], mixed.sum())
    return {"band": (np.asarray(X1), [str(a) for a in y1]), "mixed": (X2, [str(a) for a in y2])}


DATA = _datasets()


def _grid(X: np.ndarray, n: int = 9) -> np.ndarray:
    lo, hi = X.min(axis=0), X.max(axis=0)
    pad = 0.3 * (hi - lo)
    xs = np.linspace(lo[0] - pad[0], hi[0] + pad[0], n)
    ys = np.linspace(lo[1] - pad[1], hi[1] + pad[1], n)
    return np.array([[a, b] for a in xs for b in ys])


def _fingerprint(policy: ConfidencePolicy, X: np.ndarray) -> dict[str, Any]:
    out: dict[str, Any] = {
        "labels": list(policy.label_names_),
        "thresholds": [_r(t) for t in policy.thresholds_],
        "options": [
            [o.name, len(o.indices), [_r(w) for w in o.weights.values()]]
            for o in policy.option_classes_
        ],
        "misclassified": int(policy.misclassified_.sum()),
        "complete": bool(policy.is_complete_),
        "train_labels": "".join(str(int(k)) for k in policy.train_labels_),
    }
    G = _grid(X)
    res = policy.classify(G)
    out["classify"] = "".join(str(int(k)) for k in res.label)
    out["autonomous"] = "".join("1" if a else "0" for a in res.autonomous)
    out["confidence"] = [_r(c) for c in res.confidence]
    out["predict"] = "".join(str(a) for a in policy.predict(G))
    rng = np.random.default_rng(0)
    acts, labels, reasons = [], [], []
    for s in G:
        for c in (None, "L", "R"):
            d = policy.decide(s, commitment=c, rng=rng)
            acts.append(str(d.action))
            labels.append(d.label + "," + "".join(sorted(map(str, d.choices))))
            reasons.append(d.reason[0])
    out["actions"] = "".join(acts)
    out["decision_labels"] = " ".join(labels)
    out["reasons"] = "".join(reasons)
    return out


def _study(params: tuple[tuple[str, Any], ...], **extra: Any) -> ConfidencePolicy:
    """A research method as Table1Config builds it, with string actions binding."""
    policy = paper_policy(commitment__actions=SIDES)
    policy.set_params(**{k: clone(v) if hasattr(v, "get_params") else v for k, v in params})
    return policy.set_params(**extra)


CONFIGS: dict[str, Callable[[], ConfidencePolicy]] = {
    **{f"study:{m}": (lambda p=p: _study(p)) for m, p in METHODS.items()},
    "study-CE:literal": lambda: _study((), options=None),
    "study-CE:split": lambda: _study(METHODS["split"], options=None),
    "default": lambda: ConfidencePolicy(),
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
}


def _legacy(policy: ConfidencePolicy) -> ConfidencePolicy:
    """The policy on raw features, with the mixtures where no classifier is given.

    The pins were recorded before the defaults scaled features, chose the classifier, took
    the between-trial novelty radius, confirmed option classes beyond the local test and set
    the thresholds out of sample at a stated risk (the pins hold the paper's in-sample rule).
    """
    policy.set_params(scale=None, novelty_quantile=None, thresholds=PaperThresholds())
    if isinstance(policy.options, InseparableOptions):
        options = clone(policy.options).set_params(confirm=None, refute=False)
        policy.set_params(options=options)
    if isinstance(policy.classifier, str):
        policy.set_params(classifier=None)
    return policy


def _narrowed(policy: ConfidencePolicy, pinned: str) -> str:
    """The pinned decision labels with the choices the commitment leaves open.

    The pins were recorded when ``Decision.choices`` named the whole option class; it now
    names what the committed robot may take (the same label, the commitment's share of it).
    """
    out = []
    commitments = [None, "L", "R"] * (len(pinned.split(" ")) // 3)
    for entry, c in zip(pinned.split(" "), commitments, strict=True):
        label, acts = entry.rsplit(",", 1)
        choices = frozenset(acts)
        if policy.commitment is not None and len(choices) > 1:
            keep, among = policy.commitment.honour(c, choices)
            choices = (
                frozenset([keep])
                if keep is not None
                else (choices & frozenset(among or ())) or choices
            )
        out.append(label + "," + "".join(sorted(choices)))
    return " ".join(out)


@pytest.mark.parametrize("key", sorted(PINNED["policies"]))
def test_policy_built_from_parts_decides_as_pinned(key: str) -> None:
    data, name = key.split("|", 1)
    X, y = DATA[data]
    policy = _legacy(CONFIGS[name]()).set_params(random_state=3).fit(X, y)
    got = _fingerprint(policy, X)
    want = PINNED["policies"][key]
    for field in want:
        if field in ("thresholds", "confidence"):
            assert got[field] == pytest.approx(want[field], rel=1e-4, abs=1e-9), field
        elif field == "options":
            assert [o[:2] for o in got[field]] == [o[:2] for o in want[field]]
            for a, b in zip(got[field], want[field], strict=True):
                assert a[2] == pytest.approx(b[2], rel=1e-6)
        elif field == "decision_labels":
            assert got[field] == _narrowed(policy, want[field]), field
        else:
            assert got[field] == want[field], field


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
        assert [_r(t) for t in e.policy.thresholds_] == pytest.approx(want["thresholds"], rel=1e-4)
