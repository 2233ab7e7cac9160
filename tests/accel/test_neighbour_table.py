"""The neighbour table kept from retrain to retrain equals a whole computation after every point.

With ties and duplicated points included: the incremental table, the geometry read from it and
the pairs it keeps within a radius, against cKDTree's whole queries.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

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
