"""Option classes that mark real choices: a deterministic teacher gets none."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from choicelfd import ConfidencePolicy
from choicelfd.choice_regions import (
    choice_groups,
    coincident_radius,
    confirm_choices,
    confirm_pairs,
    gradient_pvalue,
    out_of_bag_votes,
)
from choicelfd.classifiers.select import discrete_states
from choicelfd.data import TrialLibrary
from choicelfd.datasets import make_random_band
from choicelfd.options import InseparableOptions
from choicelfd.separability import inseparable_groups, local_separability
from choicelfd.teachers import record_library


@cache
def _consistent_library(seed: int) -> TrialLibrary:
    return record_library(50, seed, inconsistency=0.0)


def _share(groups: list, n: int) -> float:
    return sum(len(idx) for idx, _ in groups) / n


def _rule_3d(seed: int, n: int = 400, noise: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """A fixed rule on [0, 10)^3 (F left of x=4, else L above y=5, else R), sensed with noise."""
    rng = np.random.default_rng(seed)
    true = rng.uniform(0, 10, (n, 3))
    codes = np.where(true[:, 0] < 4, 0, np.where(true[:, 1] > 5, 1, 2))
    return true + rng.normal(0, noise, true.shape), codes


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_consistent_obstacle_teacher_gets_no_option_classes(seed: int) -> None:
    """50 trials of the consistent teacher: options hold at most 2% of the demonstrations."""
    lib = _consistent_library(seed)
    groups = choice_groups(lib.states, lib.actions)
    assert _share(groups, len(lib.actions)) <= 0.02


def test_library_method_invents_choices_for_the_consistent_teacher() -> None:
    """The reference the test above must beat: the k-NN test alone reads noise as choice."""
    lib = _consistent_library(2)
    local_only = ConfidencePolicy(random_state=0, options=InseparableOptions(confirm=None))
    policy = local_only.fit(lib.states, lib.actions)
    assert sum(len(o.indices) for o in policy.option_classes_) / len(lib.actions) > 0.05
    assert choice_groups(lib.states, lib.actions) == []


@pytest.mark.parametrize("seed", range(4))
def test_fixed_rule_teacher_gets_no_option_classes(seed: int) -> None:
    X, codes = _rule_3d(seed)
    assert _share(choice_groups(X, codes), len(codes)) <= 0.05


def test_random_band_forms_one_option() -> None:
    X, y, band = make_random_band(random_state=3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    groups = choice_groups(X, codes)
    assert [acts for _, acts in groups] == [frozenset({1, 2})]
    idx = groups[0][0]
    assert band[idx].all()
    assert idx.size >= 0.85 * band.sum()


@pytest.mark.parametrize("seed", [0, 2, 3])
def test_local_pairs_split_two_conflicts(seed: int) -> None:
    """F or L at random on the left of a strip, F or R on its right: one option each."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(0, 10, 240), rng.uniform(0, 2, 240)])
    coin = rng.integers(0, 2, 240).astype(bool)
    codes = np.where(coin, 0, np.where(X[:, 0] < 5, 1, 2))
    groups = choice_groups(X, codes, local_pairs=True)
    idx = np.concatenate([g for g, _ in groups])
    assert len(np.unique(idx)) == len(idx)
    acts = [a for _, a in groups]
    assert (
        {frozenset({0, 1}), frozenset({0, 2})}
        <= set(acts)
        <= {
            frozenset({0, 1}),
            frozenset({0, 2}),
        }
    )
    for g, a in groups:
        if a == frozenset({0, 1}):
            assert (X[g, 0] < 5.5).all()
        else:
            assert (X[g, 0] > 4.5).all()
    covered = np.isin(np.arange(len(codes)), idx)
    assert covered.mean() > 0.8


def test_confirm_choices_drops_a_false_option_and_keeps_a_real_one() -> None:
    X, codes = _rule_3d(0)
    sep = local_separability(X, codes, 12)
    candidates = inseparable_groups(X, codes, sep, radius=None)
    assert _share(confirm_choices(X, codes, candidates), len(codes)) <= 0.05
    Xb, y, band = make_random_band(random_state=3)
    cb = np.select([y == "F", y == "L"], [0, 1], 2)
    kept = confirm_choices(Xb, cb, [(np.flatnonzero(band), frozenset({1, 2}))])
    assert [a for _, a in kept] == [frozenset({1, 2})]


def test_gradient_pvalue_tells_a_boundary_from_a_coin() -> None:
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (200, 2))
    boundary = (X[:, 0] + rng.normal(0, 0.1, 200) > 0.5).astype(int)
    coin = rng.integers(0, 2, 200)
    assert gradient_pvalue(X, boundary) < 1e-6
    assert gradient_pvalue(X, coin) > 0.01


def test_bad_input_is_refused() -> None:
    X, y, _ = make_random_band(30, 30, random_state=0)
    codes = (y != "F").astype(int)
    with pytest.raises(ValueError, match="codes"):
        choice_groups(X, codes[:-1])
    with pytest.raises(ValueError, match="alpha"):
        choice_groups(X, codes, alpha=1.5)
    assert choice_groups(X, np.zeros(len(codes), dtype=int)) == []


def _sharp_rule(seed: int, n: int = 400, d: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """A rule on exact features in ``d`` dimensions (a threshold on the first, another on the
    second): no noise, no choice anywhere."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, d))
    return X, np.where(X[:, 0] < 0.5, 0, np.where(X[:, 1] < 0.3, 1, 2))


@pytest.mark.parametrize("seed", range(3))
def test_a_forest_refuses_the_options_a_sharp_rule_gets_from_the_local_test(seed: int) -> None:
    X, codes = _sharp_rule(seed)
    candidates = inseparable_groups(X, codes, local_separability(X, codes, 12), radius=None)
    assert _share(candidates, len(codes)) > 0.05  # sparse 9-D neighbourhoods read as choice
    kept = confirm_pairs(
        X, codes, candidates, votes=out_of_bag_votes(X, codes, seed=seed), alpha=0.01
    )
    assert _share(kept, len(codes)) <= 0.02


def test_a_forest_keeps_a_real_choice() -> None:
    X, y, band = make_random_band(random_state=3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    votes = out_of_bag_votes(X, codes, seed=0)
    assert np.isfinite(votes).all(axis=1).mean() > 0.95
    kept = confirm_pairs(X, codes, [(np.flatnonzero(band), frozenset({1, 2}))], votes=votes)
    assert [a for _, a in kept] == [frozenset({1, 2})]
    assert kept[0][0].size == band.sum()


def _grid_trials(seed: int, choice: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Twenty trials along a corridor of cells 0..9 (row 0); on cells 4-6 the action is a coin
    toss per trial (``choice``) or, instead, fixed by the cell but each cell visited once."""
    rng = np.random.default_rng(seed)
    X, codes, trials = [], [], []
    for t in range(20):
        for x in range(10):
            if 4 <= x <= 6:
                if choice:
                    a = int(rng.integers(1, 3))
                else:
                    if t != x:  # one trial only passes each of these cells
                        continue
                    a = 1 + x % 2
            else:
                a = 0
            X.append([x, 0.0])
            codes.append(a)
            trials.append(t)
    return np.array(X), np.array(codes), np.array(trials)


def test_coincidence_keeps_choices_shown_at_the_same_state_by_different_trials() -> None:
    X, codes, trials = _grid_trials(0, choice=True)
    region = np.flatnonzero(codes > 0)
    assert discrete_states(X)
    radius = 0.0  # the same cell
    kept = confirm_pairs(X, codes, [(region, frozenset({1, 2}))], trials=trials, radius=radius)
    assert [a for _, a in kept] == [frozenset({1, 2})]
    # the same labels, all from one trial, are that trial's rule: nothing coincides
    assert (
        confirm_pairs(
            X, codes, [(region, frozenset({1, 2}))], trials=np.zeros_like(trials), radius=radius
        )
        == []
    )


def test_coincidence_refuses_disagreements_between_states_that_never_coincide() -> None:
    X, codes, trials = _grid_trials(0, choice=False)
    region = np.flatnonzero(codes > 0)
    assert np.unique(codes[region]).tolist() == [1, 2]
    radius = 0.0
    assert (
        confirm_pairs(X, codes, [(region, frozenset({1, 2}))], trials=trials, radius=radius) == []
    )


def test_grid_states_are_discrete_and_sensed_ones_are_not() -> None:
    X, _, _ = _grid_trials(0, choice=True)
    assert discrete_states(X)
    assert not discrete_states(X + np.random.default_rng(0).normal(0, 0.01, X.shape))
    assert not discrete_states(X[:1])


def test_coincident_radius_is_half_a_step_within_a_trial() -> None:
    X = np.array([[0.0, 0], [1, 0], [2, 0], [0, 0.2], [1, 0.2], [1, 0.2]])
    assert coincident_radius(X, [0, 0, 0, 1, 1, 1]) == 0.5  # repeats are not steps
    assert coincident_radius(X[:2], [0, 1]) == 0.0  # no trial of two distinct states


@pytest.mark.parametrize(("n", "d", "n_codes"), [(30, 2, 2), (400, 3, 4), (60, 1, 2)])
def test_out_of_bag_votes_are_shares_of_the_trees_that_did_not_see_a_point(n, d, n_codes):
    # Each row with an estimate is a distribution over the codes; a point every tree drew has
    # a row of NaN; a seed gives the same votes again; a sharp rule is predicted out of bag.
    rng = np.random.default_rng(n + d)
    X = rng.normal(size=(n, d))
    codes = np.digitize(X[:, 0], np.quantile(X[:, 0], np.linspace(0, 1, n_codes + 1)[1:-1]))
    votes = out_of_bag_votes(X, codes, seed=11)
    assert votes.shape == (n, n_codes)
    known = np.isfinite(votes).all(axis=1)
    assert np.isnan(votes[~known]).all()
    np.testing.assert_allclose(votes[known].sum(axis=1), 1.0)
    np.testing.assert_array_equal(out_of_bag_votes(X, codes, seed=11), votes)
    right = votes[known, codes[known]] > 0.5
    assert right.mean() > 0.8


def _band_corrections(band: np.ndarray, codes: np.ndarray, share: float) -> np.ndarray:
    """``corrects`` for a random band: that ``share`` of the band's points corrected the
    band's other sidestep into theirs (``-1``: corrected nothing)."""
    corrects = np.full(codes.size, -1, dtype=np.intp)
    idx = np.flatnonzero(band)
    hit = idx[: int(share * idx.size)]
    corrects[hit] = 3 - codes[hit]  # 1 <-> 2
    return corrects


def test_corrections_between_an_options_actions_refuse_it() -> None:
    X, y, band = make_random_band(random_state=3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    option = [(np.flatnonzero(band), frozenset({1, 2}))]
    # No corrections, or corrections into other actions: the choice stands.
    assert [a for _, a in confirm_pairs(X, codes, option)] == [frozenset({1, 2})]
    none = np.full(codes.size, -1, dtype=np.intp)
    assert [a for _, a in confirm_pairs(X, codes, option, corrects=none)] == [frozenset({1, 2})]
    other = none.copy()
    other[np.flatnonzero(band)[:20]] = 0  # Forward corrected into a sidestep: not this pair
    assert [a for _, a in confirm_pairs(X, codes, option, corrects=other)] == [frozenset({1, 2})]
    # The teacher rejected one sidestep for the other: not a choice.
    rejected = _band_corrections(band, codes, 0.2)
    assert confirm_pairs(X, codes, option, corrects=rejected) == []
    # min_size of them are tolerated (a rim of the region, a teacher's slip)
    few = none.copy()
    few[np.flatnonzero(band)[:3]] = rejected[np.flatnonzero(band)[:3]]
    assert [a for _, a in confirm_pairs(X, codes, option, corrects=few, min_size=3)] == [
        frozenset({1, 2})
    ]


def test_the_policy_reads_corrections_unless_told_not_to() -> None:
    X, y, band = make_random_band(random_state=3)
    codes = np.select([y == "F", y == "L"], [0, 1], 2)
    names = np.array(["F", "L", "R"])
    rejected = _band_corrections(band, codes, 0.3)
    corrects = [None if c < 0 else str(names[c]) for c in rejected]
    kw = {"random_state": 0, "classifier": None}
    plain = ConfidencePolicy(**kw).fit(X, y)
    assert any(o.actions == frozenset({"L", "R"}) for o in plain.option_classes_)
    told = ConfidencePolicy(**kw).fit(X, y, corrects=corrects)
    assert not any({"L", "R"} <= o.actions for o in told.option_classes_)
    deaf = ConfidencePolicy(options=InseparableOptions(corrections=False), **kw)
    deaf.fit(X, y, corrects=corrects)
    assert [o.actions for o in deaf.option_classes_] == [o.actions for o in plain.option_classes_]
    # an action never demonstrated, or none, corrects nothing an option could hold
    odd = ConfidencePolicy(**kw).fit(X, y, corrects=["U"] * len(y))
    assert [o.actions for o in odd.option_classes_] == [o.actions for o in plain.option_classes_]


def test_bad_corrections_are_refused_by_name() -> None:
    X, y, _ = make_random_band(random_state=3)
    with pytest.raises(ValueError, match=r"corrects must give one entry per demonstration"):
        ConfidencePolicy().fit(X, y, corrects=[None] * (len(y) - 1))
    with pytest.raises(TypeError, match=r"corrects\[0\] must be an action"):
        ConfidencePolicy().fit(X, y, corrects=[["L"]] + [None] * (len(y) - 1))
    with pytest.raises(TypeError, match=r"corrects must be a sequence"):
        ConfidencePolicy().fit(X, y, corrects="L")


def test_a_retrain_reads_the_forest_it_grew_beside_the_option_free_fit(monkeypatch) -> None:
    # A cache whose last fit read the out-of-bag votes has the next fit grow them in a thread
    # (InseparableOptions.prepare) while the mixtures are fitted: the policy is the one fitted
    # without a cache, the thread's votes are the ones read, and votes started for other
    # arrays are never read.
    import threading

    import choicelfd.options.inseparable as options_module
    from choicelfd.accel.cache import FitCache

    # enough point-features (demonstrations x features) for the forest to grow in a thread
    X, y, _ = make_random_band(2100, 2100, random_state=3)
    assert X.size >= options_module._PREFETCH_FROM
    grown: list[tuple[int, str]] = []
    real = options_module.out_of_bag_votes

    def counted(*args, **kwargs):
        grown.append((len(args[0]), threading.current_thread().name))
        return real(*args, **kwargs)

    monkeypatch.setattr(options_module, "out_of_bag_votes", counted)
    kw = {"random_state": 0, "classifier": None}
    cache = FitCache()
    ConfidencePolicy(**kw).fit(X[:-1], y[:-1], fit_cache=cache)
    assert cache.read_votes and cache.pending_votes is None
    fitted = ConfidencePolicy(**kw).fit(X, y, fit_cache=cache)
    assert cache.pending_votes is None and cache.read_votes
    (first, here), (second, there) = grown  # one forest each, the second in the thread
    assert (first, second) == (len(X) - 1, len(X))
    assert here == threading.current_thread().name and there.startswith("choicelfd-forest")
    plain = ConfidencePolicy(**kw).fit(X, y)
    assert fitted.label_names_ == plain.label_names_
    assert [o.indices.tolist() for o in fitted.option_classes_] == [
        o.indices.tolist() for o in plain.option_classes_
    ]
    np.testing.assert_array_equal(fitted.thresholds_, plain.thresholds_)

    class Unread:
        def result(self):
            raise AssertionError("votes started for other arrays were read")

    codes = np.zeros(len(X), dtype=np.intp)
    codes[2100:] = 1
    cache.pending_votes = (X.copy(), codes, 0, Unread())
    np.testing.assert_array_equal(options_module._votes(X, codes, 0, cache), real(X, codes, seed=0))
    assert cache.pending_votes is None
    # A fit whose last one did not read the votes starts no thread.
    cache.read_votes = False
    options_module.InseparableOptions().prepare(X, codes, seed=0, cache=cache)
    assert cache.pending_votes is None


def test_coincident_points_are_counted_as_ball_by_ball() -> None:
    # The same-place count from all pairs at once equals one ball query per point.
    from scipy.spatial import cKDTree

    from choicelfd.choice_regions import _coincident

    def per_point(X, codes, trial, pts, radius):
        if pts.size < 2:
            return 0
        reach = radius * (1 + 1e-9) + 1e-12 * max(1.0, float(np.abs(X[pts]).max()))
        near = cKDTree(X[pts]).query_ball_point(X[pts], reach)
        lab, tri = codes[pts], trial[pts]
        return sum(
            bool(((lab[js] != lab[i]) & (tri[js] != tri[i])).any())
            for i, js in enumerate(np.asarray(js, dtype=np.intp) for js in near)
        )

    rng = np.random.default_rng(8)
    for case in range(120):
        n = int(rng.integers(1, 300))
        X = rng.uniform(0, 10, (n, int(rng.integers(1, 4))))
        if case % 3 == 0:
            X = np.round(X)  # states that recur exactly
        codes, trial = rng.integers(0, 3, n), rng.integers(0, 6, n)
        pts = np.sort(rng.choice(n, size=int(rng.integers(0, n + 1)), replace=False))
        radius = float(rng.choice([0.0, 0.3, 1.0]))
        assert _coincident(X, codes, trial, pts, radius) == per_point(X, codes, trial, pts, radius)
