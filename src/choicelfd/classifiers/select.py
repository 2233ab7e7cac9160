"""The policy's default classifier: Gaussian mixtures, or a random forest where it is better.

The paper's classifier is a Gaussian mixture per action (:class:`~choicelfd.GMMClassifier`). It
suits smooth, noisy boundaries in a few continuous features, such as the paper's own domain. A
teacher that follows sharp rules on single features (a gap below 25 m, a heading equal to 2, a
grid cell) draws boundaries that a few Gaussians cannot follow, and a random forest learns them
from far fewer demonstrations (measured on the third-party domains: docs, research, domains).

:func:`choose_classifier` decides between the two from the demonstrations themselves: both are
cross-validated on the same folds, and the forest is taken when it is right more often than the
mixtures on the demonstrations where exactly one of the two is right (the better cross-validated
accuracy, as a grid search picks; a tie keeps the mixtures, so on data where both do equally well
nothing changes). A significance test instead kept the mixtures too long (the same page).

On discrete states (:func:`discrete_states`: every feature takes at most half as many values as
there are states, as a grid's positions and headings or one-hot codes do) the forest is taken
without a comparison. A mixture models a density over continuous features; where the same
states recur exactly its covariances collapse to ``reg_covar`` and its confidence stops meaning
anything (near 1 everywhere on one-hot features).

Elsewhere the choice is made on the first ``2**k`` demonstrations for the largest ``2**k`` at
most their number (from 32 on; below, the mixtures): a pure function of the demonstrations,
remade only when their number doubles, and remembered in the fit cache between retrains.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import KFold, cross_val_predict

from choicelfd.accel.cache import FitCache, points_key
from choicelfd.classifiers.gmm import GMMClassifier

__all__ = ["FIRST_CHOICE", "choose_classifier", "default_forest", "discrete_states"]

#: The number of demonstrations at which the choice is first made (then at every doubling).
FIRST_CHOICE = 32
_FOLDS = 5


def discrete_states(X: ArrayLike) -> bool:
    """Whether the states are discrete: every feature takes at most half as many distinct
    values as there are states (a grid's positions and headings, one-hot codes), so that the
    same state recurs across trials. Continuous features (positions, speeds) never repeat."""
    X = np.asarray(X, dtype=np.float64)
    n = X.shape[0]
    if X.ndim != 2 or n < 2:
        return False
    return all(np.unique(X[:, j]).size <= n // 2 for j in range(X.shape[1]))


def default_forest(seed: int | None) -> RandomForestClassifier:
    """The forest :func:`choose_classifier` may choose: 50 fully grown trees."""
    return RandomForestClassifier(n_estimators=50, random_state=seed)


def choose_classifier(
    X: NDArray[np.float64],
    codes: NDArray[np.intp],
    *,
    seed: int | None,
    cache: FitCache | None = None,
) -> tuple[str, Any]:
    """``("gmm", None)`` or ``("forest", RandomForestClassifier)`` for demonstrations ``X, codes``.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        The demonstrated states (as the policy sees them, scaled).
    codes : ndarray of shape (n_samples,)
        The demonstrated actions as integer codes.
    seed : int or None
        Seeds the folds and both classifiers.
    cache : FitCache, optional
        Remembers the choice for the same first demonstrations and seed.

    Returns
    -------
    name : {"gmm", "forest"}
    classifier : None or RandomForestClassifier
        What the policy passes on as its classifier (``None``: the mixtures).
    """
    n = X.shape[0]
    if np.unique(codes).size < 2:
        return "gmm", None
    m = 1 << (n.bit_length() - 1)
    Xm, ym = X[:m], codes[:m]
    if discrete_states(Xm):  # judged on the same first demonstrations as the comparison
        return "forest", default_forest(seed)
    if n < FIRST_CHOICE:
        return "gmm", None
    key = ("classifier-choice", points_key(Xm), points_key(ym.astype(np.int64)), seed)
    hit, name = (False, "") if cache is None else cache.get(key)
    if not hit:
        name = "forest" if _forest_is_better(Xm, ym, seed) else "gmm"
        if cache is not None:
            cache.put(key, name)
    return str(name), (default_forest(seed) if name == "forest" else None)


def _forest_is_better(X: NDArray[np.float64], y: NDArray[np.intp], seed: int | None) -> bool:
    folds = KFold(_FOLDS, shuffle=True, random_state=seed)
    gmm = cross_val_predict(GMMClassifier(random_state=seed), X, y, cv=folds)
    forest = cross_val_predict(default_forest(seed), X, y, cv=folds)
    only_forest = int(np.sum((forest == y) & (gmm != y)))
    only_gmm = int(np.sum((gmm == y) & (forest != y)))
    return only_forest > only_gmm
