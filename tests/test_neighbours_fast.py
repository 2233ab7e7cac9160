"""The nearest-neighbour fast paths equal the KD-tree computations they replace.

The scan's distances are cKDTree's to the bit; the incremental table, the geometry read from it
and the kept pairs equal a whole computation after every appended point, with ties and
duplicated points included; one decision's query gives the tree's neighbours.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from choicelfd import ConfidencePolicy
from choicelfd._distances import squared_distances, squared_distances_cols
from choicelfd.classifiers._cache import FitCache
from choicelfd.classifiers._fast import reference_path
from choicelfd.confidence import NoveltyTest, mean_nearest_neighbor_distance
from choicelfd.separability import (
    extend_ring,
    nearest_neighbours,
    neighbour_geometry,
)


def _points(rng: np.random.Generator, n: int, d: int, ties: bool) -> np.ndarray:
    """Random points, or (``ties``) points on a small integer grid: equal distances, duplicates."""
    if ties:
        return rng.integers(0, 4, size=(n, d)).astype(np.float64)
    return rng.normal(size=(n, d)) * rng.uniform(0.5, 50, d)


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5, 8, 13, 32])
def test_scan_distances_are_the_trees_to_the_bit(rng, d):
    X = _points(rng, 500, d, ties=False)
    queries = rng.normal(size=(20, d)) * 30
    dist, _ = cKDTree(X).query(queries, k=8)
    cols = np.ascontiguousarray(X.T)
    for q, expected in zip(queries, dist, strict=True):
        np.testing.assert_array_equal(np.sort(np.sqrt(squared_distances(X, q)))[:8], expected)
        np.testing.assert_array_equal(
            np.sort(np.sqrt(squared_distances_cols(cols, q)))[:8], expected
        )


@pytest.mark.parametrize(("d", "ties"), [(2, False), (8, False), (32, False), (2, True), (3, True)])
def test_incremental_table_equals_the_whole_after_every_point(rng, d, ties):
    X = _points(rng, 120, d, ties)
    k = 5
    table = None
    for n in range(1, X.shape[0] + 1):
        table = nearest_neighbours(X[:n], k, previous=table)
        whole = nearest_neighbours(X[:n], k)
        np.testing.assert_array_equal(table.distances, whole.distances)
        if not whole.ties:
            np.testing.assert_array_equal(table.neighbours, whole.neighbours)
            _, nb = cKDTree(X[:n]).query(X[:n], k=min(k + 1, n))
            np.testing.assert_array_equal(table.neighbours, np.reshape(nb, (n, -1)))
        assert table.mean_distance == mean_nearest_neighbor_distance(X[:n])


@pytest.mark.parametrize(("d", "ties"), [(2, False), (8, False), (2, True)])
def test_geometry_from_the_table_equals_the_whole(rng, d, ties):
    X = _points(rng, 150, d, ties)
    k, geometry, table = 6, None, None
    for n in range(20, X.shape[0] + 1):
        bound = 3.0 * mean_nearest_neighbor_distance(X[:n])
        table = nearest_neighbours(X[:n], k, previous=table)
        geometry = neighbour_geometry(X[:n], k, bound, geometry, table=table)
        whole = neighbour_geometry(X[:n], k, bound)
        for name in ("neighbours", "distances", "valid", "nearest"):
            np.testing.assert_array_equal(getattr(geometry, name), getattr(whole, name))


@pytest.mark.parametrize(("d", "ties"), [(2, False), (16, False), (2, True)])
def test_kept_pairs_equal_query_pairs_as_points_arrive(rng, d, ties):
    X = _points(rng, 200, d, ties)
    spacing = 1.0 if ties else mean_nearest_neighbor_distance(X)
    table = None
    for n in range(100, X.shape[0] + 1, 7):
        table = nearest_neighbours(X[:n], 3, previous=table)
        # Radii that shrink, grow a little, and grow beyond the kept slack.
        for radius in (spacing, 0.97 * spacing, 1.04 * spacing, 1.6 * spacing):
            i, j = table.pairs_within(radius)
            got = set(zip(i.tolist(), j.tolist(), strict=True))
            pairs = cKDTree(X[:n]).query_pairs(radius, output_type="ndarray")
            want = {(int(a), int(b)) for a, b in pairs} | {(int(b), int(a)) for a, b in pairs}
            assert got == want


def test_extend_ring_with_the_table_equals_the_query(rng):
    X = _points(rng, 300, 2, ties=False)
    codes = (X[:, 0] > 0).astype(int) + (rng.random(300) < 0.3)
    members = rng.random(300) < 0.2
    radius = 1.5 * mean_nearest_neighbor_distance(X)
    table = nearest_neighbours(X, 4)
    np.testing.assert_array_equal(
        extend_ring(X, codes, members, radius, table=table),
        extend_ring(X, codes, members, radius),
    )


@pytest.mark.parametrize(
    ("n", "d", "ties"),
    [(300, 2, False), (300, 2, True), (300, 32, False), (20_000, 2, False), (200, 5, True)],
)
def test_one_query_gives_the_trees_neighbours(rng, n, d, ties):
    X = _points(rng, n, d, ties)
    scan = NoveltyTest(X, 1.0)
    scan._cols = np.ascontiguousarray(X.T)  # whichever the test chose, both paths
    tree_only = NoveltyTest(X, 1.0)
    tree_only._cols = None
    nearest_first = NoveltyTest(X, 1.0)
    nearest_first._cols, nearest_first._nearest_first = None, True
    tree = cKDTree(X)
    for q, test in itertools.product(
        np.vstack([X[:10], rng.normal(size=(10, d)) * 2]), (scan, tree_only, nearest_first)
    ):
        query = test.query(q, 12)
        dist, idx = query.nearest()
        want_d, want_i = tree.query(q, k=12)
        np.testing.assert_array_equal(dist, want_d)
        assert query.distance == want_d[0] == test.distance(q[None])[0]
        assert set(idx.tolist()) == set(np.atleast_1d(want_i).tolist())
        np.testing.assert_array_equal(np.sqrt(squared_distances(X[idx], q)), dist)


@pytest.mark.parametrize(("d", "ties"), [(2, False), (2, True), (3, False), (8, False)])
def test_an_eager_query_answers_as_the_others_do(rng, d, ties):
    """A query told its neighbours will be read asks for them at once: the same distance and
    neighbours as the scan, the tree, the nearest-first tree and the cube index give."""
    from choicelfd.confidence import _Cubes

    X = _points(rng, 5000, d, ties)
    tests = []
    for cols, first, cubes in [
        (np.ascontiguousarray(X.T), False, False),
        (None, False, False),
        (None, True, False),
        (None, True, True),
        (None, False, True),
    ]:
        if cubes and d > 3:
            continue
        test = NoveltyTest(X, 2.0)
        test._cols, test._nearest_first = cols, first
        test._cubes = _Cubes(X, test.threshold) if cubes else None
        tests.append(test)
    tree = cKDTree(X)
    h = tests[0].threshold
    states = np.vstack([X[:20], X[20:40] + rng.normal(scale=h, size=(20, d)), X[:5] + 50 * h])
    for q in states:
        want_d, want_i = tree.query(q, k=12)
        for test in tests:
            for eager in (False, True):
                query = test.query(q, 12, eager=eager)
                assert query.distance == want_d[0]
                dist, idx = query.nearest()
                np.testing.assert_array_equal(dist, want_d)
                if not ties:
                    assert set(idx.tolist()) == set(want_i.tolist())


@pytest.mark.parametrize(
    ("share", "want"),
    [
        (0.0, (False, False)),  # the distance alone: one tree query for the nearest
        (0.3, (False, False)),
        (0.9, (True, False)),  # most read neighbours: the scan gives both at once
    ],
)
def test_the_layout_weighs_decisions_by_the_share_that_reads_neighbours(
    rng, monkeypatch, share, want
):
    import choicelfd.confidence as confidence

    X = _points(rng, 5000, 2, ties=False)
    times = {"scan": 4.0, "scan_k": 5.0, "tree": 6.0, "one": 2.0, "cubes": 3.0}
    monkeypatch.setattr(confidence, "_best_times", lambda runs: {r: times[r] for r in runs})
    test = NoveltyTest(X, 2.0, neighbour_share=share)
    test._cols = np.ascontiguousarray(X.T)
    assert test._time_layout(X, None) == want
    # the cube index answers the distance alone cheaper than a scan, dearer than one search
    cubes = confidence._Cubes(X, test.threshold)
    times["one"] = 3.5
    chosen = test._time_layout(X, cubes)
    assert chosen == ((False, True) if share < 0.5 else (True, False))


def test_the_policy_times_its_queries_for_its_option_classes():
    from choicelfd.choice import ClassShares
    from choicelfd.datasets import make_random_band

    X, y = make_random_band(3000, 3000, random_state=3)[:2]
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    assert policy.option_classes_
    members = np.isin(policy.train_labels_, list(policy._option_of_label))
    assert policy.novelty_.layout.neighbour_share == pytest.approx(members.mean())
    shares = ConfidencePolicy(random_state=0, choice=ClassShares()).fit(X, y)
    assert shares.novelty_.layout.neighbour_share == 0.0
    with pytest.raises(ValueError, match="neighbour_share"):
        NoveltyTest(X, 2.0, neighbour_share=1.5)


def test_a_layout_chosen_later_answers_the_same_before_and_after(rng, monkeypatch):
    X = _points(rng, 6000, 2, ties=False)
    test = NoveltyTest(X, 2.0, neighbour_share=None)
    states = np.vstack([X[:10] + 0.01, rng.normal(size=(10, 2)) * 60])
    before = [(test.query(q, 12).distance, test.query(q, 12).nearest()[0]) for q in states]
    assert test._cols is not None  # it scans until the choice is made
    calls = []
    monkeypatch.setattr(
        NoveltyTest,
        "_time_layout",
        lambda self, X, cubes, k=12: calls.append(cubes is not None) or (False, True),
    )
    test.choose_layout(0.3)
    assert calls == [True] and test._cols is None and test._cubes is not None
    assert test.layout.neighbour_share == 0.3
    for q, (dist, near) in zip(states, before, strict=True):
        for eager in (False, True):
            query = test.query(q, 12, eager=eager)
            assert query.distance == dist
            np.testing.assert_array_equal(query.nearest()[0], near)
    with pytest.raises(ValueError, match="chosen already"):
        test.choose_layout(0.3)
    with pytest.raises(ValueError, match="neighbour_share"):
        NoveltyTest(X, 2.0, neighbour_share=None).choose_layout(-0.1)


def test_a_layout_holds_while_the_share_that_reads_neighbours_stays(rng):
    X = _points(rng, 6000, 2, ties=False)
    layout = NoveltyTest(X, 2.0, neighbour_share=0.2).layout
    assert layout.holds_for(6000, 2, 0.24) and layout.holds_for(6000, 2, 0.16)
    assert not layout.holds_for(6000, 2, 0.3) and not layout.holds_for(6000, 2, 0.0)


@pytest.mark.parametrize(("d", "ties"), [(1, False), (2, False), (2, True), (3, False)])
def test_the_cubes_give_the_trees_nearest_distance_to_the_bit(rng, d, ties):
    """The cube index answers the nearest distance within the threshold as the tree does;
    beyond it (novel) the query asks the tree, so the distance is the tree's everywhere."""
    from choicelfd.confidence import _Cubes

    X = _points(rng, 5000, d, ties)
    test = NoveltyTest(X, 2.0)
    test._cols, test._cubes = None, _Cubes(X, test.threshold)
    tree = cKDTree(X)
    h = test.threshold
    # states near demonstrations, on the cubes' edges, exactly the threshold away along a
    # feature, just outside the data's box and far from everything
    edges = X[:50].copy()
    edges[:, 0] = np.floor(edges[:, 0] / h) * h
    at_h = X[50:100].copy()
    at_h[:, -1] += h
    outside = X.min(axis=0) - rng.uniform(0, 1.5 * h, size=(50, d))
    states = np.vstack(
        [X[100:150], X[150:200] + rng.normal(scale=h, size=(50, d)), edges, at_h, outside]
    )
    states = np.vstack([states, rng.normal(size=(50, d)) * 500])
    within = 0
    for q in states:
        query = test.query(q, 12)
        want_d, want_i = tree.query(q, k=12)
        assert query.distance == want_d[0], q
        within += want_d[0] <= h
        dist, idx = query.nearest()
        np.testing.assert_array_equal(dist, want_d)
        if not ties:  # with ties, which of equally near points is the tree's choice
            assert set(idx.tolist()) == set(np.atleast_1d(want_i).tolist())
    assert 100 < within < len(states)  # both paths were taken


def _bounded_tree_distance(X: np.ndarray, states: np.ndarray, threshold: float) -> np.ndarray:
    """The novelty test's batch distance as the bounded tree search alone gives it."""
    bound = np.nextafter(max(threshold, float(np.sqrt(np.finfo(float).tiny))), np.inf)
    want = cKDTree(X).query(states, k=1, distance_upper_bound=bound)[0]
    want[want > threshold] = np.inf
    return want


@pytest.mark.parametrize(
    ("d", "ties", "n"), [(1, False, 300), (2, False, 954), (2, True, 200), (3, False, 3000)]
)
def test_a_batch_from_the_cubes_is_the_bounded_trees_to_the_bit(rng, d, ties, n, monkeypatch):
    """Blocks of states answered from the cubes' points give the bounded tree search's
    distances: within the threshold to the bit, beyond it inf; from any number of points."""
    import choicelfd.confidence as confidence

    monkeypatch.setattr(confidence, "_BATCH_ROWS", 256)  # several blocks, a ragged last one
    monkeypatch.setattr(confidence, "_BATCH_PAIRS", 1 << 20)  # the cubes answer every block
    X = _points(rng, n, d, ties)
    test = NoveltyTest(X, 2.0)
    h = test.threshold
    edges = X[:50].copy()
    edges[:, 0] = np.floor(edges[:, 0] / h) * h
    at_h = X[50:100].copy()
    at_h[:, -1] += h
    lo, hi = X.min(axis=0), X.max(axis=0)
    states = np.vstack(
        [
            X[100:150],
            X[:50] + rng.normal(scale=h, size=(50, d)),
            edges,
            at_h,
            rng.uniform(lo - 3 * h, hi + 3 * h, size=(2000, d)),
            rng.normal(size=(50, d)) * 1e6,
        ]
    )
    got = test.distance(states, exact=False)
    assert test._batch_cubes() is not None  # the cubes answered
    want = _bounded_tree_distance(X, states, h)
    np.testing.assert_array_equal(got, want)
    assert 100 < np.isfinite(want).sum() < len(states)  # near and novel states both


def test_a_batch_goes_to_the_tree_where_the_cubes_do_not_pay(rng, monkeypatch):
    """Too many candidates a state (a threshold spanning the data) from some block on, or
    more features than the cubes index: the tree answers, with the same distances."""
    import choicelfd.confidence as confidence

    X = _points(rng, 500, 2, ties=False)
    near = X[:100] + rng.normal(scale=0.01, size=(100, 2))
    states = np.vstack([rng.normal(size=(3000, 2)) * 400, near])  # sparse, then dense
    wide = NoveltyTest(X, 40.0)
    assert wide._batch_cubes().nearest_d2_many(near) is None  # every point a candidate
    monkeypatch.setattr(confidence, "_BATCH_ROWS", 512)
    calls = []
    search = confidence.NoveltyTest._distance_from_cubes

    def spy(self, *args):
        calls.append(search(self, *args))
        return calls[-1]

    monkeypatch.setattr(confidence.NoveltyTest, "_distance_from_cubes", spy)
    np.testing.assert_array_equal(
        wide.distance(states, exact=False), _bounded_tree_distance(X, states, wide.threshold)
    )
    assert 0 < calls[-1] < len(states)  # the cubes answered the first blocks, the tree the rest
    four = NoveltyTest(np.hstack([X, X]), 2.0)
    assert four._batch_cubes() is None
    # two far-apart clusters: too many cubes between them to list their starts
    spread = np.vstack([rng.uniform(0, 1, size=(500, 2)), rng.uniform(1e4, 1e4 + 1, (500, 2))])
    far = NoveltyTest(spread, 2.0)
    assert far._batch_cubes() is None
    probes = np.vstack([spread[:50] + 0.01, rng.uniform(0, 1, size=(50, 2))])
    np.testing.assert_array_equal(
        far.distance(probes, exact=False), _bounded_tree_distance(spread, probes, far.threshold)
    )
    # exact distances never come from the cubes
    test = NoveltyTest(X, 2.0)
    np.testing.assert_array_equal(test.distance(states), cKDTree(X).query(states, k=1)[0])


def test_a_pickled_novelty_test_leaves_its_batch_cubes_behind(rng):
    import pickle

    X = _points(rng, 500, 2, ties=False)
    test = NoveltyTest(X, 2.0)
    states = rng.normal(size=(100, 2)) * 40
    first = test.distance(states, exact=False)
    assert test._batch is not None
    loaded = pickle.loads(pickle.dumps(test))
    assert loaded._batch is None  # rebuilt on the first batch
    np.testing.assert_array_equal(loaded.distance(states, exact=False), first)
    old = test.__getstate__()
    del old["_batch"]  # a test pickled before the batch cubes
    revived = NoveltyTest.__new__(NoveltyTest)
    revived.__setstate__(old)
    np.testing.assert_array_equal(revived.distance(states, exact=False), first)


def test_cubes_are_kept_only_where_they_index(rng):
    from choicelfd.confidence import _Cubes

    X = _points(rng, 5000, 2, ties=False)
    assert _Cubes.fits(X, 1.0)
    assert not _Cubes.fits(X[:100], 1.0)  # few points: the scan
    assert not _Cubes.fits(np.hstack([X, X]), 1.0)  # four features: 81 neighbours
    assert not _Cubes.fits(X, 0.0) and not _Cubes.fits(X, float("inf"))
    assert not _Cubes.fits(X * 1e300, 1e-300)  # cube numbers past 62 bits


def test_novelty_test_reads_the_mean_from_the_table(rng):
    X = _points(rng, 400, 8, ties=False)
    table = nearest_neighbours(X, 1)
    assert NoveltyTest(X, 2.0, neighbours=table).threshold == NoveltyTest(X, 2.0).threshold
    with pytest.raises(ValueError, match="table of X"):
        NoveltyTest(X[:-1], 2.0, neighbours=table)


def _embedded(rng: np.random.Generator, n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Two actions separated in the plane, a band of random choice, in ``d`` features."""
    P = rng.uniform(0, 10, size=(n, 2))
    y = np.where(P[:, 0] < 4, "F", rng.choice(["L", "R"], size=n)).astype(object)
    rotation, _ = np.linalg.qr(rng.normal(size=(d, d)))
    X = np.hstack([P, rng.normal(scale=0.3, size=(n, d - 2))]) @ rotation.T
    return X, y


def test_retrains_in_eight_features_equal_the_reference(rng):
    X, y = _embedded(rng, 260, 8)
    cache = FitCache()
    for n in range(245, 261):  # one more demonstration at a time, as CBALearner retrains
        policy = ConfidencePolicy(random_state=1).fit(X[:n], y[:n], fit_cache=cache)
    # The policy's table was appended to, not recomputed (a whole one holds its tree).
    assert cache.neighbours is not None and cache.neighbours.tree is None
    assert cache.neighbours.k == policy.options.neighbours() == 12
    with reference_path():
        ref = ConfidencePolicy(random_state=1).fit(X, y)
    assert policy.labels_ == ref.labels_
    np.testing.assert_array_equal(policy.train_labels_, ref.train_labels_)
    np.testing.assert_allclose(policy.thresholds_, ref.thresholds_, rtol=1e-9, atol=1e-12)
    assert policy.novelty_.threshold == ref.novelty_.threshold
    states = X[rng.integers(0, 260, 60)] + rng.normal(scale=0.2, size=(60, 8))
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    for s in states:
        da = policy.decide(s, rng=a)
        with reference_path():
            db = ref.decide(s, rng=b)
        assert (da.action, da.label, da.reason, da.boundary) == (
            db.action,
            db.label,
            db.reason,
            db.boundary,
        )
        assert da.distance == db.distance  # the scan's distance is the tree's to the bit


def test_streamed_classification_equals_the_posterior_path(rng):
    X, y = _embedded(rng, 300, 4)
    policy = ConfidencePolicy(classifier=None, scale=None, random_state=0).fit(X, y)
    states = rng.normal(size=(70_000, 4)) * 4 + 5  # more than two blocks of rows
    res = policy.classify(states)
    clf = policy.classifier_
    _, pred, conf, bnd = clf.classify_codes(states)
    np.testing.assert_array_equal(res.label, clf.classes_[pred])
    np.testing.assert_array_equal(res.confidence, conf)
    np.testing.assert_array_equal(res.boundary, bnd)
    labels, confidence, boundary = clf.classify(states)
    np.testing.assert_array_equal(labels, clf.classes_[pred])
    np.testing.assert_array_equal(confidence, conf)
    np.testing.assert_array_equal(boundary, bnd)
    np.testing.assert_array_equal(clf.predict(states), clf.classes_[pred])
    with reference_path():
        ref = policy.classify(states)
    np.testing.assert_array_equal(res.label, ref.label)
    np.testing.assert_allclose(res.confidence, ref.confidence, rtol=1e-9, atol=1e-12)


def test_a_policy_decides_the_same_with_the_cubes(rng):
    from choicelfd.confidence import _Cubes
    from choicelfd.datasets import make_random_band

    X, y = make_random_band(2500, 2500, random_state=3)[:2]
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    test = policy.novelty_
    test._cols = None
    spread = X.std(axis=0) * test.threshold  # the threshold, in the states' own units
    states = np.vstack(
        [
            X[:200] + rng.normal(size=(200, 2)) * spread,
            X[200:300],
            X.max(axis=0) + rng.uniform(0, 50, size=(50, 2)) * spread,
        ]
    )
    test._cubes = None
    want = [policy.decide(s, rng=np.random.default_rng(i)) for i, s in enumerate(states)]
    test._cubes = _Cubes(np.asarray(test.tree.data), test.threshold)  # the scaled states
    got = [policy.decide(s, rng=np.random.default_rng(i)) for i, s in enumerate(states)]
    assert got == want
    assert {d.reason for d in got} >= {"novel", "confident"}


def test_a_pickled_novelty_test_rebuilds_its_cubes(rng):
    import pickle

    from choicelfd.confidence import _Cubes

    X = _points(rng, 5000, 2, ties=False)
    test = NoveltyTest(X, 2.0)
    test._cols, test._cubes = None, _Cubes(X, test.threshold)
    plain = NoveltyTest(X, 2.0)
    plain._cols, plain._cubes = None, None
    data = pickle.dumps(test)
    assert len(data) < len(pickle.dumps(plain)) + 1000  # the index is not stored
    loaded = pickle.loads(data)
    assert loaded._cubes is not None and pickle.loads(pickle.dumps(plain))._cubes is None
    for q in X[:20] + 0.1:
        assert loaded.query(q, 12).distance == test.query(q, 12).distance
    # a test pickled before the index existed loads without one
    old = plain.__dict__.copy()
    del old["_cubes"]
    revived = NoveltyTest.__new__(NoveltyTest)
    revived.__setstate__(old)
    assert revived._cubes is None and revived.query(X[0], 3).distance == 0.0


def test_a_held_layout_is_kept_without_timing(rng, monkeypatch):
    X = _points(rng, 6000, 2, ties=False)
    timed = NoveltyTest(X, 2.0)
    layout = timed.layout
    assert (layout.n_samples, layout.n_features) == (6000, 2)
    assert layout.scan == (timed._cols is not None)
    assert layout.cubes == (timed._cubes is not None)

    def never(*args, **kwargs):
        raise AssertionError("a held layout is not timed again")

    monkeypatch.setattr(NoveltyTest, "_time_layout", never)
    monkeypatch.setattr(NoveltyTest, "_cubes_are_faster", never)
    for scan, cubes in [(True, False), (False, True), (False, False)]:
        given = replace(layout, scan=scan, cubes=cubes, nearest_first=False)
        kept = NoveltyTest(X[:5800], 2.0, layout=given)  # within an eighth
        assert (kept._cols is not None, kept._cubes is not None) == (scan, cubes)
        assert kept.layout == replace(given, n_samples=5800)
        plain = NoveltyTest(X[:5800], 2.0, layout=replace(given, scan=True, cubes=False))
        for q in X[:30] + 0.05:
            assert kept.query(q, 12).distance == plain.query(q, 12).distance


@pytest.mark.parametrize("n, d", [(5000, 2), (6000, 3)])
def test_a_layout_that_does_not_hold_is_timed_again(rng, monkeypatch, n, d):
    X = _points(rng, 6000, 2, ties=False)
    layout = NoveltyTest(X, 2.0).layout
    assert not layout.holds_for(n, d) and layout.holds_for(6700, 2)
    calls = []
    monkeypatch.setattr(
        NoveltyTest,
        "_time_layout",
        lambda self, X, cubes, k=12: calls.append(1) or (False, False),
    )
    Y = _points(rng, n, d, ties=False)
    NoveltyTest(Y, 2.0, layout=layout)
    assert calls


def test_a_retrain_keeps_the_last_fits_layout(monkeypatch):
    from choicelfd.datasets import make_random_band

    X, y = make_random_band(3000, 3000, random_state=3)[:2]
    cache = FitCache()
    first = ConfidencePolicy(random_state=0).fit(X[:-1], y[:-1], fit_cache=cache)
    assert cache.query_layout == first.novelty_.layout
    monkeypatch.setattr(NoveltyTest, "_time_layout", lambda *a, **k: pytest.fail("timed"))
    monkeypatch.setattr(NoveltyTest, "_cubes_are_faster", lambda *a, **k: pytest.fail("timed"))
    again = ConfidencePolicy(random_state=0).fit(X, y, fit_cache=cache)
    assert again.novelty_.layout.n_samples == X.shape[0]


def test_a_novelty_test_pickled_without_a_layout_rebuilds_it(rng):
    X = _points(rng, 5000, 2, ties=False)
    test = NoveltyTest(X, 2.0)
    old = test.__getstate__()
    old.pop("_layout", None)  # a state pickled before the layout
    revived = NoveltyTest.__new__(NoveltyTest)
    revived.__setstate__(old)
    assert revived.layout == test.layout
