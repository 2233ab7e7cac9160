"""Option classes where the teacher really chose: conflicts whose action shares do not change.

Two things make demonstrations conflict. Where the teacher chooses among equivalent actions
(paper, section V), the same state gets different actions in different trials, and the actions'
shares stay the same across the region of the choice. Where the teacher follows a sharp rule,
sensor noise blurs its boundary: neighbouring states also carry different actions, but one
action gives way to the other across the strip, so a classifier fitted to the conflicting points
finds a gradient. The local k-NN test of :mod:`choicelfd.separability` reads both as choice;
:func:`choice_groups` tests the conflict at the scale of the whole region instead:

1. *Conflict points*: points whose near neighbourhood holds another action.
2. *Regions*: connected components of the conflict points, linked through those neighbourhoods.
3. For each pair of actions in a region: *undecidable* when the region holds too few of them for
   even a perfect classifier to beat the majority share (``majority ** n > alpha``; no option,
   the robot keeps asking, which brings the data that decide); *separable* when a
   likelihood-ratio test finds the shares changing across the points (:func:`gradient_pvalue`
   at most ``alpha``: a rule's boundary); *inseparable*, a choice, otherwise.
4. Each maximal set of pairwise inseparable actions is an option class over the region's points
   of those actions.

:func:`confirm_choices` applies steps 3-4 to candidate options found by any other method.
"""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from scipy.stats import binom, chi2

from choicelfd.classifiers.select import discrete_states
from choicelfd.separability import _among, _components_within, _distinct

__all__ = [
    "choice_groups",
    "coincident_radius",
    "confirm_choices",
    "confirm_pairs",
    "gradient_pvalue",
    "out_of_bag_votes",
    "same_place_radius",
]

Group = tuple[NDArray[np.intp], frozenset[int]]


def _components(neighbours: NDArray[np.intp], idx: NDArray[np.intp]) -> list[NDArray[np.intp]]:
    """Connected components of the points ``idx``, linked when one is the other's neighbour."""
    return _components_within(neighbours, idx) if idx.size else []


def _features(X: NDArray[np.float64], mean: NDArray, scale: NDArray, degree: int) -> NDArray:
    Z = (X - mean) / scale
    cols = [Z]
    if degree >= 2:
        d = Z.shape[1]
        cols.append(np.column_stack([Z[:, i] * Z[:, j] for i in range(d) for j in range(i, d)]))
    return np.hstack(cols)


def gradient_pvalue(X: ArrayLike, codes: ArrayLike, degree: int = 1, C: float = 1e4) -> float:
    """p-value of a likelihood-ratio test that the actions' shares change across the points.

    A logistic regression on the standardised states (``degree`` 1: linear; 2: with the
    quadratic terms too; ``C``: its inverse regularisation, large for a plain maximum-likelihood
    fit) against the constant shares, chi-squared with (number of features) x
    ``(n_actions - 1)`` degrees of freedom. Small where one
    action gives way to another across the points (a rule's boundary, blurred by noise); large
    where the shares are the same throughout (a choice).
    """
    from sklearn.linear_model import LogisticRegression

    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(codes, dtype=np.intp)
    acts, cnt = np.unique(y, return_counts=True)
    if acts.size < 2:
        return 1.0
    sd = X.std(axis=0)
    Z = _features(X, X.mean(axis=0), np.where(sd > 0, sd, 1.0), degree)
    l0 = float((cnt * np.log(cnt / cnt.sum())).sum())
    clf = LogisticRegression(C=C, max_iter=1000).fit(Z, y)
    pr = clf.predict_proba(Z)[np.arange(y.size), np.searchsorted(clf.classes_, y)]
    l1 = float(np.log(np.clip(pr, 1e-12, 1.0)).sum())
    return float(chi2.sf(max(0.0, 2.0 * (l1 - l0)), Z.shape[1] * (acts.size - 1)))


def choice_groups(
    X: ArrayLike,
    codes: ArrayLike,
    *,
    k: int = 12,
    near: int | None = None,
    alpha: float = 0.05,
    degree: int = 1,
    min_size: int = 3,
    max_distance: float | None = None,
    link_scale: float | None = None,
    local_pairs: bool = False,
) -> list[Group]:
    """Option classes of the demonstrations ``(X, codes)``: conflicts with no gradient.

    1. Conflict points: one of the ``near`` nearest demonstrations carries another action.
    2. Regions: connected components of the conflict points through those neighbours.
    3. For each pair of actions in a region, on the region's points of the two:

       - *undecidable* when even a perfect classifier could not beat the majority share at
         level ``alpha`` (``majority ** n > alpha``): too few points to tell a rule from a
         choice, so no option (the robot keeps asking, which brings the data to decide);
       - *separable* when their shares change across the region (:func:`gradient_pvalue` at
         most ``alpha``): one gives way to the other, a rule's boundary blurred by noise;
       - *inseparable* otherwise: the teacher chose between them.

    4. Every maximal set of pairwise inseparable actions is an option (largest first), over the
       region's points of those actions not already in an earlier option.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
    codes : array-like of int, shape (n_samples,)
        Each point's demonstrated action, as an integer code.
    k : int, default=12
        Neighbourhood size (only ``near`` of them define conflict and regions).
    near : int or None, default=None
        ``None`` uses ``max(3, k // 3)``.
    alpha : float, default=0.05
        Level of both the undecidable rule and the gradient test.
    degree : {1, 2}, default=1
        Features of :func:`gradient_pvalue`.
    min_size : int, default=3
        An option needs more than this many points.
    max_distance : float or None, default=None
        Neighbours farther than this do not count (sparse data stay local).
    link_scale : float or None, default=None
        If given, ``max_distance`` is at most this many mean nearest-neighbour distances.
    local_pairs : bool, default=False
        Test each pair only on its own conflict (points of one with the other among their near
        neighbours): one region with two conflicts (F or L on one side, F or R on the other)
        becomes two options instead of none.

    Returns
    -------
    list of (indices, frozenset of action codes)
        The points of each option class and the actions it offers, in the form of
        :func:`~choicelfd.separability.inseparable_groups`.
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    n = X.shape[0]
    if X.ndim != 2 or codes.shape != (n,):
        raise ValueError(f"X must be (n, d) and codes (n,); got {X.shape} and {codes.shape}")
    if not 0 < float(alpha) < 1:
        raise ValueError(f"alpha must be in (0, 1); got {alpha!r}")
    if n <= min_size or np.unique(codes).size < 2:
        return []
    m = min(n, (max(3, int(k) // 3) if near is None else int(near)) + 1)
    dist, nb = cKDTree(X).query(X, k=m)
    nb = np.asarray(nb, dtype=np.intp).reshape(n, m)
    dist = np.asarray(dist).reshape(n, m)
    if link_scale is not None:
        bound = float(link_scale) * float(dist[:, 1].mean())
        max_distance = bound if max_distance is None else min(max_distance, bound)
    if max_distance is not None:
        far = dist > max_distance
        far[:, 0] = False
        nb = np.where(far, nb[:, :1], nb)
    lab = codes[nb]
    conflict = (lab != lab[:, :1]).any(axis=1)
    groups: list[Group] = []
    for region in _components(nb, np.flatnonzero(conflict)):
        groups.extend(_region_choices(X, codes, region, nb, alpha, degree, min_size, local_pairs))
    return groups


def _region_choices(
    X: NDArray[np.float64],
    codes: NDArray[np.intp],
    region: NDArray[np.intp],
    nb: NDArray[np.intp],
    alpha: float,
    degree: int,
    min_size: int,
    local_pairs: bool,
) -> list[Group]:
    """The options of one region: its pairwise inseparable sets of actions and their points.

    A pair ``(a, b)`` is tested on the region's points of ``a`` and ``b``; with ``local_pairs``
    only on its own conflict: the points of ``a`` with a ``b`` among their near neighbours
    ``nb``, and those of ``b`` with an ``a``. Every maximal set of
    pairwise inseparable actions is an option (largest first), holding the points of its pairs'
    conflicts not already in an earlier option.
    """
    acts = _distinct(codes[region])
    if region.size <= min_size or acts.size < 2:
        return []
    nb_codes = codes[nb[region]]
    own = codes[region]
    pair_points: dict[tuple[int, ...], NDArray[np.intp]] = {}
    for a, b in combinations(acts.tolist(), 2):
        sel = np.isin(own, (a, b))
        if local_pairs:
            sel &= ((own == a) & (nb_codes == b).any(axis=1)) | (
                (own == b) & (nb_codes == a).any(axis=1)
            )
        test = region[sel]
        if test.size <= min_size or _distinct(codes[test]).size < 2:
            continue
        majority = np.bincount(codes[test]).max() / test.size
        if majority**test.size > alpha:
            continue  # too few to tell a rule from a choice
        if gradient_pvalue(X[test], codes[test], degree) > alpha:
            pair_points[(a, b)] = test
    return _pairwise_options(acts, pair_points, codes, min_size)


def _pairwise_options(
    acts: NDArray[np.intp],
    pair_points: dict[tuple[int, ...], NDArray[np.intp]],
    codes: NDArray[np.intp],
    min_size: int,
) -> list[Group]:
    """Every maximal set of pairwise inseparable actions (largest first) as an option, holding
    the points of its pairs not already in an earlier option."""
    cliques: list[tuple[int, ...]] = []
    for size in range(acts.size, 1, -1):
        for subset in combinations(acts.tolist(), size):
            if all(p in pair_points for p in combinations(subset, 2)) and not any(
                set(subset) <= set(c) for c in cliques
            ):
                cliques.append(subset)
    out: list[Group] = []
    used = np.zeros(codes.size, dtype=bool)
    for subset in cliques:
        pts = np.unique(np.concatenate([pair_points[p] for p in combinations(subset, 2)]))
        pts = pts[~used[pts]]
        present = frozenset(_distinct(codes[pts]).tolist())
        if pts.size > min_size and len(present) > 1:
            out.append((pts, present))
            used[pts] = True
    return out


def confirm_choices(
    X: ArrayLike,
    codes: ArrayLike,
    groups: list[Group],
    *,
    k: int = 12,
    alpha: float = 0.05,
    degree: int = 1,
    min_size: int = 3,
    local_pairs: bool = False,
) -> list[Group]:
    """Keep of each candidate option only the actions the data show to be a choice there.

    Each candidate (from any option finder, e.g.
    :func:`~choicelfd.separability.inseparable_groups`) is tested pair by pair on its own points
    as :func:`choice_groups` tests a region: a pair is a choice when there are enough points to
    have seen a rule (``majority ** n <= alpha``) and their shares do not change across the
    points (:func:`gradient_pvalue` above ``alpha``). The option keeps the largest set of
    pairwise inseparable actions and the points of those actions; a candidate with none is
    dropped.
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    n = X.shape[0]
    m = min(n, max(3, int(k) // 3) + 1)
    _, nb = cKDTree(X).query(X, k=m)
    nb = np.asarray(nb, dtype=np.intp).reshape(n, m)
    out: list[Group] = []
    for idx, acts_set in groups:
        idx = np.asarray(idx, dtype=np.intp)
        idx = idx[np.isin(codes[idx], sorted(acts_set))]
        out.extend(_region_choices(X, codes, idx, nb, alpha, degree, min_size, local_pairs))
    return out


def out_of_bag_votes(
    X: ArrayLike, codes: ArrayLike, *, n_estimators: int = 10, seed: int | None = 0
) -> NDArray[np.float64]:
    """``(n_samples, max(codes) + 1)``: each point's action shares among the trees of a random
    forest that did not see it; a row of NaN for a point every tree saw.

    These are predictions made without the point itself, by a classifier flexible enough to
    follow a sharp rule in any number of dimensions: what :func:`confirm_pairs` reads. Ten
    trees, as the policy retrains after every demonstration (on the random bands of
    ``make_choice_band`` 10 and 25 trees kept the same options; the cost is in the docs,
    Performance).
    """
    import warnings

    from sklearn.ensemble import RandomForestClassifier

    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    forest = RandomForestClassifier(
        n_estimators=int(n_estimators), oob_score=True, random_state=seed, n_jobs=1
    )
    with warnings.catch_warnings():
        # a point every tree saw has no out-of-bag estimate: its row is NaN below
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        forest.fit(X, codes)
    oob = np.asarray(forest.oob_decision_function_, dtype=np.float64)
    votes = np.full((codes.size, int(codes.max()) + 1), np.nan)
    votes[:, forest.classes_] = oob
    votes[~np.isfinite(oob).all(axis=1) | (oob.sum(axis=1) == 0)] = np.nan
    return votes


def coincident_radius(X: ArrayLike, trials: ArrayLike) -> float:
    """How near two trials' states come when they pass the same place: half the typical step
    within a trial.

    The step is the median distance from a demonstration to the nearest other (not identical)
    demonstration of its own trial; two trials that pass the same place come within half a step
    of each other. 0 when no trial holds two distinct states.
    """
    X = np.asarray(X, dtype=np.float64)
    trial = np.unique(np.asarray(trials), return_inverse=True)[1].ravel()
    steps: list[NDArray[np.float64]] = []
    for t in np.unique(trial):
        points = X[trial == t]
        if points.shape[0] < 2:
            continue
        nearest = cKDTree(points).query(points, k=2)[0][:, 1]
        if not (nearest > 0).all():  # a repeated state: distances to distinct states
            rows, inverse = np.unique(points, axis=0, return_inverse=True)
            if rows.shape[0] < 2:
                continue
            nearest = cKDTree(rows).query(rows, k=2)[0][:, 1][inverse.ravel()]
        steps.append(nearest)
    return 0.5 * float(np.median(np.concatenate(steps))) if steps else 0.0


def same_place_radius(X: NDArray[np.float64], groups: NDArray[Any] | None, spacing: float) -> float:
    """How near two states must be to be "the same place": the same state where states are
    discrete, else half a trial's typical step (half the mean nearest-neighbour distance
    without trials)."""
    if discrete_states(X):
        return 0.0
    if groups is not None and np.unique(groups).size >= 2:
        return float(coincident_radius(X, groups))
    return 0.5 * float(spacing)


def confirm_pairs(
    X: ArrayLike,
    codes: ArrayLike,
    groups: list[Group],
    *,
    votes: NDArray[np.float64] | None = None,
    core: NDArray[np.bool_] | None = None,
    trials: ArrayLike | None = None,
    radius: float | None = None,
    corrects: NDArray[np.intp] | None = None,
    alpha: float = 0.05,
    min_size: int = 3,
) -> list[Group]:
    """Keep of each candidate option only the pairs of actions the data show to be a choice.

    A pair ``(a, b)`` of a candidate's actions, on its points of the two, must pass both tests
    that are asked for:

    - *a classifier cannot tell them apart* (``votes``, from :func:`out_of_bag_votes`): the
      share a classifier that never saw a point puts on the point's own action beats the
      other's on ``c`` of the ``n`` points with an estimate (ties count half). Where the
      teacher chose, the label is independent of the state and no classifier beats always
      naming the majority;
      where a rule decides (a sharp boundary in the features), it does. The pair is a rule when
      ``c`` beats the majority share with one-sided binomial p-value at most ``alpha``. Only
      the points of ``core`` count, if given (the points in local conflict: a candidate's rim
      of clean ground is predictable whether or not its heart is a choice);
    - *they were shown at the same place* (``radius``: 0, the same state, where
      :func:`~choicelfd.classifiers.select.discrete_states` holds; else e.g.
      :func:`coincident_radius`): more than ``min_size`` of the points have a demonstration
      of the other action, from another trial (``trials``; without them, any other point),
      within ``radius``. Where the teacher chose, two trials passing the same
      state show different actions there; scattered disagreements between states that never
      coincide are a rule the data are too thin to show, not a choice;
    - *the teacher did not correct one into the other* (``corrects``: each point's code of the
      action it corrected, -1 for none): at most ``min_size`` of the points are corrections
      of ``a`` into ``b`` or of ``b`` into ``a``. A correction says the rejected action is
      not right at that state; a teacher who accepts every right action never corrects
      either action of a real choice.

    The option keeps every maximal set of pairwise kept actions (largest first); a candidate
    with none is dropped.
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    n = codes.size
    trial = np.arange(n) if trials is None else np.asarray(trials)
    known = None if votes is None else np.asarray(np.isfinite(votes).all(axis=1), dtype=bool)
    if known is not None and core is not None:
        known = known & np.asarray(core, dtype=bool)
    # First every pair's points and its forest statistics, then one vectorised binomial tail
    # for all of them: scipy's per-call cost made most of a retrain's confirmation otherwise (the
    # same values; docs, Performance).
    pairs: list[tuple[tuple[int, int], NDArray[np.intp]]] = []
    tests: list[tuple[int, int, float]] = []  # (correct, points, majority share) per pair
    group_acts: list[NDArray[np.intp]] = []
    starts = [0]  # the pairs of group g are pairs[starts[g]:starts[g + 1]]
    for idx, acts_set in groups:
        idx = np.asarray(idx, dtype=np.intp)
        acts = np.array(sorted(acts_set), dtype=np.intp)
        group_acts.append(acts)
        idx = idx[_among(codes[idx], acts)]
        for a, b in combinations(acts.tolist(), 2):
            pts = idx[_among(codes[idx], (a, b))]
            pairs.append(((a, b), pts))
            test = pts[:0] if votes is None or known is None else pts[known[pts]]
            if votes is None or not test.size:  # no forest evidence on this pair
                tests.append((0, 0, 0.0))
                continue
            own = votes[test, codes[test]]
            other = votes[test, np.where(codes[test] == a, b, a)]
            correct = int(np.floor((own > other).sum() + 0.5 * (own == other).sum()))
            majority = float(np.bincount(codes[test]).max()) / test.size
            tests.append((correct, int(test.size), majority))
        starts.append(len(pairs))
    stats = np.array(tests, dtype=np.float64).reshape(-1, 3)
    tested = stats[:, 1] > 0
    separated = np.zeros(len(pairs), dtype=bool)
    if tested.any():
        p_value = binom.sf(stats[tested, 0] - 1, stats[tested, 1], stats[tested, 2])
        separated[tested] = p_value <= alpha
    out: list[Group] = []
    for g, acts in enumerate(group_acts):
        pair_points: dict[tuple[int, ...], NDArray[np.intp]] = {}
        for i in range(starts[g], starts[g + 1]):
            pair, pts = pairs[i]
            if separated[i]:
                continue  # a classifier separates them: a rule's boundary
            if radius is not None and _coincident(X, codes, trial, pts, radius) <= min_size:
                continue  # never shown at the same place
            if corrects is not None and _corrected_between(codes, corrects, pts, pair) > min_size:
                continue  # the teacher rejected one of the two for the other here
            pair_points[pair] = pts
        out.extend(_pairwise_options(acts, pair_points, codes, min_size))
    return out


def _corrected_between(
    codes: NDArray[np.intp],
    corrects: NDArray[np.intp],
    pts: NDArray[np.intp],
    pair: tuple[int, int],
) -> int:
    """How many of ``pts`` are corrections of one action of ``pair`` into the other."""
    rejected = corrects[pts]  # -1: corrected nothing
    a, b = pair
    return int(np.count_nonzero(((rejected == a) | (rejected == b)) & (rejected != codes[pts])))


def _coincident(
    X: NDArray[np.float64],
    codes: NDArray[np.intp],
    trial: NDArray[Any],
    pts: NDArray[np.intp],
    radius: float,
) -> int:
    """How many of ``pts`` have a point of ``pts`` with another action, from another trial,
    within ``radius``."""
    if pts.size < 2:
        return 0
    reach = radius * (1 + 1e-9) + 1e-12 * max(1.0, float(np.abs(X[pts]).max()))
    # Every pair within reach at once (the ball of each point, less itself, as pairs), rather
    # than one ball query and a Python step per point.
    pairs = cKDTree(X[pts]).query_pairs(reach, output_type="ndarray")
    if not pairs.size:
        return 0
    i, j = pairs[:, 0], pairs[:, 1]
    lab, tri = codes[pts], trial[pts]
    shown = (lab[i] != lab[j]) & (tri[i] != tri[j])
    hit = np.zeros(pts.size, dtype=bool)
    hit[i[shown]] = True
    hit[j[shown]] = True
    return int(hit.sum())
