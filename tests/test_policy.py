from __future__ import annotations

import numpy as np
import pytest
from sklearn.calibration import CalibratedClassifierCV
from sklearn.exceptions import NotFittedError
from sklearn.neighbors import KNeighborsClassifier
from sklearn.svm import SVC

from choicelfd import (
    Algorithm1Options,
    ClassifierAction,
    ClassShares,
    ConfidencePolicy,
    Decision,
    GMMClassifier,
    Hold,
    Keep,
    LocalPosterior,
    NoReverse,
    PaperThresholds,
    paper_policy,
)
from choicelfd.datasets import make_random_band, make_separable


@pytest.fixture
def band(rng):
    return make_random_band(150, 300, random_state=rng)


def test_option_classes_leave_fewer_misclassified_points_than_plain_ce(band):
    X, y, _ = band
    ce = paper_policy(options=None, random_state=0).fit(X, y)  # the paper's CE: the mixtures
    opt = paper_policy(random_state=0).fit(X, y)
    assert not ce.is_complete_ and ce.option_classes_ == []
    assert opt.misclassified_.sum() < ce.misclassified_.sum()
    # The stored labels are what the teacher demonstrated; option labels are temporary.
    assert set(opt.classes_) == {"F", "L", "R"}


def test_point_falling_into_its_own_option_class_is_correct(rng):
    """An F point that the policy puts in O-FL is not misclassified (paper, section V)."""
    X_clean = np.column_stack([rng.uniform(0, 4, 150), rng.uniform(0, 10, 150)])
    X_band = np.column_stack([rng.uniform(5, 10, 400), rng.uniform(0, 10, 400)])
    y = ["L"] * 150 + [str(a) for a in rng.choice(["F", "L"], 400)]
    policy = paper_policy(random_state=0).fit(np.vstack([X_clean, X_band]), y)
    assert "O-FL" in policy.label_names_
    k = policy.label_names_.index("O-FL")
    res = policy.classify(np.vstack([X_clean, X_band]))
    y_arr = np.array(y, dtype=object)
    f_into_fl = (y_arr == "F") & (res.label == k) & (policy.train_labels_ != k)
    assert f_into_fl.any()
    assert not policy.misclassified_[f_into_fl].any()
    # A plain F point (not relabelled into O-FL) that falls into L is misclassified.
    f = policy.label_names_.index("F")
    f_into_l = (policy.train_labels_ == f) & (res.label == policy.label_names_.index("L"))
    assert f_into_l.any()
    assert policy.misclassified_[f_into_l].all()


def test_one_demonstration_is_a_valid_start():
    # The paper's rule acts on one demonstration where it was given; the library's calibrated
    # rule cannot show any risk held with one point and asks again (tests/test_thresholds.py).
    policy = ConfidencePolicy(thresholds=PaperThresholds(), random_state=0)
    policy.fit([[100.0, 0.0]], ["F"])
    same = policy.decide([100.0, 0.0])
    assert same.action == "F" and same.confidence == pytest.approx(1.0)
    assert same.autonomous and policy.is_complete_
    calibrated = ConfidencePolicy(random_state=0).fit([[100.0, 0.0]], ["F"])
    assert calibrated.decide([100.0, 0.0]).reason == "low_confidence"
    # Any other state is novel: one point gives no scale yet, so the robot asks.
    far = policy.decide([300.0, 20.0])
    assert not far.autonomous and far.reason == "novel"
    no_distance = ConfidencePolicy(distance_multiplier=None, thresholds=PaperThresholds())
    no_distance.fit([[100.0, 0.0]], ["F"])
    assert no_distance.decide([300.0, 20.0]).autonomous


def test_decide_agrees_with_batch_classification(band):
    X, y, _ = band
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    grid = np.column_stack([np.linspace(0, 10, 40), np.linspace(10, 0, 40)])
    res = policy.classify(grid)
    for i, s in enumerate(grid):
        d = policy.decide(s)
        assert isinstance(d, Decision)
        assert d.confidence == pytest.approx(res.confidence[i])
        assert d.threshold == pytest.approx(res.threshold[i])
        assert d.autonomous == bool(res.autonomous[i])
        assert d.action in d.choices
        assert (d.reason == "novel") == bool(res.novel[i])
        if res.novel[i]:  # far from the data the nearest demonstrations decide
            assert d.choices <= set(policy.classes_)
            continue
        assert d.label == policy.label_names_[res.label[i]]
        assert d.choices == policy.labels_[res.label[i]]
    assert res.novel.any() and not res.novel.all()


def test_same_seed_same_policy_and_decisions(band):
    X, y, _ = band
    a = ConfidencePolicy(random_state=7).fit(X, y)
    b = ConfidencePolicy(random_state=7).fit(X, y)
    np.testing.assert_array_equal(a.thresholds_, b.thresholds_)
    assert a.label_names_ == b.label_names_
    states = np.random.default_rng(1).uniform(0, 10, (200, 2))
    assert [a.decide(s).action for s in states] == [b.decide(s).action for s in states]


def test_commitment_keeps_the_previous_choice(band):
    X, y, _ = band
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    opt = policy.option_classes_[0]
    inside = policy.classify(X[opt.indices]).label == policy.labels_.index(opt.actions)
    state = X[opt.indices][inside][0]
    for prev in ("L", "R"):
        assert all(policy.decide(state, commitment=prev).action == prev for _ in range(20))
    bound_to_l = ConfidencePolicy(commitment=NoReverse({"L"}), random_state=0).fit(X, y)
    draws = {bound_to_l.decide(state, commitment="R").action for _ in range(50)}
    assert draws == {"L", "R"}  # R does not bind, so the robot draws again
    free = ConfidencePolicy(commitment=None, random_state=0).fit(X, y)
    assert {free.decide(state, commitment="L").action for _ in range(50)} == {"L", "R"}
    with pytest.raises(TypeError, match="previous_action"):
        policy.decide(state, previous_action="L")


@pytest.mark.parametrize(
    "classifier",
    [CalibratedClassifierCV(SVC(), ensemble=False), KNeighborsClassifier(n_neighbors=15)],
    ids=["svm", "knn"],
)
def test_classifier_independence(classifier, rng):
    """Any scikit-learn classifier with predict_proba can stand in for the GMM (section V)."""
    X, y, in_band = make_random_band(150, 300, random_state=rng)
    ce = ConfidencePolicy(options=None, classifier=classifier, random_state=0).fit(X, y)
    opt = ConfidencePolicy(classifier=classifier, random_state=0).fit(X, y)
    assert [o.name for o in opt.option_classes_] == ["O-LR"]
    assert in_band[opt.option_classes_[0].indices].all()
    assert opt.misclassified_.sum() < ce.misclassified_.sum()
    Xs, ys = make_separable(random_state=rng)
    assert ConfidencePolicy(classifier=classifier).fit(Xs, ys).option_classes_ == []
    # A single demonstrated action works too, although SVC alone refuses one class.
    assert (
        ConfidencePolicy(classifier=classifier).fit(Xs[:3], ["F"] * 3).decide(Xs[0]).action == "F"
    )


def test_variants_cover_more_of_the_band(band):
    X, y, _ = band
    literal = paper_policy(random_state=0).fit(X, y)
    wide = paper_policy(options=Algorithm1Options(members="both", passes=5), random_state=0)
    wide.fit(X, y)
    grown = paper_policy(options__growth=True, random_state=0).fit(X, y)

    def covered(p):
        return sum(len(o.indices) for o in p.option_classes_ if o.actions == frozenset("LR"))

    assert covered(wide) > covered(literal)
    assert covered(grown) > covered(literal)


@pytest.mark.parametrize(
    ("X", "y", "match"),
    [
        ([[0.0, np.nan], [1.0, 1.0]], ["F", "L"], "NaN or infinity"),
        ([[0.0, np.inf], [1.0, 1.0]], ["F", "L"], "NaN or infinity"),
        ([0.0, 1.0], ["F", "L"], "2-D"),
        (np.empty((0, 2)), [], "empty"),
        ([[0.0, 0.0], [1.0, 1.0]], ["F"], "y has 1 actions but X has 2"),
    ],
)
def test_bad_training_data_is_refused_by_name(X, y, match):
    with pytest.raises(ValueError, match=match):
        ConfidencePolicy().fit(X, y)


def test_bad_actions_and_params_are_refused():
    X = [[0.0, 0.0], [1.0, 1.0]]
    with pytest.raises(TypeError, match=r"y\[1\]"):
        ConfidencePolicy().fit(X, ["F", None])
    with pytest.raises(TypeError, match=r"y\[0\]"):
        ConfidencePolicy().fit(X, [["F"], "L"])
    for params, name in [
        ({"options": Algorithm1Options(scale=0)}, "'scale' parameter of Algorithm1Options"),
        ({"distance_multiplier": -1.0}, "'distance_multiplier' parameter of ConfidencePolicy"),
        ({"distance_multiplier": True}, "'distance_multiplier'"),
        ({"classifier": GMMClassifier(0)}, "max_components"),
        ({"options": Algorithm1Options(members="all")}, "'members'"),
        ({"options": Algorithm1Options(passes=0)}, "'passes'"),
        ({"options": Algorithm1Options(passes=True)}, "'passes'"),
        ({"options": Algorithm1Options(growth=1)}, "'growth'"),
        ({"options": True}, "'options' parameter of ConfidencePolicy"),
        ({"commitment": 1}, "'commitment' parameter of ConfidencePolicy"),
        ({"commitment": "keep"}, "'commitment'"),
        ({"commitment": NoReverse(actions="L")}, "'actions' parameter of NoReverse"),
        ({"choice": "class"}, "'choice'"),
        ({"novel": None}, "'novel'"),
        ({"novel": ClassifierAction(options_in_novel_states="yes")}, "options_in_novel_states"),
    ]:
        with pytest.raises(ValueError, match=name):
            ConfidencePolicy(**params).fit(X, ["F", "L"])
    with pytest.raises(TypeError, match="predict_proba"):
        ConfidencePolicy(classifier=object()).fit(X, ["F", "L"])
    with pytest.raises(TypeError, match="option_members"):
        ConfidencePolicy(option_members="inseparable")  # type: ignore[call-arg]


def test_bad_states_are_refused_and_unfitted_policy_says_so():
    with pytest.raises(NotFittedError, match="fit"):
        ConfidencePolicy().decide([0.0, 0.0])
    policy = ConfidencePolicy().fit([[0.0, 0.0], [1.0, 1.0]], ["F", "L"])
    with pytest.raises(ValueError, match="2 coordinates"):
        policy.decide([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        policy.decide([0.0, np.nan])
    with pytest.raises(ValueError, match="fitted with 2"):
        policy.classify([[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="X is empty: at least one state"):
        policy.classify(np.empty((0, 2)))


def test_commitment_survives_forward_steps_and_no_reverse_never_turns_back():
    rng = np.random.default_rng(5)
    # An O-FLR region: F, L and R demonstrated at random.
    X = rng.uniform(0, 10, (400, 2))
    y = [str(a) for a in rng.choice(["F", "L", "R"], 400)]
    # Class-wide weights: every action of the option has a share wherever the robot is.
    sides = {"L", "R"}
    keep = ConfidencePolicy(choice=ClassShares(), commitment=Keep(sides), random_state=0).fit(X, y)
    opt = max(keep.option_classes_, key=lambda o: len(o.actions))
    assert opt.actions == frozenset("FLR")
    state = X[opt.indices][keep.classify(X[opt.indices]).label == keep.labels_.index(opt.actions)][
        0
    ]
    # A forward step does not release a commitment to the left.
    committed = keep.next_commitment(keep.next_commitment(None, "L"), "F")
    assert committed == "L"
    assert {keep.decide(state, commitment=committed).action for _ in range(30)} == {"L"}
    # NoReverse: having gone left the robot may walk on or keep left, never turn right.
    nr = ConfidencePolicy(choice=ClassShares(), commitment=NoReverse(sides), random_state=0)
    nr.fit(X, y)
    draws = {nr.decide(state, commitment="L").action for _ in range(60)}
    assert draws == {"F", "L"}
    # Hold: while the option still offers the other side, keep the chosen one.
    hold = ConfidencePolicy(commitment=Hold(sides), random_state=0).fit(X, y)
    assert {hold.decide(state, commitment="L").action for _ in range(30)} == {"L"}
    # An episode carries the commitment from step to step.
    episode = hold.episode()
    episode.executed("L")
    episode.executed("F")
    assert episode.commitment == "L" and episode.decide(state).action == "L"
    episode.reset()
    assert episode.commitment is None


def test_a_classifier_without_a_seed_is_seeded_by_the_policy(band):
    from choicelfd.classifiers.adaptive import AdaptiveGMMClassifier

    X, y, _ = band
    runs = [
        ConfidencePolicy(classifier=AdaptiveGMMClassifier(), random_state=3).fit(X, y)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].thresholds_, runs[1].thresholds_)
    np.testing.assert_array_equal(runs[0].classifier_.means_, runs[1].classifier_.means_)
    assert runs[0].classifier_.random_state == 3


def test_option_classes_can_be_kept_to_where_there_are_data(band):
    X, y, _ = band
    kept = ConfidencePolicy(random_state=0).fit(X, y)
    local = ConfidencePolicy(
        novel=ClassifierAction(options_in_novel_states=False), random_state=0
    ).fit(X, y)
    grid = np.random.default_rng(0).uniform(-5, 15, (4000, 2))
    k_opt = kept.labels_.index(frozenset("LR"))
    res = kept.classify(grid)
    far = grid[res.novel & (res.label == k_opt)]  # O-LR, but away from every demonstration
    assert len(far) > 0
    res_local = local.classify(far)
    # Without data nearby there is no evidence of a choice: the option-free classifier decides.
    assert all(len(local.labels_[k]) == 1 for k in res_local.label)
    for i, s in enumerate(far):
        d = local.decide(s)
        assert d.label == local.label_names_[res_local.label[i]] and len(d.choices) == 1
    # Near the data nothing changes.
    np.testing.assert_array_equal(kept.classify(X).label, local.classify(X).label)


def test_local_option_weights_follow_the_action_posterior_where_the_robot_is(band):
    from scipy import stats

    X, y, _ = band
    policy = ConfidencePolicy(
        choice=LocalPosterior(), commitment=None, random_state=0, classifier=None, scale=None
    ).fit(X, y)
    opt = policy.option_classes_[0]
    inside = policy.classify(X[opt.indices]).label == policy.labels_.index(opt.actions)
    state = X[opt.indices][inside][0]
    post = dict(
        zip(
            policy.base_classifier_.classes_,
            policy.base_classifier_.predict_proba([state])[0],
            strict=True,
        )
    )
    p = {a: post[list(policy.classes_).index(a)] for a in ("L", "R")}
    rng = np.random.default_rng(1)
    draws = [policy.decide(state, rng=rng).action for _ in range(3000)]
    observed = [draws.count("L"), draws.count("R")]
    expected = np.array([p["L"], p["R"]]) / (p["L"] + p["R"]) * 3000
    assert stats.chisquare(observed, f_exp=expected).pvalue > 0.01


def test_choices_name_what_the_commitment_leaves_open():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 10, size=(400, 2))
    y = np.where(X[:, 0] < 4, "F", rng.choice(["L", "R"], size=400))
    policy = ConfidencePolicy(random_state=0)
    policy.set_params(commitment__actions={"L", "R"}).fit(X, y)
    free = policy.decide([8.0, 5.0])
    committed = policy.decide([8.0, 5.0], commitment="L")
    assert free.label == committed.label == "O-LR"
    assert free.choices == {"L", "R"}
    assert committed.choices == {"L"} and committed.action == "L"


def test_duplicated_grid_states_classify_and_decide_agree_on_novelty():
    # Grid cells demonstrated several times each (a discrete domain), one cell never visited.
    cells = [(i, j) for i in range(6) for j in range(6) if (i, j) != (2, 3)]
    X = np.repeat(np.array(cells, dtype=float), 3, axis=0)
    y = np.where(X[:, 0] < 3, "F", "L")
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    assert policy.novelty_.threshold * policy.scale_[0] == 1.0  # one grid step, not 0
    states = np.vstack(
        [np.array(cells, dtype=float), [[2.0, 3.0], [2.5, 3.0], [7.5, 7.5], [-3.0, 0.0]]]
    )
    res = policy.classify(states)
    decisions = [policy.decide(s) for s in states]
    assert res.novel.tolist() == [d.reason == "novel" for d in decisions]
    np.testing.assert_array_equal(
        res.distance[~res.novel], [d.distance for d in decisions if d.reason != "novel"]
    )
    assert not res.novel[: len(cells)].any()  # a demonstrated cell is never novel
    assert not res.novel[len(cells)]  # the unvisited cell one step from its neighbours
    assert res.novel[-2:].all()  # far off the grid it still asks


# -- scaled features ---------------------------------------------------------------------------


def test_feature_scales_are_powers_of_two_of_the_spread() -> None:
    from choicelfd._scaling import feature_scale

    X = np.array([[0.0, 0.0, 5.0, 1e9], [1000.0, 1.0, 5.0, 1e9 + 3.0]])
    scale = feature_scale(X)
    assert scale.tolist() == [512.0, 0.5, 1.0, 2.0]  # sd 500, 0.5, none, 1.5
    assert feature_scale(X[:1]).tolist() == [1.0] * 4


def test_a_feature_in_other_units_leaves_the_scaled_policy_unchanged() -> None:
    # Metres and millimetres (a power of two apart here, so the scaled states are the same
    # numbers): the default policy decides alike; on raw features the units would decide.
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 10, size=(300, 2))
    y = np.where(X[:, 0] < 4, "F", rng.choice(["L", "R"], size=300))
    other = X * np.array([1.0, 1024.0])
    a = ConfidencePolicy(random_state=0).fit(X, y)
    b = ConfidencePolicy(random_state=0).fit(other, y)
    assert b.scale_[1] == 1024 * a.scale_[1]
    assert a.label_names_ == b.label_names_
    np.testing.assert_array_equal(a.train_labels_, b.train_labels_)
    states = rng.uniform(-2, 12, size=(200, 2))
    for s in states:
        da, db = (
            a.decide(s, rng=np.random.default_rng(1)),
            b.decide(s * [1.0, 1024.0], rng=np.random.default_rng(1)),
        )
        assert (da.action, da.reason, da.choices) == (db.action, db.reason, db.choices)
    raw = ConfidencePolicy(scale=None, random_state=0)
    assert raw.fit(other, y).novelty_.threshold != pytest.approx(raw.fit(X, y).novelty_.threshold)


def test_groups_of_the_wrong_length_are_refused_at_fit() -> None:
    X = np.arange(8.0).reshape(4, 2)
    with pytest.raises(ValueError, match="groups must give one trial per state"):
        ConfidencePolicy(novelty_quantile=None).fit(X, ["a", "b", "a", "b"], groups=[0, 1])


def test_a_choice_rule_of_ones_own_sees_the_view_and_draws_by_its_weights(band) -> None:
    """A rule gives weights from what the fitted policy shows it (PolicyView: the
    neighbourhood, the option-free posterior, the actions); the policy draws once by them."""
    from choicelfd.choice import ChoiceRule, PolicyView

    seen = []

    class AlwaysLeft(ChoiceRule):
        def weights(self, view, option, x, query):
            seen.append(view)
            assert x.shape == (2,)
            return {a: float(a == "L") for a in option.weights}

    X, y, _ = band
    policy = ConfidencePolicy(choice=AlwaysLeft(), random_state=0).fit(X, y)
    assert policy.option_classes_
    inside = X[policy.option_classes_[0].indices[:30]]
    decisions = [policy.decide(s, rng=np.random.default_rng(i)) for i, s in enumerate(inside)]
    drawn = [d.action for d in decisions if len(d.choices) > 1]
    assert drawn and set(drawn) == {"L"}
    assert all(isinstance(v, PolicyView) for v in seen)
    assert seen[0].classes == policy.classes_.tolist()
    assert set(seen[0].posterior(inside[0])) == set(policy.classes_.tolist())


@pytest.mark.parametrize("classifier", [None, "auto"])
def test_classify_by_blocks_gives_what_one_block_gives(classifier):
    # classify() goes by blocks beyond _CLASSIFY_ROWS states; any block size gives the same
    # decisions as one pass over every state, options and novel states included (the
    # confidences to rounding: a matrix product of another number of rows may round otherwise).
    from choicelfd.decision import Classification

    X, y, _ = make_random_band(120, 120, random_state=np.random.default_rng(3))
    policy = ConfidencePolicy(classifier=classifier, random_state=0).fit(X, y)
    states = np.random.default_rng(4).uniform(-3, 13, size=(1001, 2))
    whole = policy._classify_block(states)
    assert whole.novel.any() and (~whole.novel).any()
    for rows in (1, 7, 1000, 1001, 5000):
        blocks = Classification.by_blocks(policy._classify_block, states, rows)
        for name in Classification.__dataclass_fields__:
            got, want = getattr(blocks, name), getattr(whole, name)
            assert got.dtype == want.dtype
            if want.dtype.kind == "f":
                np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
            else:
                np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(policy.classify(states).label, whole.label)
