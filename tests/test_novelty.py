"""The novelty test: the radius, the threshold and the distances it reads."""

from __future__ import annotations

import numpy as np
import pytest

from choicelfd.accel.table import nearest_neighbours
from choicelfd.novelty import (
    NoveltyTest,
    between_trial_distances,
    distinct_spacing,
    mean_nearest_neighbor_distance,
)


def test_mean_nearest_neighbour_distance():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    # nearest others: 1, 1, 2
    assert mean_nearest_neighbor_distance(X) == pytest.approx(4 / 3)
    assert mean_nearest_neighbor_distance(X[:1]) == 0.0


def test_novelty_threshold_and_no_data():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    test = NoveltyTest(X, multiplier=1.5)
    assert test.threshold == pytest.approx(2.0)
    d = test.distance([[3.0, 1.0], [10.0, 0.0]])
    np.testing.assert_allclose(d, [1.0, 7.0])
    assert test.is_novel(d).tolist() == [False, True]
    empty = NoveltyTest(np.empty((0, 2)), multiplier=1.5)
    assert np.isinf(empty.distance([[0.0, 0.0]])).all()


def test_bounded_distance_is_exact_up_to_the_threshold():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 10, (200, 2))
    test = NoveltyTest(X, multiplier=3.0)
    Q = np.vstack([rng.uniform(-5, 15, (2000, 2)), X[:3] + np.array([test.threshold, 0.0])])
    exact = test.distance(Q)
    bounded = test.distance(Q, exact=False)
    near = exact <= test.threshold
    np.testing.assert_array_equal(bounded[near], exact[near])
    assert np.isinf(bounded[~near]).all() and (~near).any()
    np.testing.assert_array_equal(test.is_novel(bounded), test.is_novel(exact))


def test_duplicated_states_do_not_pull_the_spacing_to_zero():
    cells = np.array([[i, j] for i in range(4) for j in range(3)], dtype=float)
    X = np.repeat(cells, 3, axis=0)  # every cell demonstrated three times
    assert mean_nearest_neighbor_distance(X) == 0.0
    assert distinct_spacing(X) == 1.0 == mean_nearest_neighbor_distance(cells)
    assert distinct_spacing(X[:3]) == 0.0  # one distinct state: no scale
    test = NoveltyTest(X, multiplier=1.0)
    assert test.threshold == 1.0
    queries = np.array([[0.0, 0.0], [1.0, 0.5], [0.0, 3.0], [0.0, 3.5], [9.0, 9.0]])
    bounded = test.distance(queries, exact=False)
    np.testing.assert_array_equal(bounded[:3], [0.0, 0.5, 1.0])  # 0 too: not cut off
    assert np.isinf(bounded[3:]).all()
    assert test.is_novel(bounded).tolist() == [False, False, False, True, True]
    # One distinct state: a threshold of 0, and the state itself is still not novel.
    single = NoveltyTest(X[:3], multiplier=1.0)
    d = single.distance(np.array([[0.0, 0.0], [0.0, 1e-3]]), exact=False)
    assert d[0] == 0.0 and np.isinf(d[1])
    assert single.is_novel(d).tolist() == [False, True]


# -- the between-trial novelty radius ------------------------------------------------------------


def test_between_trial_distances_read_from_the_table_equal_a_direct_query() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 3))
    groups = np.repeat(np.arange(20), 10)
    table = nearest_neighbours(X, 12)
    direct = np.array(
        [np.min(np.linalg.norm(X[groups != groups[i]] - X[i], axis=1)) for i in range(len(X))]
    )
    np.testing.assert_allclose(between_trial_distances(X, groups, neighbours=table), direct)
    np.testing.assert_allclose(between_trial_distances(X, groups), direct)
    with pytest.raises(ValueError, match="one entry per state"):
        between_trial_distances(X, groups[:-1])


@pytest.mark.parametrize("d", [2, 32])
def test_the_quantile_radius_flags_the_same_share_of_fresh_states_in_any_dimension(d: int) -> None:
    # Fresh states from the demonstrations' own distribution: about 1 - quantile of them are
    # novel, in 2 dimensions as in 32 (the mean spacing flags about half in both).
    rng = np.random.default_rng(d)
    X = rng.uniform(size=(600, d))
    fresh = rng.uniform(size=(2000, d))
    share = NoveltyTest(X, 1.0, quantile=0.95).is_novel(NoveltyTest(X, 1.0).distance(fresh)).mean()
    assert 0.02 < share < 0.10
    spacing = NoveltyTest(X, 1.0)
    assert 0.35 < spacing.is_novel(spacing.distance(fresh)).mean() < 0.65


def test_trials_that_run_close_together_do_not_shrink_the_radius() -> None:
    # Ten trials, each a dense line of states: within a trial the states nearly touch, but a
    # new trial comes as far as the trials lie apart. The spacing flags nearly every state of
    # a new trial; the between-trial radius nearly none.
    t = np.linspace(0, 10, 100)
    trials = [np.column_stack([t, np.full_like(t, k)]) for k in range(10)]
    X, groups = np.vstack(trials), np.repeat(np.arange(10), 100)
    new = np.column_stack([t, np.full_like(t, 4.5)])
    spacing = NoveltyTest(X, 1.0)
    between = NoveltyTest(X, 1.0, quantile=0.95, groups=groups)
    assert spacing.is_novel(spacing.distance(new)).mean() > 0.9
    assert between.is_novel(between.distance(new)).mean() == 0.0


def test_states_repeated_across_trials_leave_the_radius_at_a_grid_step() -> None:
    cells = np.array([(i, j) for i in range(5) for j in range(5)], dtype=float)
    X = np.vstack([cells, cells, cells])
    test = NoveltyTest(X, 1.0, quantile=0.95, groups=np.repeat([0, 1, 2], len(cells)))
    assert test.threshold == 1.0
