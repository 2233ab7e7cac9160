"""Option classes that cover the conflict and nothing else: the inseparable method."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from choicelfd import (
    Algorithm1Options,
    ClassifierAction,
    ConfidencePolicy,
    GMMClassifier,
    InseparableOptions,
    NearestDemonstrations,
    NeighbourShares,
    NoReverse,
    PaperThresholds,
)
from choicelfd.classifiers.adaptive import AdaptiveGMMClassifier
from choicelfd.datasets import make_choice_band, make_random_band, make_separable
from choicelfd.separability import (
    SplitMemo,
    inseparable_mask,
    local_separability,
    neighbourhood_components,
    restrict_throughout,
    split_region,
)

GRID = np.random.default_rng(12345).uniform(0, 10, size=(3000, 2))
HEART = (GRID[:, 0] > 4.4) & (GRID[:, 0] < 5.6)
CLEAN = (GRID[:, 0] < 3.6) | (GRID[:, 0] > 6.4)


#: The parts these tests were written for: the mixtures on raw features, the mean spacing.
# The paper's classifier, raw features and radius, and its in-sample thresholds: these tests
# are about the option finders (the calibrated thresholds have tests/test_thresholds.py).
RAW = {"classifier": None, "scale": None, "novelty_quantile": None, "thresholds": PaperThresholds()}


def _offers_both(policy: ConfidencePolicy, X: np.ndarray) -> np.ndarray:
    res = policy.classify(X)
    return np.array([len(policy.labels_[k]) > 1 for k in res.label])


def test_choice_band_covered_by_inseparable_method() -> None:
    """A random F/L band between clean F and L regions: both offered in its heart, one outside."""
    heart, clean, complete = [], [], []
    for seed in range(8):
        X, y, _ = make_choice_band(random_state=seed)
        policy = ConfidencePolicy(random_state=seed).fit(X, y)
        both = _offers_both(policy, GRID)
        heart.append(both[HEART].mean())
        clean.append(1 - both[CLEAN].mean())
        complete.append(policy.is_complete_)
        assert {o.name for o in policy.option_classes_} <= {"O-FL"}
    assert np.mean(heart) >= 0.8
    assert min(clean) >= 0.95
    assert sum(complete) > len(complete) / 2


def test_literal_method_covers_little_of_the_band() -> None:
    """The reference: Algorithm 1's low-confidence set covers a small part of the same band."""
    X, y, _ = make_choice_band(random_state=0)
    literal = ConfidencePolicy(options=Algorithm1Options(), random_state=0).fit(X, y)
    new = ConfidencePolicy(options=InseparableOptions(), random_state=0).fit(X, y)
    assert _offers_both(literal, GRID)[HEART].mean() < 0.5 < _offers_both(new, GRID)[HEART].mean()
    assert literal.misclassified_.sum() > new.misclassified_.sum()


def test_random_band_points_are_inseparable_clean_points_are_not() -> None:
    X, y, band = make_random_band(random_state=3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    mask = inseparable_mask(X, codes)
    assert mask[band].mean() > 0.85
    assert mask[~band].mean() < 0.05


def test_separable_blobs_form_no_option_class() -> None:
    X, y = make_separable(300, random_state=0)
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    assert policy.option_classes_ == []


def test_clean_boundary_is_separable() -> None:
    """Two clean regions touching along a line: mixed neighbourhoods, but separable."""
    rng = np.random.default_rng(1)
    X = rng.uniform(0, 10, size=(400, 2))
    codes = (X[:, 0] > 5).astype(int)
    sep = local_separability(X, codes, k=12)
    edge = np.abs(X[:, 0] - 5) < 0.5
    assert sep.mixed[edge].mean() > 0.3
    assert sep.inseparable(0.05)[edge].mean() < 0.2


def test_throughout_drops_an_action_seen_only_at_the_edge() -> None:
    """F and L interleaved, a few R at one end: the option offers F and L, never R."""
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 10, 60), rng.uniform(0, 1, 60)])
    codes = rng.integers(0, 2, 60)
    X = np.vstack([X, [[10.2, 0.5], [10.3, 0.4], [10.4, 0.6]]])
    codes = np.r_[codes, [2, 2, 2]]
    near = local_separability(X, codes, k=12).near
    group = [(np.arange(63), frozenset({0, 1, 2}))]
    ((idx, acts),) = restrict_throughout(group, codes, near, throughout=0.5)
    assert acts == frozenset({0, 1})
    assert not np.isin(np.arange(60, 63), idx).any()


def test_literal_method_stays_selectable_and_unchanged() -> None:
    """The paper's Algorithm 1 is one part away and is what the Table I reproduction runs."""
    from choicelfd.experiments.table1 import Table1Config

    X, y, _ = make_random_band(random_state=0)
    a = ConfidencePolicy(random_state=0, options=Algorithm1Options(), **RAW).fit(X, y)
    b = Table1Config().policy("CE-Opt", 0).set_params(commitment__actions=None).fit(X, y)
    assert [o.name for o in a.option_classes_] == [o.name for o in b.option_classes_]
    assert np.array_equal(a.train_labels_, b.train_labels_)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("k", 2),
        ("k", 4.5),
        ("k", True),
        ("alpha", 0.0),
        ("alpha", 1.5),
        ("throughout", 2.0),
        ("reach", 0.0),
        ("split", "yes"),
        ("ring", 1),
    ],
)
def test_bad_option_parameters_are_refused(name: str, value: Any) -> None:
    X, y, _ = make_random_band(30, 30, random_state=0)
    with pytest.raises(ValueError, match=f"'{name}' parameter of InseparableOptions"):
        ConfidencePolicy(options=InseparableOptions(**{name: value})).fit(X, y)


def test_adaptive_gmm_never_misclassifies_more_and_respects_its_cap() -> None:
    X, y, _ = make_choice_band(300, random_state=2)
    base = GMMClassifier(random_state=0).fit(X, y)
    adapt = AdaptiveGMMClassifier(adapt_max_components=6, random_state=0).fit(X, y)
    assert (adapt.predict(X) != y).sum() <= (base.predict(X) != y).sum()
    assert max(m.n_components for m in adapt.mixtures_) <= 6
    _, _, boundary = adapt.classify(X[:5])
    assert boundary.max() < adapt.n_boundaries_


def _two_conflicts(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """F or L at random on the left half of a strip, F or R at random on its right half."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(0, 10, 240), rng.uniform(0, 2, 240)])
    coin = rng.integers(0, 2, 240).astype(bool)
    y = np.where(coin, "F", np.where(X[:, 0] < 5, "L", "R")).astype(object)
    return X, y


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_split_gives_each_conflict_its_own_option(seed: int) -> None:
    """One connected region, two conflicts: split, no option offers an action never seen there."""
    X, y = _two_conflicts(seed)
    whole = ConfidencePolicy(options=InseparableOptions(split=False), random_state=0, **RAW)
    whole.fit(X, y)
    split = ConfidencePolicy(options=InseparableOptions(split=True), random_state=0, **RAW)
    split.fit(X, y)
    # Unsplit, the strip is one region, and its option offers on one side an action
    # demonstrated only on the other.
    far_left, far_right = X[:, 0] < 4, X[:, 0] > 6
    offered = [whole.labels_[k] for k in whole.classify(X).label]
    assert any(
        ("R" in s and m_l) or ("L" in s and m_r)
        for s, m_l, m_r in zip(offered, far_left, far_right, strict=True)
    )
    names = {o.name for o in split.option_classes_}
    assert {"O-FL", "O-FR"} <= names <= {"O-FL", "O-FR", "O-LR", "O-FLR"}
    offered = [split.labels_[k] for k in split.classify(X).label]
    assert not any("R" in s for s, m in zip(offered, far_left, strict=True) if m)
    assert not any("L" in s for s, m in zip(offered, far_right, strict=True) if m)
    # Both conflicts stay covered.
    assert np.mean([len(s) > 1 for s, m in zip(offered, far_left, strict=True) if m]) > 0.8
    assert np.mean([len(s) > 1 for s, m in zip(offered, far_right, strict=True) if m]) > 0.8


def test_split_leaves_a_single_conflict_as_it_was() -> None:
    X, y, _ = make_choice_band(random_state=0)
    a = ConfidencePolicy(options=InseparableOptions(split=False), random_state=0).fit(X, y)
    b = ConfidencePolicy(options=InseparableOptions(split=True), random_state=0).fit(X, y)
    assert [o.name for o in a.option_classes_] == [o.name for o in b.option_classes_] == ["O-FL"]
    assert abs(len(a.option_classes_[0].indices) - len(b.option_classes_[0].indices)) <= 3


def test_split_region_ends_and_keeps_points_of_the_region() -> None:
    X, y = _two_conflicts(3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    sep = local_separability(X, codes, k=12)
    region = np.arange(len(X))
    groups = split_region(region, codes, sep.near, sep.inseparable(0.05))
    idx = np.concatenate([g for g, _ in groups])
    assert len(np.unique(idx)) == len(idx)  # no point in two options
    assert {frozenset({0, 1}), frozenset({0, 2})} <= {a for _, a in groups}


def _same_groups(a, b) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(ia, ib) and sa == sb for (ia, sa), (ib, sb) in zip(a, b, strict=True)
    )


def _patches(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Four patches far apart along a strip, each a random choice of F and L or of F and R."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(0, 4, 320), rng.uniform(0, 2, 320)])
    patch = np.arange(320) % 4
    X[:, 0] += 12.0 * patch
    side = np.where(patch % 2 == 0, "L", "R")
    y = np.where(rng.integers(0, 2, 320).astype(bool), "F", side).astype(object)
    return X, y


def test_the_split_memo_gives_split_region_and_finds_what_read_the_same() -> None:
    X, y = _patches(0)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    sep = local_separability(X, codes, k=12)
    members = sep.inseparable(0.05)
    regions = neighbourhood_components(sep.near, members | (codes == 2))
    assert len(regions) >= 2
    first = SplitMemo()
    for r in regions:
        assert _same_groups(
            first.split(r, codes, sep.near, members, 0.5, 3),
            split_region(r, codes, sep.near, members, 0.5, 3),
        )
    assert first.hits == 0 and len(first) == len(regions)
    # The next fit finds every region that reads the same; a changed action near one region
    # (a neighbour's code) is split anew.
    changed = codes.copy()
    outside = np.setdiff1d(sep.near[regions[0]].ravel(), regions[0])
    moved = outside[0] if outside.size else regions[0][0]
    changed[moved] = (changed[moved] + 1) % 3
    again = SplitMemo(first)
    for r in regions:
        assert _same_groups(
            again.split(r, changed, sep.near, members, 0.5, 3),
            split_region(r, changed, sep.near, members, 0.5, 3),
        )
    touched = sum(bool(np.isin(moved, sep.near[r]).any()) for r in regions)
    assert touched >= 1 and again.hits == len(regions) - touched
    # another setting is another split; a memo holds only what its own fit used
    third = SplitMemo(again)
    third.split(regions[0], changed, sep.near, members, None, 3)
    assert third.hits == 0 and len(third) == 1


def test_a_retrain_through_the_split_memo_equals_a_fresh_fit() -> None:
    from choicelfd.accel.cache import FitCache

    X, y = _patches(1)
    cache = FitCache()
    make = lambda: ConfidencePolicy(  # noqa: E731
        options=InseparableOptions(split=True), random_state=0, **RAW
    )
    make().fit(X[:-1], y[:-1], fit_cache=cache)
    retrained = make().fit(X, y, fit_cache=cache)
    assert cache.split_memo.hits > 0
    fresh = make().fit(X, y)
    assert [o.indices.tolist() for o in retrained.option_classes_] == [
        o.indices.tolist() for o in fresh.option_classes_
    ]
    assert np.array_equal(retrained.train_labels_, fresh.train_labels_)


def test_neighbour_weights_follow_the_nearest_demonstrations() -> None:
    """An L/R option, mostly L at one end and mostly R at the other: the choice follows."""
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 10, 400), rng.uniform(0, 2, 400)])
    p_left = np.clip(1 - X[:, 0] / 10, 0.15, 0.85)
    y = np.where(rng.random(400) < p_left, "L", "R").astype(object)
    policy = ConfidencePolicy(choice=NeighbourShares(), commitment=None, random_state=0, **RAW)
    policy.fit(X, y)
    assert [o.name for o in policy.option_classes_] == ["O-LR"]
    draw = np.random.default_rng(1)
    assert policy.decide([2.5, 1.0]).label == policy.decide([7.5, 1.0]).label == "O-LR"
    at_l = [policy.decide([2.5, 1.0], rng=draw).action for _ in range(400)]
    at_r = [policy.decide([7.5, 1.0], rng=draw).action for _ in range(400)]
    assert at_l.count("L") > 0.65 * 400 and at_r.count("R") > 0.65 * 400


def test_novel_state_takes_the_action_of_the_nearest_demonstrations() -> None:
    """Far beside the data, the robot's guess is what was demonstrated nearest, not the option."""
    X, y, _ = make_random_band(150, 300, random_state=0)
    X = np.vstack([X, [[20.0, 5.0], [20.2, 5.3], [20.1, 4.8]]])
    y = np.r_[y, ["F", "F", "F"]].astype(object)
    nn = ConfidencePolicy(novel=NearestDemonstrations(), random_state=0).fit(X, y)
    state = [22.5, 5.0]
    d = nn.decide(state)
    assert d.reason == "novel" and not d.autonomous
    assert d.action == "F" and d.choices == frozenset({"F"}) and d.label == "F"
    # The rule binds only novel states: near the data the option classes act as before.
    clf = ConfidencePolicy(novel=ClassifierAction(), random_state=0).fit(X, y)
    np.testing.assert_array_equal(nn.classify(X).label, clf.classify(X).label)


def test_novel_neighbours_honour_the_commitment() -> None:
    """A novel state near both sidesteps: committed to L, the robot never turns R."""
    rng = np.random.default_rng(0)
    shift = np.array([0.0, 0.05])
    X = np.vstack([rng.uniform(0, 1, (40, 2)), rng.uniform(0, 1, (40, 2)) + shift])
    y = np.array(["L"] * 40 + ["R"] * 40, dtype=object)
    X = np.vstack([X, rng.uniform(0, 10, (60, 2)) + np.array([5.0, 0.0])])
    y = np.r_[y, ["F"] * 60].astype(object)
    policy = ConfidencePolicy(novel=NearestDemonstrations(), commitment=NoReverse(), random_state=0)
    policy.fit(X, y)
    state = [0.5, -1.5]
    d = policy.decide(state)
    assert d.reason == "novel" and {"L", "R"} <= set(d.choices)
    draw = np.random.default_rng(2)
    assert all(policy.decide(state, commitment="L", rng=draw).action != "R" for _ in range(200))


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("choice", NeighbourShares(k=0)),
        ("choice", "neighbours"),
        ("novel", NearestDemonstrations(min_share=1.5)),
        ("novel", "ask"),
    ],
)
def test_bad_choice_parameters_are_refused(name: str, value: Any) -> None:
    X, y, _ = make_random_band(30, 30, random_state=0)
    with pytest.raises(ValueError, match="parameter of"):
        ConfidencePolicy(**{name: value}).fit(X, y)


def test_ring_matches_its_definition_point_by_point() -> None:
    """extend_ring, vectorised, against its definition written out one point at a time."""
    from scipy.spatial import cKDTree

    from choicelfd.separability import extend_ring

    rng = np.random.default_rng(4)
    for trial in range(20):
        n = int(rng.integers(2, 200))
        X = rng.uniform(0, 10, (n, 2))
        if trial % 2:
            X = np.round(X, 1)  # ties and duplicate states
        codes = rng.integers(0, 3, n)
        members = rng.random(n) < 0.3
        radius = float(rng.uniform(0.3, 2.0))
        tree = cKDTree(X)
        expected = members.copy()
        for i in np.flatnonzero(~members):
            near = np.array([j for j in tree.query_ball_point(X[i], radius) if j != i], dtype=int)
            if near.size and np.any(members[near] & (codes[near] == codes[i])):
                expected[i] = np.any(codes[near] != codes[i])
        np.testing.assert_array_equal(extend_ring(X, codes, members, radius), expected)


def test_split_regroups_like_the_components_of_the_whole_graph() -> None:
    from choicelfd.separability import _components_within, neighbourhood_components

    rng = np.random.default_rng(5)
    X = rng.uniform(0, 10, (300, 2))
    near = local_separability(X, rng.integers(0, 3, 300), k=12).near
    idx = np.flatnonzero(rng.random(300) < 0.4)
    mask = np.zeros(300, dtype=bool)
    mask[idx] = True
    whole = neighbourhood_components(near, mask)
    assert [g.tolist() for g in _components_within(near, idx)] == [g.tolist() for g in whole]


@pytest.mark.parametrize("rounded", [False, True])
def test_neighbourhoods_updated_point_by_point_equal_the_full_computation(rounded: bool) -> None:
    """One more demonstration at a time, as CBA retrains: the same as computing from scratch."""
    from choicelfd.separability import neighbour_geometry

    rng = np.random.default_rng(8)
    X = rng.uniform(0, 10, (160, 2))
    if rounded:
        X = np.round(X, 1)  # exact ties: the update must fall back to the full computation
    codes = rng.integers(0, 3, 160)
    previous = None
    for n in range(20, 160, 7):
        for m in (n, n + 1):  # one more point, then the same points again
            bound = 1.5 + 0.01 * m  # the linking radius moves with the data
            geo = neighbour_geometry(X[:m], 12, bound, previous=previous)
            full = neighbour_geometry(X[:m], 12, bound)
            for name in ("neighbours", "distances", "valid", "nearest"):
                np.testing.assert_array_equal(getattr(geo, name), getattr(full, name), name)
            a = local_separability(X[:m], codes[:m], 12, bound, geometry=geo)
            b = local_separability(X[:m], codes[:m], 12, bound)
            np.testing.assert_array_equal(a.p_value, b.p_value)
            np.testing.assert_array_equal(a.neighbours, b.neighbours)
            previous = geo
        previous = neighbour_geometry(X[: n + 7 - 1], 12, 1.5)  # the state before the next step


def test_a_retrained_policy_equals_one_fitted_from_scratch() -> None:
    """The fit cache's neighbourhoods change the time of a retrain, never its policy."""
    from choicelfd.accel.cache import FitCache

    X, y, _ = make_choice_band(200, random_state=1)
    cache = FitCache()
    for m in (120, 121, 122, 150):
        warm = ConfidencePolicy(random_state=0).fit(X[:m], y[:m], fit_cache=cache)
        cold = ConfidencePolicy(random_state=0).fit(X[:m], y[:m])
        assert warm.label_names_ == cold.label_names_
        np.testing.assert_array_equal(warm.train_labels_, cold.train_labels_)
        np.testing.assert_array_equal(warm.misclassified_, cold.misclassified_)


def test_distinct_codes_and_components_equal_numpys() -> None:
    # The option finder's counting and splitting helpers give what np.unique and a mask per
    # component give (negative codes take np.unique itself).
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from choicelfd.separability import _components_within, _distinct

    rng = np.random.default_rng(5)
    for values in (np.array([2, 0, 2, 5]), np.array([-1, 3, -1]), np.array([], dtype=np.intp)):
        np.testing.assert_array_equal(_distinct(values), np.unique(values))
    for _ in range(100):
        n = int(rng.integers(1, 200))
        nb = rng.integers(0, n, size=(n, 4))
        nb[:, 0] = np.arange(n)
        idx = np.sort(rng.choice(n, size=int(rng.integers(0, n + 1)), replace=False))
        pos = np.full(n, -1)
        pos[idx] = np.arange(idx.size)
        rows = np.repeat(np.arange(idx.size), 4)
        cols = pos[nb[idx]].ravel()
        keep = (cols >= 0) & (cols != rows)
        graph = coo_matrix(
            (np.ones(int(keep.sum())), (rows[keep], cols[keep])), shape=(idx.size, idx.size)
        )
        comp = connected_components(graph, directed=False)[1] if idx.size else idx
        want = sorted((idx[comp == c] for c in np.unique(comp)), key=lambda g: int(g.min()))
        got = _components_within(nb, idx)
        assert len(got) == len(want)
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
