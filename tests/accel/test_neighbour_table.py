"""The neighbour table kept from retrain to retrain equals a whole computation after every point.

With ties and duplicated points included: the incremental table, the geometry read from it and
the pairs it keeps within a radius, against cKDTree's whole queries.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from choicelfd.accel.allpoints import brute_kneighbors, brute_pairs
from choicelfd.accel.table import nearest_neighbours
from choicelfd.novelty import NoveltyTest, mean_nearest_neighbor_distance
from choicelfd.separability import extend_ring, neighbour_geometry


def _points(rng: np.random.Generator, n: int, d: int, ties: bool) -> np.ndarray:
    """Random points, or (``ties``) points on a small integer grid: equal distances, duplicates."""
    if ties:
        return rng.integers(0, 4, size=(n, d)).astype(np.float64)
    return rng.normal(size=(n, d)) * rng.uniform(0.5, 50, d)


@pytest.mark.parametrize(("d", "ties"), [(2, False), (8, False), (32, False), (2, True), (3, True)])
def test_incremental_table_equals_the_whole_after_every_point(rng, d, ties):
    X = _points(rng, 120, d, ties)
    k = 5
    table = None
    for n in range(1, X.shape[0] + 1):
        table = nearest_neighbours(X[:n], k, previous=table)
        whole = nearest_neighbours(X[:n], k)
        np.testing.assert_allclose(table.distances, whole.distances, rtol=1e-12, atol=1e-12)
        if not whole.ties:
            np.testing.assert_array_equal(table.neighbours, whole.neighbours)
            _, nb = cKDTree(X[:n]).query(X[:n], k=min(k + 1, n))
            np.testing.assert_array_equal(table.neighbours, np.reshape(nb, (n, -1)))
        assert table.mean_distance == pytest.approx(mean_nearest_neighbor_distance(X[:n]))


@pytest.mark.parametrize(("d", "ties"), [(2, False), (8, False), (2, True)])
def test_geometry_from_the_table_equals_the_whole(rng, d, ties):
    X = _points(rng, 150, d, ties)
    k, geometry, table = 6, None, None
    for n in range(20, X.shape[0] + 1):
        bound = 3.0 * mean_nearest_neighbor_distance(X[:n])
        table = nearest_neighbours(X[:n], k, previous=table)
        geometry = neighbour_geometry(X[:n], k, bound, geometry, table=table)
        whole = neighbour_geometry(X[:n], k, bound)
        for name in ("neighbours", "valid", "nearest"):
            np.testing.assert_array_equal(getattr(geometry, name), getattr(whole, name))
        np.testing.assert_allclose(geometry.distances, whole.distances, rtol=1e-12, atol=1e-12)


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


def _duplicated(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """Random points, a fifth of them copies of others (distance 0, tied distances)."""
    X = _points(rng, n, d, ties=False)
    copies = rng.choice(n, n // 5, replace=False)
    X[copies] = X[rng.choice(n, n // 5)]
    return X


_KINDS = ["random", "grid", "duplicates"]


def _data(rng: np.random.Generator, kind: str, n: int, d: int) -> np.ndarray:
    if kind == "duplicates":
        return _duplicated(rng, n, d)
    return _points(rng, n, d, ties=kind == "grid")


@pytest.mark.parametrize("route", ["brute", "kd_tree"])
@pytest.mark.parametrize("kind", _KINDS)
@pytest.mark.parametrize(("n", "d"), [(1, 3), (5, 16), (300, 2), (700, 16), (400, 32)])
def test_every_route_gives_the_trees_table(rng, route, kind, n, d):
    X = _data(rng, kind, n, d)
    for k in (1, 6):
        table = nearest_neighbours(X, k, algorithm=route)
        assert table.algorithm == route
        kk = min(k + 1, n)
        dist, nb = cKDTree(X).query(X, k=kk)
        np.testing.assert_array_equal(table.neighbours, np.reshape(nb, (n, kk)))
        np.testing.assert_allclose(table.distances, np.reshape(dist, (n, kk)), rtol=1e-9)
        assert table.ties == bool(np.any(np.diff(np.reshape(dist, (n, kk)), axis=1) == 0))


@pytest.mark.parametrize("route", ["brute", "kd_tree"])
@pytest.mark.parametrize("kind", _KINDS)
@pytest.mark.parametrize("d", [2, 16, 32])
def test_every_route_gives_the_trees_pairs(rng, route, kind, d):
    X = _data(rng, kind, 500, d)
    table = nearest_neighbours(X, 3, algorithm=route)
    spacing = 1.0 if kind == "grid" else float(table.distances[:, 1].mean())
    for radius in (0.0, 1.5 * spacing, 1.2 * spacing, 3.0 * spacing):
        i, j = table.pairs_within(radius)
        got = set(zip(i.tolist(), j.tolist(), strict=True))
        pairs = cKDTree(X).query_pairs(radius, output_type="ndarray")
        want = {(int(a), int(b)) for a, b in pairs} | {(int(b), int(a)) for a, b in pairs}
        assert got == want


def test_the_brute_kernels_leave_tied_rows_to_the_tree(rng):
    X = _duplicated(rng, 200, 16)
    nb, dist, open_rows = brute_kneighbors(X, 4)
    _, tree_nb = cKDTree(X).query(X, k=4)
    shut = np.setdiff1d(np.arange(200), open_rows)
    dup = np.flatnonzero((np.diff(dist, axis=1) == 0).any(axis=1))
    assert open_rows.size and np.isin(dup, open_rows).all()
    np.testing.assert_array_equal(nb[shut], tree_nb[shut])
    i, j, sq = brute_pairs(X, 0.0)  # the duplicates only
    assert (i < j).all() and (sq == 0).all() and i.size == cKDTree(X).query_pairs(0.0).__len__()


def test_the_incremental_brute_table_equals_the_whole(rng):
    X = _duplicated(rng, 90, 16)
    table = None
    for n in range(1, X.shape[0] + 1):
        table = nearest_neighbours(X[:n], 4, previous=table, algorithm="brute")
        whole = nearest_neighbours(X[:n], 4, algorithm="kd_tree")
        np.testing.assert_allclose(table.distances, whole.distances, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(table.neighbours, whole.neighbours)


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


def test_novelty_test_reads_the_mean_from_the_table(rng):
    X = _points(rng, 400, 8, ties=False)
    table = nearest_neighbours(X, 1)
    assert NoveltyTest(X, 2.0, neighbours=table).threshold == NoveltyTest(X, 2.0).threshold
    with pytest.raises(ValueError, match="table of X"):
        NoveltyTest(X[:-1], 2.0, neighbours=table)
