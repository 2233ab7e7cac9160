"""The wing's EM (choicelfd.accel.em) fits what scikit-learn's GaussianMixture fits.

The same iterations, the same fit: weights, means and covariances to a relative 1e-7, the
BIC to 1e-9, on random data in 2 to 32 features, cold and warm-started.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from choicelfd.accel.em import fit_full_mixture, fit_mixture_from


def assert_same_covariances(fit, gm):
    """Each component's covariance to a relative 1e-7, entries whose exact value is 0 (a
    one-point component's off-diagonal) to rounding of that component's scale."""
    for mine, theirs in zip(fit.covariances, gm.covariances_, strict=True):
        np.testing.assert_allclose(mine, theirs, rtol=1e-7, atol=1e-12 * np.abs(theirs).max())


def assert_em_matches_gaussian_mixture(X, k, seed):
    """fit_full_mixture and GaussianMixture on ``X``: the same iterations, the same fit."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = GaussianMixture(k, random_state=seed).fit(X)
    fit = fit_full_mixture(X, k, reg_covar=1e-6, n_init=1, max_iter=100, tol=1e-3, seed=seed)
    assert fit.n_iter == gm.n_iter_
    np.testing.assert_allclose(fit.weights, gm.weights_, rtol=1e-7)
    np.testing.assert_allclose(fit.means, gm.means_, rtol=1e-7)
    assert_same_covariances(fit, gm)
    assert fit.bic == pytest.approx(gm.bic(X), rel=1e-9)


def test_vectorised_em_matches_gaussian_mixture(rng):
    for _ in range(12):
        n, k = int(rng.integers(8, 300)), int(rng.integers(2, 5))
        X = rng.normal(size=(n, 2)) * rng.uniform(0.5, 200, 2) + rng.uniform(-900, 900, 2)
        assert_em_matches_gaussian_mixture(X, k, int(rng.integers(1 << 30)))


@pytest.mark.parametrize("d", [8, 32])
def test_vectorised_em_matches_gaussian_mixture_in_many_features(rng, d):
    for _ in range(4):
        n, k = int(rng.integers(4 * d, 600)), int(rng.integers(2, 5))
        centres = rng.normal(scale=rng.uniform(1, 50), size=(k, d)) + rng.uniform(-900, 900, d)
        X = centres[rng.integers(0, k, n)] + rng.normal(size=(n, d)) * rng.uniform(0.1, 5, d)
        assert_em_matches_gaussian_mixture(X, k, int(rng.integers(1 << 30)))


def test_vectorised_em_with_several_inits_matches(rng):
    X = rng.normal(size=(120, 2)) * [50.0, 20.0]
    gm = GaussianMixture(3, n_init=3, random_state=11).fit(X)
    fit = fit_full_mixture(X, 3, reg_covar=1e-6, n_init=3, max_iter=100, tol=1e-3, seed=11)
    np.testing.assert_allclose(fit.means, gm.means_, rtol=1e-7)
    assert fit.bic == pytest.approx(gm.bic(X), rel=1e-9)


def test_vectorised_em_refuses_what_gaussian_mixture_refuses():
    X = np.zeros((6, 2))  # collapsed points: no positive covariance without regularisation
    with pytest.raises(ValueError):
        GaussianMixture(2, reg_covar=0.0, random_state=0).fit(X)
    with pytest.raises(ValueError):
        fit_full_mixture(X, 2, reg_covar=0.0, n_init=1, max_iter=100, tol=1e-3, seed=0)


def test_warm_started_em_matches_gaussian_mixture_from_the_same_start(rng):
    for _ in range(8):
        n, k = int(rng.integers(60, 400)), int(rng.integers(2, 5))
        X = rng.normal(size=(n, 3)) * rng.uniform(0.5, 200, 3) + rng.uniform(-900, 900, 3)
        start = fit_full_mixture(
            X[: n // 2], k, reg_covar=1e-6, n_init=1, max_iter=100, tol=1e-3, seed=1
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm = GaussianMixture(
                k,
                weights_init=start.weights,
                means_init=start.means,
                precisions_init=np.linalg.inv(start.covariances),
                random_state=0,
            ).fit(X)
        fit = fit_mixture_from(
            X, start.weights, start.means, start.covariances, reg_covar=1e-6, max_iter=100, tol=1e-3
        )
        assert fit.n_iter == gm.n_iter_
        np.testing.assert_allclose(fit.weights, gm.weights_, rtol=1e-7)
        np.testing.assert_allclose(fit.means, gm.means_, rtol=1e-7)
        assert_same_covariances(fit, gm)
        assert fit.bic == pytest.approx(gm.bic(X), rel=1e-9)
