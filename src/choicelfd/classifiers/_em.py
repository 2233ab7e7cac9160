"""A vectorised EM for full-covariance Gaussian mixtures, step for step scikit-learn's.

:func:`fit_full_mixture` computes what ``sklearn.mixture.GaussianMixture(covariance_type="full",
init_params="kmeans")`` computes: the same k-means initialisation (:func:`kmeans_labels`, the
steps of ``KMeans(n_init=1)``: centring, k-means++ seeding drawn from the same ``RandomState``
stream, Lloyd iterations with the same stopping rules and empty-cluster relocation), the same
E and M steps, the same stopping rule
(``|change of the mean log-likelihood| < tol``), the best of ``n_init`` runs by its lower bound,
and the same BIC. Only the arithmetic is arranged differently: scikit-learn loops over the
components in Python and goes through its array-API and ``scipy.linalg`` wrappers at every step,
which for the small data of a policy (tens to thousands of points, 2-4 components, 2 features)
costs more than the arithmetic itself; ``KMeans.fit`` alone spends ~1.5 ms in input validation,
thread-pool set-up and its Cython kernels' wrappers for a few hundred points. Here each step is
a few whole-array numpy calls.

Measured on this project's machine (2 cores shared with other jobs, scikit-learn 1.9.1, one
BLAS thread; 300 obstacle-domain states, 4 components, 11 EM iterations): a whole fit takes
~21 ms with ``GaussianMixture`` and ~6 ms here, of which the k-means initialisation ~2.9 ms in
``KMeans`` and ~1.8 ms here (its Lloyd loop is a dozen numpy calls per iteration). The k-means
labels are
identical to ``KMeans``'s, and the fitted parameters agree with ``GaussianMixture``'s to rounding
(relative differences below 1e-9, ``tests/test_fast_path.py``), unless a run's last change
of the lower bound falls within rounding of ``tol``, or two points are equidistant from two
centres to the last bit; neither happened in the tests. (scikit-learn's own k-means sums in
a thread-count-dependent order, so it too differs from itself by rounding between machines.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from choicelfd._random import random_state as legacy_state

__all__ = ["MixtureFit", "fit_full_mixture", "fit_mixture_from", "kmeans_labels"]

_LOG_2PI = np.log(2.0 * np.pi)
_EPS10 = 10 * np.finfo(np.float64).eps


@dataclass(frozen=True, eq=False)
class MixtureFit:
    """Parameters of a fitted full-covariance mixture and its BIC on the training points."""

    weights: NDArray[np.float64]
    means: NDArray[np.float64]
    covariances: NDArray[np.float64]
    bic: float
    n_iter: int


def _sq_distances(C: NDArray[np.float64], X: NDArray[np.float64], x_sq: NDArray) -> NDArray:
    """Squared distances (len(C), len(X)) as sklearn's ``_euclidean_distances(squared=True)``."""
    d = -2 * (C @ X.T)
    d += np.einsum("ij,ij->i", C, C)[:, None]
    d += x_sq[None, :]
    np.maximum(d, 0, out=d)
    return d


def _kmeans_plusplus(
    X: NDArray[np.float64], k: int, x_sq: NDArray, random_state: np.random.RandomState
) -> NDArray[np.float64]:
    """k-means++ seeding with greedy local trials, drawing as sklearn's ``_kmeans_plusplus``."""
    n = X.shape[0]
    weight = np.ones(n)
    n_local_trials = 2 + int(np.log(k))
    centers = np.empty((k, X.shape[1]))
    centers[0] = X[random_state.choice(n, p=weight / weight.sum())]
    closest = _sq_distances(centers[0, None], X, x_sq)
    pot = closest @ weight
    for c in range(1, k):
        rand_vals = random_state.uniform(size=n_local_trials) * pot
        ids = np.searchsorted(np.cumsum(weight * closest), rand_vals)
        np.clip(ids, None, closest.size - 1, out=ids)
        dist = _sq_distances(X[ids], X, x_sq)
        np.minimum(closest, dist, out=dist)
        cand_pot = dist @ weight.reshape(-1, 1)
        best = int(np.argmin(cand_pot))
        pot = cand_pot[best]
        closest = dist[best]
        centers[c] = X[ids[best]]
    return centers


def _assign(X: NDArray[np.float64], centers: NDArray[np.float64]) -> NDArray[np.intp]:
    """Nearest centre of each point, by ``|c|^2 - 2 x.c`` as sklearn's Lloyd kernel (first min)."""
    return np.argmin(np.einsum("ij,ij->i", centers, centers) - 2.0 * (X @ centers.T), axis=1)


def kmeans_labels(
    X: NDArray[np.float64], k: int, random_state: np.random.RandomState, tol: float = 1e-4
) -> NDArray[np.intp]:
    """The labels of ``KMeans(n_clusters=k, n_init=1, random_state=random_state).fit(X)``.

    Dense float64 data, unit sample weights, the Lloyd algorithm, ``max_iter=300``: centre the
    data, seed by k-means++, then alternate assignment and mean until the labels stop changing
    or the centres move less than ``tol`` times the mean feature variance, with scikit-learn's
    relocation of empty clusters to the points farthest from their centres.
    """
    n, d = X.shape
    tol = float(np.mean(np.var(X, axis=0)) * tol)
    X = X - X.mean(axis=0)
    centers = _kmeans_plusplus(X, k, np.einsum("ij,ij->i", X, X), random_state)
    labels_old: NDArray[np.intp] = np.full(n, -1, dtype=np.intp)
    strict = False
    for _ in range(300):
        labels = _assign(X, centers)
        counts = np.bincount(labels, minlength=k).astype(np.float64)
        sums = np.empty((k, d))
        for j in range(d):  # bincount sums in point order, as sklearn's single-thread kernel
            sums[:, j] = np.bincount(labels, X[:, j], minlength=k)
        empty = np.flatnonzero(counts == 0)
        if empty.size:
            far_dist = ((X - centers[labels]) ** 2).sum(axis=1)
            if far_dist.max() > 0:
                far = np.argpartition(far_dist, -empty.size)[: -empty.size - 1 : -1]
                for new, i in zip(empty, far, strict=True):
                    sums[labels[i]] -= X[i]
                    sums[new] = X[i]
                    counts[new] = 1.0
                    counts[labels[i]] -= 1.0
        filled = counts > 0
        new_centers = sums.copy()
        new_centers[filled] *= (1.0 / counts[filled])[:, None]
        shift = ((new_centers - centers) ** 2).sum(axis=1)
        centers = new_centers
        if np.array_equal(labels, labels_old):
            strict = True
            break
        if shift.sum() <= tol:
            break
        labels_old = labels
    if not strict:
        labels = _assign(X, centers)
    return labels


# The EM below keeps per-component arrays as (k, n), components first: numpy reduces over a
# leading axis of a few rows about 10x faster than over a trailing axis of a few columns
# (measured: max over a (13, 32768) array 0.14 ms, over (32768, 13) 1.4 ms), and such
# reductions are most of an E step.


def _m_step(
    X: NDArray[np.float64], resp: NDArray[np.float64], reg_covar: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Counts, means and covariances from responsibilities ``resp`` of shape (k, n)."""
    nk = resp.sum(axis=1) + _EPS10
    means = (resp @ X) / nk[:, None]
    k, d = means.shape
    cov = np.empty((k, d, d))
    # One BLAS product per component, scikit-learn's own formula: a batched product over a
    # (k, d, n) array of residuals and its transposed view measured 1.6x slower at d = 16-32
    # (2.9 ms against 1.8 ms per M step, 4 components, 1,000 points) and no faster at d = 2.
    for j in range(k):
        diff = X - means[j]
        cov[j] = (resp[j] * diff.T) @ diff
        cov[j] /= nk[j]
    cov[:, np.arange(d), np.arange(d)] += reg_covar
    return nk, means, cov


def _precision_cholesky(cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """U with U U^T = inverse(cov) for every component; ValueError when one is not positive."""
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise ValueError(
            "Fitting the mixture model failed because some components have ill-defined "
            "empirical covariance (for instance caused by singleton or collapsed samples)."
        ) from None
    # inv(L) is LAPACK's gesv against the identity, as solve(L, I) is, without the broadcast
    # identity's copy: 12 µs against 44 µs for four 2x2 factors (measured).
    return np.linalg.inv(chol).transpose(0, 2, 1)


def _weighted_log_prob(
    X_t: NDArray[np.float64],
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    prec_chol: NDArray[np.float64],
) -> NDArray[np.float64]:
    """log(w_j N_j(x)) for every component and point of ``X_t`` (d, n), shape (k, n)."""
    d = X_t.shape[0]
    k = means.shape[0]
    # Whitened residuals U_j^T x - U_j^T mu_j of all components from one matrix product, and
    # their squared norms from a second one with a block-summing matrix.
    whiten_t = prec_chol.transpose(0, 2, 1).reshape(k * d, d)
    shift = np.einsum("kd,kde->ke", means, prec_chol).reshape(k * d, 1)
    z = whiten_t @ X_t
    z -= shift
    z *= z
    maha = np.repeat(np.eye(k), d, axis=1) @ z
    log_det = np.log(np.diagonal(prec_chol, axis1=1, axis2=2)).sum(axis=1)
    return (-0.5 * d * _LOG_2PI + log_det + np.log(weights))[:, None] - 0.5 * maha


def _log_norm(wlp: NDArray[np.float64]) -> NDArray[np.float64]:
    """log sum_j exp(wlp[j]) over the components (axis 0)."""
    top = wlp.max(axis=0)
    return top + np.log(np.exp(wlp - top).sum(axis=0))


def _run_em(
    X: NDArray[np.float64],
    X_t: NDArray[np.float64],
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    prec_chol: NDArray[np.float64],
    *,
    reg_covar: float,
    max_iter: int,
    tol: float,
) -> tuple[float, tuple[NDArray, NDArray, NDArray, NDArray, int]]:
    """EM from the given parameters until the mean log-likelihood moves less than ``tol``
    (``GaussianMixture``'s loop): the last lower bound and (weights, means, covariances,
    precision factors, iterations)."""
    cov = np.empty((0,))
    lower_bound = -np.inf
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007 - n_iter is read after the loop
        previous = lower_bound
        wlp = _weighted_log_prob(X_t, weights, means, prec_chol)
        log_norm = _log_norm(wlp)
        with np.errstate(under="ignore"):
            resp = np.exp(wlp - log_norm)
        nk, means, cov = _m_step(X, resp, reg_covar)
        weights = nk / nk.sum()
        prec_chol = _precision_cholesky(cov)
        lower_bound = float(log_norm.mean())
        if abs(lower_bound - previous) < tol:
            break
    return lower_bound, (weights, means, cov, prec_chol, n_iter)


def _scored(
    X_t: NDArray[np.float64], best: tuple[NDArray, NDArray, NDArray, NDArray, int]
) -> MixtureFit:
    """The fit ``best`` with its BIC on the points ``X_t`` (d, n), as ``GaussianMixture.bic``."""
    weights, means, cov, prec_chol, n_iter = best
    d, n = X_t.shape
    k = weights.shape[0]
    score = float(_log_norm(_weighted_log_prob(X_t, weights, means, prec_chol)).mean())
    n_params = int(k * d * (d + 1) / 2.0 + k * d + k - 1)
    bic = -2.0 * score * n + n_params * np.log(n)
    return MixtureFit(weights=weights, means=means, covariances=cov, bic=bic, n_iter=n_iter)


def fit_full_mixture(
    X: NDArray[np.float64],
    n_components: int,
    *,
    reg_covar: float,
    n_init: int,
    max_iter: int,
    tol: float,
    seed: int | None,
) -> MixtureFit:
    """Fit a full-covariance Gaussian mixture exactly as ``GaussianMixture`` would.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
    n_components : int
    reg_covar, n_init, max_iter, tol, seed
        As ``GaussianMixture``'s ``reg_covar``, ``n_init``, ``max_iter``, ``tol`` and
        ``random_state``.

    Returns
    -------
    MixtureFit

    Raises
    ------
    ValueError
        When there are fewer points than components, or a component's covariance is not
        positive definite (as ``GaussianMixture`` does).
    """
    n, _ = X.shape
    if n < 2 or n < n_components:
        raise ValueError(
            f"Expected n_samples >= n_components but got n_components = {n_components}, "
            f"n_samples = {n}"
        )
    random_state = legacy_state(seed, "mixture")
    best: tuple[NDArray, NDArray, NDArray, NDArray, int] | None = None
    max_lower_bound = -np.inf
    X_t = np.ascontiguousarray(X.T)
    for _ in range(n_init):
        labels = kmeans_labels(X, n_components, random_state)
        resp = np.zeros((n_components, n))
        resp[labels, np.arange(n)] = 1.0
        nk, means, cov = _m_step(X, resp, reg_covar)
        weights = nk / n
        prec_chol = _precision_cholesky(cov)
        lower_bound, run = _run_em(
            X, X_t, weights, means, prec_chol, reg_covar=reg_covar, max_iter=max_iter, tol=tol
        )
        if lower_bound > max_lower_bound or max_lower_bound == -np.inf:
            max_lower_bound = lower_bound
            best = run
    assert best is not None
    return _scored(X_t, best)


def fit_mixture_from(
    X: NDArray[np.float64],
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    covariances: NDArray[np.float64],
    *,
    reg_covar: float,
    max_iter: int,
    tol: float,
) -> MixtureFit:
    """EM on ``X`` from the given mixture, as ``GaussianMixture(weights_init=weights,
    means_init=means, precisions_init=inv(covariances))`` computes it (its k-means, which
    those parameters override, is not run).

    Raises
    ------
    ValueError
        When a component's covariance is not positive definite.
    """
    X_t = np.ascontiguousarray(X.T)
    prec_chol = _precision_cholesky(np.asarray(covariances, dtype=np.float64))
    _, run = _run_em(
        X,
        X_t,
        np.asarray(weights, dtype=np.float64),
        np.asarray(means, dtype=np.float64),
        prec_chol,
        reg_covar=reg_covar,
        max_iter=max_iter,
        tol=tol,
    )
    return _scored(X_t, run)
