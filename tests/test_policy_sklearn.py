"""ConfidencePolicy as a scikit-learn classifier, its input checks, and unit-free results."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import cross_val_score

from choicelfd import ConfidencePolicy, Decision, GMMClassifier, PaperThresholds, paper_policy
from choicelfd.datasets import make_random_band
from choicelfd.options import option_name
from choicelfd.teachers import record_library

X_BAND, Y_BAND, _ = make_random_band(150, 300, random_state=0)
CODES = {"F": 1, "L": 2, "R": 3}
Y_INT = np.array([CODES[a] for a in Y_BAND])


@pytest.fixture(scope="module")
def int_policy() -> ConfidencePolicy:
    # the paper's in-sample thresholds, under which these labels and scores were pinned
    policy = ConfidencePolicy(
        classifier=None, scale=None, thresholds=PaperThresholds(), random_state=0
    )
    return policy.fit(X_BAND, Y_INT)


def test_score_is_the_accuracy_of_predict(int_policy: ConfidencePolicy) -> None:
    expected = float(np.mean(int_policy.predict(X_BAND) == Y_INT))
    assert int_policy.score(X_BAND, Y_INT) == pytest.approx(expected)
    assert 0.6 < expected < 0.75  # the band's coin flips cannot be predicted


def test_cross_val_score_fits_a_clone_per_fold() -> None:
    policy = ConfidencePolicy(random_state=0)
    scores = cross_val_score(policy, X_BAND, Y_INT, cv=3)
    assert scores.shape == (3,) and np.all((scores > 0.5) & (scores < 0.8))
    assert not hasattr(policy, "classes_")  # the given policy was not fitted


def test_integer_labels_stay_integers(int_policy: ConfidencePolicy) -> None:
    assert int_policy.classes_.dtype.kind == "i"
    assert int_policy.classes_.tolist() == [1, 2, 3]
    pred = int_policy.predict(X_BAND[:5])
    assert pred.dtype.kind == "i" and set(pred.tolist()) <= {1, 2, 3}
    assert int_policy.label_names_ == ["1", "2", "3", "O-{2,3}"]
    action = int_policy.decide(X_BAND[-1]).action
    assert type(action) is int


def test_option_names_read_unambiguously() -> None:
    assert option_name([1, 2]) == "O-{1,2}"
    assert option_name([12, 3]) != option_name([1, 23])
    assert option_name(["L", "R"]) == "O-LR"
    assert option_name(["F", "L"]) == "O-FL"
    assert option_name(["left", "right"]) == "O-left|right"


def test_predict_proba_spreads_an_option_over_its_actions(int_policy: ConfidencePolicy) -> None:
    proba = int_policy.predict_proba(X_BAND)
    assert proba.shape == (len(X_BAND), 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    band = X_BAND[:, 0] > 6
    # Deep in the band L and R (alone or as the option class O-{2,3}) carry the state.
    assert np.all(proba[band, 0] < 0.05)
    assert np.all(proba[X_BAND[:, 0] < 3, 0] > 0.95)
    # An option class's posterior is split over its actions by its choice weights.
    (option,) = int_policy.option_classes_
    clf = int_policy.classifier_
    label_post = clf.classify_codes(X_BAND)[0]
    k = int_policy.label_names_.index("O-{2,3}")
    col = list(clf.classes_).index(k)
    singles = {a: list(clf.classes_).index(int_policy.label_names_.index(str(a))) for a in (2, 3)}
    for a, j in ((2, 1), (3, 2)):
        want = label_post[:, singles[a]] + label_post[:, col] * option.weights[a]
        np.testing.assert_allclose(proba[:, j], want, atol=1e-12)


def test_feature_names_from_a_dataframe() -> None:
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame(X_BAND, columns=["ahead", "side"])
    policy = ConfidencePolicy(random_state=0).fit(df, Y_BAND)
    assert policy.feature_names_in_.tolist() == ["ahead", "side"]
    np.testing.assert_array_equal(policy.predict(df), policy.predict(df.to_numpy()))
    with pytest.raises(ValueError, match="feature names should match"):
        policy.predict(df.rename(columns={"side": "lateral"}))
    assert not hasattr(ConfidencePolicy().fit(X_BAND, Y_BAND), "feature_names_in_")


# -- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("y", "error", "match"),
    [
        ([1.0, 2.0, float("nan")], ValueError, r"y\[2\] is NaN"),
        ([np.float64("nan"), 1.0, 2.0], ValueError, r"y\[0\] is NaN"),
        ([True, 1, 2], TypeError, "mixes booleans and numbers"),
        ([2, True, False], TypeError, "mixes booleans and numbers"),
        ([1, 1.0, 2], TypeError, r"y\[0\] = 1 and y\[1\] = 1.0 are equal"),
        (["F", None, "L"], TypeError, r"y\[1\] = None is not a valid action"),
        ([None, None, None], TypeError, r"y\[0\] = None is not a valid action"),
        ([["F"], ["L"], ["F"]], TypeError, r"y\[0\] = \['F'\] is not a valid action"),
    ],
)
def test_fit_refuses_labels_that_would_merge_or_multiply(y, error, match) -> None:
    with pytest.raises(error, match=match):
        ConfidencePolicy().fit(X_BAND[:3], y)


def test_a_random_state_instance_seeds_the_fit() -> None:
    # scikit-learn's "random_state" constraint lets a RandomState through: it is drawn from
    rs = np.random.RandomState(0)
    a = ConfidencePolicy(random_state=rs).fit(X_BAND, Y_BAND)
    b = ConfidencePolicy(random_state=np.random.RandomState(0)).fit(X_BAND, Y_BAND)
    np.testing.assert_array_equal(a.thresholds_, b.thresholds_)
    assert a.label_names_ == b.label_names_


def test_fit_refuses_strings_as_states() -> None:
    for X in (np.array([["1", "2"], ["3", "4"]]), [["a", "b"], ["c", "d"]]):
        with pytest.raises(TypeError, match="X must be an array of numbers; got an array of str"):
            ConfidencePolicy().fit(X, ["F", "L"])


def test_decide_refuses_strings_as_a_state(int_policy: ConfidencePolicy) -> None:
    with pytest.raises(TypeError, match="state must be an array of numbers"):
        int_policy.decide(np.array(["1.0", "2.0"]))
    with pytest.raises(TypeError, match="X must be an array of numbers"):
        int_policy.classify(np.array([["1.0", "2.0"]]))


def test_decide_checks_a_float_state_on_its_fast_path(int_policy: ConfidencePolicy) -> None:
    # A float64 vector is checked by one sum of squares; one that overflows it is still a state.
    for bad in (np.array([np.nan, 1.0]), np.array([1.0, np.inf]), np.array([-np.inf, np.nan])):
        with pytest.raises(ValueError, match="state contains NaN or infinity"):
            int_policy.decide(bad)
    far = np.array([1e150, -1e150])
    assert int_policy.decide(far).reason == "novel"
    with pytest.raises(ValueError, match="too large to measure distances"):
        int_policy.decide(np.array([1e200, -1e200]))  # the squares overflow
    with pytest.raises(ValueError, match="one state of 2 coordinates"):
        int_policy.decide(np.array([1.0, 2.0, 3.0]))


def test_fit_refuses_states_whose_squares_overflow() -> None:
    X = np.vstack([X_BAND[:3], [[1e200, 0.0]]])
    with pytest.raises(ValueError, match=r"too large to measure distances between .*row 3"):
        ConfidencePolicy().fit(X, ["F", "L", "F", "L"])


def test_a_decision_is_a_frozen_dataclass(int_policy: ConfidencePolicy) -> None:
    import dataclasses

    d = int_policy.decide(np.array([0.5, 0.5]))
    assert d == Decision(**dataclasses.asdict(d))
    assert repr(d) == repr(Decision(**dataclasses.asdict(d)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.action = "other"  # type: ignore[misc]


@pytest.mark.parametrize("bad", ["Z", 2.0, True, [2]])
def test_decide_refuses_a_commitment_that_is_not_an_action(int_policy, bad) -> None:
    with pytest.raises(ValueError, match=r"commitment=.* is not an action of this policy"):
        int_policy.decide(X_BAND[-1], commitment=bad)
    assert int_policy.decide(X_BAND[-1], commitment=2).action in {2, 3}


def test_decide_refuses_a_commitment_the_rule_does_not_bind() -> None:
    policy = paper_policy(commitment__actions=("L", "R"), random_state=0).fit(X_BAND, Y_BAND)
    with pytest.raises(ValueError, match=r"commitment='Z' is not an action.*binds"):
        policy.decide(X_BAND[-1], commitment="Z")
    assert policy.decide(X_BAND[-1], commitment="L").action in {"L", "R"}


# -- units ------------------------------------------------------------------------------------

GRID = np.random.default_rng(1).uniform(0, 10, (1500, 2))
TRANSFORMS = {
    "x1e-9": lambda a: a * 1e-9,
    "x1e-3": lambda a: a * 1e-3,
    "x1e3": lambda a: a * 1e3,
    "x1e9": lambda a: a * 1e9,
    "+1e9": lambda a: a + 1e9,
}


def _fingerprint(policy: ConfidencePolicy, X: np.ndarray, grid: np.ndarray) -> dict:
    res = policy.classify(grid)
    return {
        "labels": policy.label_names_,
        "thresholds": policy.thresholds_,
        "train": policy.predict(X),
        "grid": (res.label, res.autonomous, res.novel),
        "confidence": res.confidence,
    }


def _assert_same(a: dict, b: dict) -> None:
    # Decisions and labels exactly; thresholds and confidences to 0.05: above unit variance the
    # regularisation is reg_covar=1e-6 in the data's units, below it relative to the variance,
    # which moves a near-degenerate component's confidence by up to 0.02 (measured).
    assert a["labels"] == b["labels"]
    np.testing.assert_allclose(a["thresholds"], b["thresholds"], atol=0.05)
    np.testing.assert_array_equal(a["train"], b["train"])
    for x, y in zip(a["grid"], b["grid"], strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_allclose(a["confidence"], b["confidence"], atol=0.05)


@pytest.mark.parametrize("name", list(TRANSFORMS))
def test_random_band_decides_the_same_in_any_units(name: str) -> None:
    t = TRANSFORMS[name]
    want = _fingerprint(ConfidencePolicy(random_state=0).fit(X_BAND, Y_BAND), X_BAND, GRID)
    got = _fingerprint(ConfidencePolicy(random_state=0).fit(t(X_BAND), Y_BAND), t(X_BAND), t(GRID))
    _assert_same(got, want)
    assert np.mean(got["train"] == Y_BAND) > 0.6


@pytest.fixture(scope="module")
def obstacle() -> tuple[np.ndarray, np.ndarray]:
    lib = record_library(12, 3)
    return lib.states, lib.actions


@pytest.mark.parametrize("name", list(TRANSFORMS))
def test_obstacle_library_decides_the_same_in_any_units(obstacle, name: str) -> None:
    X, y = obstacle
    t = TRANSFORMS[name]
    grid = np.random.default_rng(2).uniform(X.min(0), X.max(0), (800, 2))
    base = paper_policy(random_state=1)
    want = _fingerprint(clone(base).fit(X, y), X, grid)
    got = _fingerprint(clone(base).fit(t(X), y), t(X), t(grid))
    _assert_same(got, want)


def test_reg_covar_is_passed_through_and_bounded_by_the_data_scale() -> None:
    small = X_BAND * 1e-6
    policy = ConfidencePolicy(classifier=GMMClassifier(reg_covar=1e-4), scale=None, random_state=0)
    clf = policy.fit(small, Y_BAND).classifier_
    var = small.var(axis=0).mean()
    assert clf.reg_covar_ == pytest.approx(1e-4 * var)
    raw = ConfidencePolicy(classifier=None, scale=None).fit(X_BAND, Y_BAND)
    assert raw.classifier_.reg_covar_ == 1e-6


def test_enum_actions_stay_members_and_a_binding_commitment_is_accepted() -> None:
    from choicelfd.envs.domain import Action

    X = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    y = [Action.F, Action.R, Action.R]
    policy = paper_policy(random_state=0).fit(X, y)
    assert all(isinstance(a, Action) for a in policy.classes_)
    assert isinstance(policy.predict(X)[0], Action)
    # L was never demonstrated, but it binds a commitment (the trial sidestepped left).
    assert policy.decide([1.0, 0.0], commitment=Action.L).action in {Action.F, Action.R}
    with pytest.raises(ValueError, match="commitment='L' is not an action"):
        policy.decide([1.0, 0.0], commitment="L")
