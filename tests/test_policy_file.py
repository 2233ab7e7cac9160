"""The choicelfd-policy file: a fitted policy saved without pickle and rebuilt, checked, on load."""

from __future__ import annotations

import hashlib
import json
import os
import sys
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError
from sklearn.neighbors import KNeighborsClassifier

from choicelfd import ConfidencePolicy, NoReverse, load_policy, paper_policy, save_policy
from choicelfd.datasets import make_random_band
from choicelfd.envs import Action

X, Y, _ = make_random_band(60, 90, random_state=0)
STATES = np.random.default_rng(1).uniform(-2, 12, (40, 2))

MAKERS = {
    "CE": lambda: paper_policy(options=None, random_state=0),
    "paper": lambda: paper_policy(random_state=0),
    "default": lambda: ConfidencePolicy(random_state=0),
    "no-novelty": lambda: ConfidencePolicy(distance_multiplier=None, random_state=2),
}


def _decisions(policy: ConfidencePolicy, states: np.ndarray, commitments=(None, "L", "R")) -> list:
    rng = np.random.default_rng(0)
    out = []
    for s in states:
        for c in commitments:
            d = policy.decide(s, commitment=c, rng=rng)
            out.append((d.action, d.label, d.reason, d.choices, d.autonomous, d.confidence))
    return out


def _sign(obj: dict[str, Any]) -> str:
    """The file text of ``obj`` signed by the module docstring's rule."""
    body = {k: v for k, v in obj.items() if k != "sha256"}
    dump = json.dumps(body, sort_keys=True, separators=(",", ":"))
    signed = {**body, "sha256": hashlib.sha256(dump.encode()).hexdigest()}
    return json.dumps(signed, sort_keys=True, separators=(",", ":")) + "\n"


@pytest.fixture(scope="module")
def fitted() -> dict[str, ConfidencePolicy]:
    return {name: make().fit(X, Y) for name, make in MAKERS.items()}


@pytest.fixture(scope="module")
def saved(fitted, tmp_path_factory) -> Path:
    return save_policy(fitted["paper"], tmp_path_factory.mktemp("saved") / "paper.json")


@pytest.mark.parametrize("name", list(MAKERS))
def test_round_trip_decides_identically(fitted, name: str, tmp_path: Path) -> None:
    policy = fitted[name]
    stream = policy.choice_rng_.bit_generator.state
    again = load_policy(save_policy(policy, tmp_path / "p.json"))
    assert policy.choice_rng_.bit_generator.state == stream  # saving draws nothing from it
    assert type(again) is ConfidencePolicy
    assert again.get_params(deep=True).keys() == policy.get_params(deep=True).keys()
    assert repr(again) == repr(policy)
    assert again.label_names_ == policy.label_names_
    np.testing.assert_array_equal(again.classes_, policy.classes_)
    np.testing.assert_array_equal(again.thresholds_, policy.thresholds_)
    assert [repr(o) for o in again.option_classes_] == [repr(o) for o in policy.option_classes_]
    assert (name == "CE") == (not policy.option_classes_)
    assert (name == "no-novelty") == (again.novelty_ is None)
    assert _decisions(again, STATES) == _decisions(policy, STATES)
    np.testing.assert_array_equal(again.predict_proba(STATES), policy.predict_proba(STATES))
    # the policy's own stream of choices continues where the saved one's stood
    inside = X[X[:, 0] > 7][:30]
    assert [again.decide(s).action for s in inside] == [policy.decide(s).action for s in inside]


def test_the_file_is_documented_json(saved: Path) -> None:
    text = saved.read_text()
    assert text.endswith("\n") and text.count("\n") == 1 and text.isascii()
    obj = json.loads(text)
    assert obj["format"] == "choicelfd-policy" and obj["version"] == 1
    assert obj["policy"]["estimator"] == "choicelfd.ConfidencePolicy"
    assert obj["policy"]["params"]["options"]["estimator"] == "choicelfd.Algorithm1Options"
    assert obj["data"]["kind"] == "str" and obj["data"]["classes"] == ["F", "L", "R"]
    assert len(obj["data"]["y"]) == len(X) and obj["fingerprint"]["label_names"][-1] == "O-LR"
    assert _sign(obj) == text  # the documented rule gives the file's own bytes


def test_action_types_and_feature_names_are_kept(tmp_path: Path) -> None:
    codes = {"F": 1, "L": 2, "R": 3}
    y_int = np.array([codes[a] for a in Y])
    again = load_policy(save_policy(ConfidencePolicy(random_state=0).fit(X, y_int), tmp_path / "i"))
    assert again.classes_.dtype.kind == "i" and type(again.decide(X[-1]).action) is int
    members = {"F": Action.F, "L": Action.L, "R": Action.R}
    console = ConfidencePolicy(commitment=NoReverse(actions=(Action.L, Action.R)), random_state=3)
    console.fit(X, [members[a] for a in Y])
    again = load_policy(save_policy(console, tmp_path / "e"))
    assert again.commitment.actions == (Action.L, Action.R)
    assert all(isinstance(a, Action) for a in again.classes_)
    states = STATES[:10]
    assert _decisions(again, states, (None, Action.L)) == _decisions(
        console, states, (None, Action.L)
    )
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame(X, columns=["ahead", "side"])
    again = load_policy(save_policy(ConfidencePolicy(random_state=0).fit(df, Y), tmp_path / "d"))
    assert again.feature_names_in_.tolist() == ["ahead", "side"]
    with pytest.raises(ValueError, match="feature names should match"):
        again.predict(df.rename(columns={"side": "lateral"}))


class Move(Enum):
    AHEAD = "a"
    TURN = "t"


def test_actions_of_an_enum_of_ones_own_need_the_class(tmp_path: Path) -> None:
    y = [Move.AHEAD if a == "F" else Move.TURN for a in Y]
    path = save_policy(ConfidencePolicy(random_state=0).fit(X, y), tmp_path / "m.json")
    with pytest.raises(ValueError, match=r"members of .*Move.*load_policy\(path, enum=Move\)"):
        load_policy(path)
    assert load_policy(path, enum=Move).decide([1.0, 5.0]).action is Move.AHEAD


def test_an_allowed_scikit_learn_classifier(tmp_path: Path) -> None:
    policy = ConfidencePolicy(classifier=KNeighborsClassifier(7), random_state=0).fit(X, Y)
    again = load_policy(save_policy(policy, tmp_path / "k.json"))
    assert isinstance(again.classifier, KNeighborsClassifier) and again.classifier.n_neighbors == 7
    assert _decisions(again, STATES[:10]) == _decisions(policy, STATES[:10])


# -- what save refuses ------------------------------------------------------------------------


class MyClassifier(ClassifierMixin, BaseEstimator):
    def fit(self, X, y):
        self._knn = KNeighborsClassifier(3).fit(X, y)
        self.classes_ = self._knn.classes_
        return self

    def predict_proba(self, X):
        return self._knn.predict_proba(X)


def test_save_refuses_what_it_cannot_rebuild(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_text("precious")
    with pytest.raises(NotFittedError, match="not fitted yet"):
        save_policy(ConfidencePolicy(random_state=0), path)
    custom = ConfidencePolicy(classifier=MyClassifier(), random_state=0).fit(X, Y)
    with pytest.raises(
        ValueError, match=r"policy.classifier: .*MyClassifier is not one of .*pickle"
    ):
        save_policy(custom, path)
    with pytest.raises(ValueError, match="integer random_state, got random_state=None"):
        save_policy(ConfidencePolicy().fit(X, Y), path)
    changed = ConfidencePolicy(random_state=0).fit(X, Y).set_params(distance_multiplier=3.0)
    with pytest.raises(ValueError, match="changed after fit"):
        save_policy(changed, path)
    with pytest.raises(ValueError, match="actions are of type int, str"):
        save_policy(ConfidencePolicy(random_state=0).fit(X[:4], ["F", 1, "F", 1]), path)
    with pytest.raises(TypeError, match="policy must be a ConfidencePolicy"):
        save_policy(KNeighborsClassifier(), path)  # type: ignore[arg-type]
    with pytest.raises(IsADirectoryError):
        save_policy(ConfidencePolicy(random_state=0).fit(X, Y), tmp_path)
    assert path.read_text() == "precious" and sorted(os.listdir(tmp_path)) == ["p.json"]


def test_a_failed_write_keeps_the_old_file(fitted, tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "p.json"
    path.write_text("precious")

    def full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space"):
        save_policy(fitted["paper"], path)
    assert path.read_text() == "precious" and os.listdir(tmp_path) == ["p.json"]


# -- what load refuses ------------------------------------------------------------------------


def _raises(path: Path, match: str) -> None:
    with pytest.raises(ValueError, match=match) as info:
        load_policy(path)
    assert str(info.value).startswith(f"{path}: ")


def test_a_changed_byte_is_caught(saved: Path, tmp_path: Path) -> None:
    text = saved.read_text()
    bad = tmp_path / "bad.json"
    i = text.index('"X":[[') + 7  # a digit of the first state
    bad.write_text(text[:i] + ("1" if text[i] != "1" else "2") + text[i + 1 :])
    _raises(bad, "sha256 does not match its contents: the file was changed")
    bad.write_text(text[: len(text) // 2])
    _raises(bad, "not valid JSON")
    bad.write_bytes(b"\xff" + text.encode())
    _raises(bad, "not UTF-8")
    bad.write_text("[" * 100_000 + "]" * 100_000)
    _raises(bad, "nested too deeply|expected a JSON object")
    obj = json.loads(text)
    deep: Any = 0.5
    for _ in range(700):  # parses, but deeper than the rebuild's recursion may go
        deep = [deep]
    obj["policy"]["params"]["distance_multiplier"] = deep
    bad.write_text(_sign(obj))
    _raises(bad, "nested too deeply")
    bad.write_text('{"format":"choicelfd-policy","version":' + "9" * 5000 + "}")
    _raises(bad, "5000-digit integer is too long")
    _raises(tmp_path, "is a directory")
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "missing.json")


def test_a_resigned_edit_is_caught_by_the_fingerprint(saved: Path, tmp_path: Path) -> None:
    obj = json.loads(saved.read_text())
    obj["data"]["y"][5] = (obj["data"]["y"][5] + 1) % 3
    bad = tmp_path / "bad.json"
    bad.write_text(_sign(obj))
    _raises(bad, "does not match the file's fingerprint .*: the file was edited, or this")
    obj = json.loads(saved.read_text())
    obj["fingerprint"]["thresholds"][0] += 0.01
    obj["written_by"]["scikit-learn"] = "0.1"
    bad.write_text(_sign(obj))
    _raises(bad, r"thresholds_ .* it was written by .*'scikit-learn': '0.1'")


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda o: o.update(version=2), "format version 2 is not supported"),
        (lambda o: o.update(format="pickle"), "format is 'pickle'"),
        (lambda o: o.update(extra=1), "unknown field 'extra'"),
        (lambda o: o["data"].pop("y"), "data has no field 'y'"),
        (lambda o: o["data"]["y"].__setitem__(0, 7), r"data.y: expected indices"),
        (lambda o: o["data"]["X"][0].__setitem__(0, "1.0"), "data.X: expected"),
        (lambda o: o["data"].update(kind="enum", enum="os.Exit"), "members of os.Exit"),
        (
            lambda o: o["policy"]["params"].__setitem__("random_state", {"tuple": "x"}),
            "policy.random_state: tuple 'x' is not a list",
        ),
        (
            lambda o: o["policy"]["params"]["options"]["params"].__setitem__("bogus", 1),
            "Algorithm1Options refuses its parameters",
        ),
        (
            lambda o: o["policy"]["params"].__setitem__("distance_multiplier", -1.0),
            "cannot be fitted from the file: .*distance_multiplier",
        ),
    ],
)
def test_broken_rules_are_named(saved: Path, tmp_path: Path, edit, match: str) -> None:
    obj = json.loads(saved.read_text())
    edit(obj)
    bad = tmp_path / "bad.json"
    bad.write_text(_sign(obj))
    _raises(bad, match)


def test_an_unknown_class_is_refused_and_not_imported(saved: Path, tmp_path: Path) -> None:
    obj = json.loads(saved.read_text())
    obj["policy"]["params"]["classifier"] = {"estimator": "evil_module_xyz.Boom", "params": {}}
    bad = tmp_path / "bad.json"
    bad.write_text(_sign(obj))
    _raises(bad, r"policy.classifier: class 'evil_module_xyz.Boom' is not one .* pickle")
    assert "evil_module_xyz" not in sys.modules
    obj["policy"] = {"estimator": "sklearn.KNeighborsClassifier", "params": {}}
    bad.write_text(_sign(obj))
    _raises(bad, "the spec is not a choicelfd.ConfidencePolicy")


@pytest.mark.parametrize(
    ("classifier", "match"),
    [
        (
            {"estimator": "sklearn.Pipeline", "params": {"memory": "here", "steps": []}},
            r"policy.classifier.memory: must be null: loading a policy file writes no cache",
        ),
        (
            {"estimator": "sklearn.KNeighborsClassifier", "params": {"n_jobs": 10_000}},
            r"policy.classifier.n_jobs: is 10000: loading a policy file starts at most one",
        ),
    ],
)
def test_a_file_cannot_make_loading_write_or_spawn(saved, tmp_path, classifier, match) -> None:
    obj = json.loads(saved.read_text())
    cache = tmp_path / "cache"
    if "memory" in classifier["params"]:
        classifier["params"]["memory"] = str(cache)
    obj["policy"]["params"]["classifier"] = classifier
    bad = tmp_path / "bad.json"
    bad.write_text(_sign(obj))
    _raises(bad, match)
    assert not cache.exists()


def test_a_learners_corrections_are_kept(tmp_path: Path) -> None:
    # A policy whose option was refused by the teacher's corrections loads with the same refusal.
    Xb, yb, band = make_random_band(random_state=3)
    corrects: list[Any] = [None] * len(yb)
    for i in np.flatnonzero(band)[: int(0.3 * band.sum())]:
        corrects[i] = "R" if yb[i] == "L" else "L"  # the other sidestep, rejected
    told = ConfidencePolicy(classifier=None, random_state=0).fit(Xb, yb, corrects=corrects)
    plain = ConfidencePolicy(classifier=None, random_state=0).fit(Xb, yb)
    assert [o.actions for o in told.option_classes_] != [o.actions for o in plain.option_classes_]
    path = save_policy(told, tmp_path / "told.json")
    again = load_policy(path)
    assert [o.actions for o in again.option_classes_] == [o.actions for o in told.option_classes_]
    assert _decisions(again, STATES) == _decisions(told, STATES)
    # a file of a policy fitted without corrections holds no such field (older readers read it)
    assert "corrects" not in json.loads(save_policy(plain, tmp_path / "p.json").read_text())["data"]
    obj = json.loads(path.read_text())
    obj["data"]["corrects"][0] = 7  # no such action
    bad = tmp_path / "bad.json"
    bad.write_text(_sign(obj))
    with pytest.raises(ValueError, match=r"data\.corrects: expected indices into data\.classes"):
        load_policy(bad)


def _small_numbers_file(tmp_path: Path) -> Path:
    """A policy whose states are written with exponents (1.5e-05) and many digits."""
    policy = paper_policy(random_state=0).fit(X * 1e-5, Y)
    return save_policy(policy, tmp_path / "small.json")


def test_a_byte_that_makes_a_number_infinite_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = _small_numbers_file(tmp_path)
    text = path.read_text()
    i = text.index("e-", text.index('"X":[['))
    bad = tmp_path / "infinite.json"
    bad.write_text(text[: i + 1] + "9" + text[i + 2 :])  # 1.5e-05 -> 1.5e905: infinite
    with pytest.raises(ValueError) as err:
        load_policy(bad)
    assert str(err.value).startswith(f"{bad}: ") and "out of range for a float" in str(err.value)


def test_a_changed_digit_that_reads_back_as_the_same_float_is_refused(tmp_path: Path) -> None:
    import re

    path = _small_numbers_file(tmp_path)
    text = path.read_text()
    start = text.index('"X":[[')
    for m in re.finditer(r"-?\d\.\d{15,}(?:e-?\d+)?", text[start:]):
        number = m.group()
        mantissa, e, exponent = number.partition("e")
        for d in "0123456789":
            changed = mantissa[:-1] + d + e + exponent
            if changed != number and float(changed) == float(number):
                i = start + m.start()
                bad = tmp_path / "same-float.json"
                bad.write_text(text[:i] + changed + text[i + len(number) :])
                assert json.loads(bad.read_text()) == json.loads(text)  # the same values
                _raises(bad, "sha256 does not match its contents: the file was changed")
                return
    pytest.fail("no number in the file has a last digit that can change without its value")


def test_every_flipped_byte_is_refused_in_one_error_naming_the_file(tmp_path: Path) -> None:
    raw = _small_numbers_file(tmp_path).read_bytes()
    rng = np.random.default_rng(0)
    bad = tmp_path / "flipped.json"
    for i in rng.choice(len(raw), size=150, replace=False):
        flipped = bytearray(raw)
        flipped[i] ^= 1 << int(rng.integers(8))
        bad.write_bytes(bytes(flipped))
        with pytest.raises(ValueError) as err:
            load_policy(bad)
        assert str(err.value).startswith(f"{bad}: "), (int(i), str(err.value))
