"""NearestIndex answers as its straightforward twin, by every route (tests/twins.py).

The route is chosen by the ``algorithm`` parameter only; "auto" follows its fixed rule.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import twins
from choicelfd import ConfidencePolicy
from choicelfd.accel.cubes import Cubes
from choicelfd.accel.neighbours import NearestIndex, auto_algorithm
from choicelfd.datasets import make_random_band
from choicelfd.novelty import distinct_spacing

ROUTES = ("brute", "kd_tree", "pca_tree", "cubes")
#: The route of one state's query by each route: ``"pca_tree"`` answers one state by the tree.
ONE_STATE = {"pca_tree": "kd_tree"}


def _points(rng: np.random.Generator, n: int, d: int, ties: bool) -> np.ndarray:
    """Random points, or (``ties``) points on a small integer grid: equal distances, duplicates."""
    if ties:
        return rng.integers(0, 4, size=(n, d)).astype(np.float64)
    return rng.normal(size=(n, d)) * rng.uniform(0.5, 50, d)


def _states(rng: np.random.Generator, X: np.ndarray, radius: float) -> np.ndarray:
    """Demonstrated states, states near them, on the cubes' edges, exactly ``radius`` away along
    a feature, just outside the data's box, and far from everything."""
    d = X.shape[1]
    edges = X[:20].copy()
    edges[:, 0] = np.floor(edges[:, 0] / radius) * radius
    at_r = X[20:40].copy()
    at_r[:, -1] += radius
    outside = X.min(axis=0) - rng.uniform(0, 1.5 * radius, size=(20, d))
    return np.vstack(
        [
            X[40:60],
            X[60:80] + rng.normal(scale=radius, size=(20, d)),
            edges,
            at_r,
            outside,
            rng.normal(size=(10, d)) * 1e4,
        ]
    )


CASES = [(300, 2, False), (300, 2, True), (5000, 2, False), (3000, 3, True), (400, 1, False)]


@pytest.mark.parametrize(
    ("route", "n", "d", "ties"),
    [
        (r, *c)
        for r in ROUTES
        for c in [*CASES, (300, 8, False), (200, 32, False)]
        if r != "cubes" or c[1] <= 3
    ],
)
def test_every_route_gives_the_twins_neighbours_and_distances(rng, route, n, d, ties):
    X = _points(rng, n, d, ties)
    radius = 2.0 * distinct_spacing(X)
    index = NearestIndex(route).fit(X, radius=radius)
    assert (index.algorithm_, index.batch_algorithm_) == (ONE_STATE.get(route, route), route)
    for q in _states(rng, X, radius):
        for eager in (False, True):
            query = index.query(q, 12, eager=eager)
            want_d, want_i = twins.kneighbors(X, q, 12)
            assert query.distance == pytest.approx(want_d[0], rel=1e-9, abs=1e-12)
            dist, idx = query.nearest()
            np.testing.assert_allclose(dist, want_d, rtol=1e-9, atol=1e-12)
            if not twins.ties_at_k(X, q, 12):
                assert set(idx.tolist()) == set(want_i.tolist())
            # another k, from the same query
            d3, _ = query.nearest(3)
            np.testing.assert_allclose(d3, want_d[:3], rtol=1e-9, atol=1e-12)


def _plane(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """Points spread along a plane turned through ``d`` features, with a little noise off it:
    what the principal-axes tree is for."""
    flat = np.hstack([rng.uniform(-5, 5, size=(n, 2)), rng.normal(scale=0.1, size=(n, d - 2))])
    return flat @ np.linalg.qr(rng.normal(size=(d, d)))[0] + 3.0


BATCH_CASES = [*CASES, (300, 8, True), (400, 16, "plane"), (200, 32, False)]


@pytest.mark.parametrize(
    ("route", "n", "d", "ties"),
    [(r, *c) for r in ROUTES for c in BATCH_CASES if r != "cubes" or c[1] <= 3],
)
def test_batch_distances_are_the_twins_within_the_bound(rng, route, n, d, ties):
    X = _plane(rng, n, d) if ties == "plane" else _points(rng, n, d, ties)
    radius = 2.0 * distinct_spacing(X)
    index = NearestIndex(route).fit(X, radius=radius)
    states = _states(rng, X, radius)
    states = np.vstack([states, rng.uniform(X.min(axis=0), X.max(axis=0), size=(3000, d))])
    bounded = index.distances(states, bound=radius)
    want = twins.nearest_distances(X, states, bound=radius)
    np.testing.assert_array_equal(np.isinf(bounded), np.isinf(want))
    near = np.isfinite(want)
    np.testing.assert_allclose(bounded[near], want[near], rtol=1e-9, atol=1e-12)
    assert 0 < near.sum() < len(states)
    assert (bounded[near & (want == 0)] == 0).all()  # a demonstrated state: exactly 0
    exact = index.distances(states)
    np.testing.assert_allclose(exact, twins.nearest_distances(X, states), rtol=1e-9)


@pytest.mark.parametrize("offset", [0.0, 1e6, -3e9])
def test_the_principal_axes_keep_states_at_the_bound_exactly(rng, offset):
    """Far from the origin, with a small spread, the rotated search loses no state within the
    bound by rounding: each is found, at its distance from the original features."""
    X = offset + _plane(rng, 400, 12) * 1e-3
    radius = 2.0 * distinct_spacing(X)
    at_r = X[:50].copy()
    at_r[:, 3] += radius
    states = np.vstack([at_r, X[50:100], X[100:150] + rng.normal(scale=radius, size=(50, 12))])
    got = NearestIndex("pca_tree").fit(X, radius=radius).distances(states, bound=radius)
    want = twins.nearest_distances(X, states, bound=radius)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-9)
    assert (got[50:100] == 0).all()


def test_a_batch_goes_to_the_tree_where_the_cubes_do_not_pay(rng):
    """A radius spanning the data (every point a candidate) or points too far apart to list
    their cubes: the tree answers, with the same distances."""
    X = _points(rng, 500, 2, ties=False)
    states = np.vstack([rng.normal(size=(3000, 2)) * 400, X[:100] + 0.01])
    wide = NearestIndex("cubes").fit(X, radius=4000.0)
    np.testing.assert_allclose(
        wide.distances(states, bound=4000.0),
        twins.nearest_distances(X, states, bound=4000.0),
        rtol=1e-9,
    )
    spread = np.vstack([rng.uniform(0, 1, size=(500, 2)), rng.uniform(1e4, 1e4 + 1, (500, 2))])
    far = NearestIndex("cubes").fit(spread, radius=0.2)
    probes = np.vstack([spread[:50] + 0.01, rng.uniform(0, 1, size=(50, 2))])
    np.testing.assert_allclose(
        far.distances(probes, bound=0.2),
        twins.nearest_distances(spread, probes, bound=0.2),
        rtol=1e-9,
    )


def test_cubes_index_only_what_they_can():
    X = np.random.default_rng(0).normal(size=(100, 2))
    assert Cubes.fits(X, 1.0)
    assert not Cubes.fits(np.hstack([X, X]), 1.0)  # four features: 81 neighbours
    assert not Cubes.fits(X, 0.0) and not Cubes.fits(X, float("inf"))
    assert not Cubes.fits(X * 1e300, 1e-300)  # cube numbers past 62 bits
    with pytest.raises(ValueError, match="at most 3 features"):
        NearestIndex("cubes").fit(np.hstack([X, X]), radius=1.0)
    with pytest.raises(ValueError, match="no radius"):
        NearestIndex("cubes").fit(X)
    with pytest.raises(ValueError, match="algorithm must be one of"):
        NearestIndex("ball_tree").fit(X)


def test_auto_follows_its_fixed_rule():
    assert auto_algorithm(1000, 2, 1.0) == ("brute", "cubes", "kd_tree")
    assert auto_algorithm(1000, 2, None) == ("brute", "kd_tree", "kd_tree")
    assert auto_algorithm(3000, 2, 1.0) == ("cubes", "cubes", "kd_tree")
    assert auto_algorithm(3000, 2, None) == ("kd_tree", "kd_tree", "kd_tree")
    assert auto_algorithm(20_000, 3, 1.0) == ("cubes", "cubes", "kd_tree")
    assert auto_algorithm(20_000, 3, None) == ("kd_tree", "kd_tree", "kd_tree")
    assert auto_algorithm(200, 32, 1.0) == ("brute", "pca_tree", "brute")
    assert auto_algorithm(20_000, 7, 1.0) == ("kd_tree", "kd_tree", "kd_tree")
    assert auto_algorithm(20_000, 8, None) == ("kd_tree", "pca_tree", "kd_tree")
    assert auto_algorithm(20_000, 16, 1.0) == ("kd_tree", "pca_tree", "kd_tree")
    assert auto_algorithm(20_000, 24, 1.0) == ("kd_tree", "pca_tree", "brute")
    assert auto_algorithm(20_001, 32, None).table == "kd_tree"
    X = np.random.default_rng(0).normal(size=(5000, 2))
    index = NearestIndex().fit(X, radius=0.1)
    assert (index.algorithm_, index.batch_algorithm_) == auto_algorithm(5000, 2, 0.1)[:2]


@pytest.mark.parametrize("route", ROUTES)
def test_a_pickled_index_rebuilds_what_it_reads(rng, route):
    X = _points(rng, 5000, 2, ties=False)
    index = NearestIndex(route).fit(X, radius=1.0)
    data = pickle.dumps(index)
    assert len(data) < X.nbytes + 2000  # the points, not the tree or the cubes
    loaded = pickle.loads(data)
    states = X[:30] + 0.1
    for q in states:
        assert loaded.query(q, 12).distance == index.query(q, 12).distance
    np.testing.assert_array_equal(
        loaded.distances(states, bound=1.0), index.distances(states, bound=1.0)
    )


def test_an_empty_index_finds_nothing():
    index = NearestIndex().fit(np.empty((0, 2)))
    assert index.query(np.zeros(2), 3).distance == float("inf")
    assert np.isinf(index.distances(np.zeros((4, 2)))).all()


def test_the_policy_takes_the_route_it_is_given():
    X, y = make_random_band(150, 150, random_state=0)[:2]
    for route in ("auto", *ROUTES):
        policy = ConfidencePolicy(neighbour_algorithm=route, random_state=0).fit(X, y)
        index = policy.neighbourhood_.index
        assert index is policy.novelty_.index
        one = auto_algorithm(300, 2, 1.0)[0] if route == "auto" else ONE_STATE.get(route, route)
        assert index.algorithm_ == one
    plain = ConfidencePolicy(distance_multiplier=None, neighbour_algorithm="kd_tree")
    assert plain.fit(X, y).neighbourhood_.index.algorithm_ == "kd_tree"
    with pytest.raises(ValueError, match="no radius"):
        ConfidencePolicy(distance_multiplier=None, neighbour_algorithm="cubes").fit(X, y)
    with pytest.raises(ValueError, match="neighbour_algorithm"):
        ConfidencePolicy(neighbour_algorithm="ball_tree").fit(X, y)
