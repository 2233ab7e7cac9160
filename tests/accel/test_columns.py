"""choicelfd.accel.columns reduces as numpy does: sums to rounding, ranges exactly."""

from __future__ import annotations

import numpy as np
import pytest

from choicelfd.accel.columns import column_max, column_mean, column_min, column_sum, column_var


@pytest.mark.parametrize("n, d", [(1, 1), (7, 2), (1000, 3), (5000, 8), (300, 32)])
def test_the_reductions_equal_numpys(rng, n, d):
    X = rng.normal(size=(n, d)) * rng.uniform(1e-3, 1e3, d) + rng.uniform(-1e6, 1e6, d)
    np.testing.assert_allclose(column_sum(X), X.sum(axis=0), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(column_mean(X), X.mean(axis=0), rtol=1e-12)
    # two passes: a common offset a billion times the spread does not swamp the variance
    np.testing.assert_allclose(column_var(X), X.var(axis=0), rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(column_min(X), X.min(axis=0))
    np.testing.assert_array_equal(column_max(X), X.max(axis=0))
    cells = np.floor(X).astype(np.int64)
    assert column_max(cells).dtype == np.int64
    np.testing.assert_array_equal(column_max(cells), cells.max(axis=0))


def test_no_states_give_nan_means_and_variances():
    X = np.empty((0, 3))
    assert np.isnan(column_mean(X)).all() and np.isnan(column_var(X)).all()
    assert column_sum(X).tolist() == [0.0, 0.0, 0.0]
