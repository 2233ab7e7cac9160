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
costs more than the arithmetic itself (input validation, thread-pool set-up, wrappers). Here
each step is a few whole-array numpy calls, on the label's points centred on their mean (which
only makes the whitened residuals more exact than scikit-learn's ``X U - mu U``); the time each
saves is in the docs (Performance).

The k-means labels are identical to ``KMeans``'s, and the fitted parameters agree with
``GaussianMixture``'s to rounding (relative differences below 1e-9, ``tests/accel/test_em.py``,
against the twin in ``tests/twins.py``), unless a run's last change
of the lower bound falls within rounding of ``tol``, or two points are equidistant from two
centres to the last bit; neither happened in the tests. (scikit-learn's own k-means sums in
a thread-count-dependent order, so it too differs from itself by rounding between machines.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack
from sklearn.utils import check_random_state

from choicelfd.accel.columns import column_mean, column_var

__all__ = ["MixtureFit", "fit_full_mixture", "fit_mixture_from", "kmeans_labels"]

_LOG_2PI = np.log(2.0 * np.pi)
_EPS10 = 10 * np.finfo(np.float64).eps
#: Most features for which k-means sums its clusters feature by feature (:func:`_cluster_sums`).
_BINCOUNT_UP_TO = 4
#: Up to this many values (points times features) in a label, the M step forms every
#: component's covariance in one stacked product; beyond, one product per component is
#: cheaper (docs, Performance).
_BATCHED_UP_TO = 8192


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


def _assign(X_t: NDArray[np.float64], centers: NDArray[np.float64]) -> NDArray[np.intp]:
    """Nearest centre of each point of ``X_t`` (d, n), by ``|c|^2 - 2 x.c`` as sklearn's Lloyd
    kernel, the first of equal ones.

    The first minimum row by row (a strict ``<`` against the best so far), not ``argmin``
    along the short axis, which numpy runs point by point (docs, Performance).
    """
    scores = np.einsum("ij,ij->i", centers, centers)[:, None] - 2.0 * (centers @ X_t)
    best = scores[0].copy()
    labels = np.zeros(X_t.shape[1], dtype=np.intp)
    for j in range(1, scores.shape[0]):
        closer = scores[j] < best
        np.copyto(labels, j, where=closer)
        np.minimum(best, scores[j], out=best)
    return labels


def _cluster_sums(
    X: NDArray[np.float64], X_t: NDArray[np.float64], labels: NDArray[np.intp], k: int
) -> NDArray:
    """The sum of each cluster's points (``X``, and ``X_t`` its transpose), shape (k, d).

    Feature by feature with ``bincount`` in up to :data:`_BINCOUNT_UP_TO` features, else one
    matrix product with the clusters' indicator rows, whichever is faster there (docs,
    Performance). Either sums in another order than scikit-learn's chunked kernel, which
    differs by rounding only.
    """
    if X.shape[1] <= _BINCOUNT_UP_TO:
        return np.stack([np.bincount(labels, col, minlength=k) for col in X_t], axis=1)
    return (labels == np.arange(k)[:, None]).astype(np.float64) @ X


def kmeans_labels(
    X: NDArray[np.float64], k: int, random_state: np.random.RandomState, tol: float = 1e-4
) -> NDArray[np.intp]:
    """The labels of ``KMeans(n_clusters=k, n_init=1, random_state=random_state).fit(X)``.

    Dense float64 data, unit sample weights, the Lloyd algorithm, ``max_iter=300``: centre the
    data, seed by k-means++, then alternate assignment and mean until the labels stop changing
    or the centres move less than ``tol`` times the mean feature variance, with scikit-learn's
    relocation of empty clusters to the points farthest from their centres.
    """
    X_c = X - column_mean(X)
    return _lloyd(X_c, np.ascontiguousarray(X_c.T), k, random_state, _kmeans_tol(X, tol))


def _kmeans_tol(X: NDArray[np.float64], tol: float = 1e-4) -> float:
    """k-means' stopping shift: ``tol`` times the mean feature variance of ``X``."""
    return float(np.mean(column_var(X)) * tol)


def _lloyd(
    X: NDArray[np.float64],
    X_t: NDArray[np.float64],
    k: int,
    random_state: np.random.RandomState,
    tol: float,
) -> NDArray[np.intp]:
    """:func:`kmeans_labels` of the centred points ``X`` (and ``X_t``, their transpose),
    stopping at the absolute shift ``tol``."""
    n = X.shape[0]
    centers = _kmeans_plusplus(X, k, np.einsum("ij,ij->i", X, X), random_state)
    labels_old: NDArray[np.intp] = np.full(n, -1, dtype=np.intp)
    strict = False
    for _ in range(300):
        labels = _assign(X_t, centers)
        counts = np.bincount(labels, minlength=k).astype(np.float64)
        sums = _cluster_sums(X, X_t, labels, k)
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
        labels = _assign(X_t, centers)
    return labels


# The EM below keeps per-component arrays as (k, n), components first: numpy reduces over a
# leading axis of a few rows much faster than over a trailing axis of a few columns (docs,
# Performance), and such reductions are most of an E step. It works on the label's points
# centred on their mean (:class:`_Centred`); the means it returns are moved back.


@dataclass(frozen=True, eq=False)
class _Centred:
    """A label's points centred on their mean, in the three layouts the EM reads."""

    centre: NDArray[np.float64]
    X: NDArray[np.float64]  # (n, d)
    X_t: NDArray[np.float64]  # (d, n)
    ones_t: NDArray[np.float64]  # (d + 1, n): X_t over a row of ones

    @classmethod
    def of(cls, X: NDArray[np.float64]) -> _Centred:
        centre = column_mean(X)
        Xc = X - centre
        n, d = Xc.shape
        ones_t = np.empty((d + 1, n))
        ones_t[:d] = Xc.T
        ones_t[d] = 1.0
        return cls(centre=centre, X=Xc, X_t=ones_t[:d], ones_t=ones_t)


def _m_step(
    data: _Centred, resp: NDArray[np.float64], reg_covar: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Counts, means and covariances from responsibilities ``resp`` of shape (k, n)."""
    nk = resp.sum(axis=1) + _EPS10
    means = (resp @ data.X) / nk[:, None]
    k, d = means.shape
    # scikit-learn's formula on each component's weighted residuals, feature-major (faster
    # than point-major residuals but in 32 features; docs, Performance). The second moments
    # less the means' outer products would take one product for all components, but lose the
    # small variances of a component far from the label's mean (a relative error of
    # eps * |mean|^2 / variance, 1e-5 on a two-point component in the tests).
    if data.X.size <= _BATCHED_UP_TO:
        # a small label: all components' residual products in one stacked product
        diff_t = data.X_t[None, :, :] - means[:, :, None]
        cov = (resp[:, None, :] * diff_t) @ diff_t.transpose(0, 2, 1) / nk[:, None, None]
    else:
        cov = np.empty((k, d, d))
        for j in range(k):
            diff = data.X_t - means[j][:, None]
            cov[j] = (diff * resp[j]) @ diff.T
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
    # The inverse of each triangular factor (LAPACK's trtri, as scikit-learn's
    # solve_triangular against the identity), faster than numpy's batched general inverse in
    # many features (docs, Performance).
    prec = np.empty_like(chol)
    for j, factor in enumerate(chol):
        prec[j] = lapack.dtrtri(factor, lower=1)[0].T
    return prec


def _weighted_log_prob(
    ones_t: NDArray[np.float64],
    weights: NDArray[np.float64],
    means: NDArray[np.float64],
    prec_chol: NDArray[np.float64],
) -> NDArray[np.float64]:
    """log(w_j N_j(x)) for every component and point; ``ones_t`` is (d + 1, n), the points
    over a row of ones (:class:`_Centred`). Shape (k, n)."""
    d = ones_t.shape[0] - 1
    k = means.shape[0]
    # Whitened residuals U_j^T x - U_j^T mu_j of all components from one matrix product (the
    # shift rides on the row of ones), their squared norms summed block by block.
    whiten = np.empty((k, d, d + 1))
    whiten[:, :, :d] = prec_chol.transpose(0, 2, 1)
    whiten[:, :, d] = -np.einsum("kd,kde->ke", means, prec_chol)
    z = whiten.reshape(k * d, d + 1) @ ones_t
    z *= z
    maha = z.reshape(k, d, -1).sum(axis=1)
    log_det = np.log(np.diagonal(prec_chol, axis1=1, axis2=2)).sum(axis=1)
    return (-0.5 * d * _LOG_2PI + log_det + np.log(weights))[:, None] - 0.5 * maha


def _log_norm(wlp: NDArray[np.float64]) -> NDArray[np.float64]:
    """log sum_j exp(wlp[j]) over the components (axis 0)."""
    top = wlp.max(axis=0)
    return top + np.log(np.exp(wlp - top).sum(axis=0))


def _run_em(
    data: _Centred,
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
        wlp = _weighted_log_prob(data.ones_t, weights, means, prec_chol)
        log_norm = _log_norm(wlp)
        with np.errstate(under="ignore"):
            resp = np.exp(wlp - log_norm)
        nk, means, cov = _m_step(data, resp, reg_covar)
        weights = nk / nk.sum()
        prec_chol = _precision_cholesky(cov)
        lower_bound = float(log_norm.mean())
        if abs(lower_bound - previous) < tol:
            break
    return lower_bound, (weights, means, cov, prec_chol, n_iter)


def _scored(data: _Centred, best: tuple[NDArray, NDArray, NDArray, NDArray, int]) -> MixtureFit:
    """The fit ``best`` with its BIC on the points, as ``GaussianMixture.bic``; its means
    moved back from the centred points."""
    weights, means, cov, prec_chol, n_iter = best
    n, d = data.X.shape
    k = weights.shape[0]
    score = float(_log_norm(_weighted_log_prob(data.ones_t, weights, means, prec_chol)).mean())
    n_params = int(k * d * (d + 1) / 2.0 + k * d + k - 1)
    bic = -2.0 * score * n + n_params * np.log(n)
    return MixtureFit(
        weights=weights, means=means + data.centre, covariances=cov, bic=bic, n_iter=n_iter
    )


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
    random_state = check_random_state(seed)
    best: tuple[NDArray, NDArray, NDArray, NDArray, int] | None = None
    max_lower_bound = -np.inf
    data = _Centred.of(X)  # k-means centres the points the same way: it reads these
    kmeans_tol = _kmeans_tol(X)
    for _ in range(n_init):
        labels = _lloyd(data.X, data.X_t, n_components, random_state, kmeans_tol)
        resp = np.zeros((n_components, n))
        resp[labels, np.arange(n)] = 1.0
        nk, means, cov = _m_step(data, resp, reg_covar)
        weights = nk / n
        prec_chol = _precision_cholesky(cov)
        lower_bound, run = _run_em(
            data, weights, means, prec_chol, reg_covar=reg_covar, max_iter=max_iter, tol=tol
        )
        if lower_bound > max_lower_bound or max_lower_bound == -np.inf:
            max_lower_bound = lower_bound
            best = run
    assert best is not None
    return _scored(data, best)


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
    data = _Centred.of(X)
    prec_chol = _precision_cholesky(np.asarray(covariances, dtype=np.float64))
    _, run = _run_em(
        data,
        np.asarray(weights, dtype=np.float64),
        np.asarray(means, dtype=np.float64) - data.centre,
        prec_chol,
        reg_covar=reg_covar,
        max_iter=max_iter,
        tol=tol,
    )
    return _scored(data, run)
