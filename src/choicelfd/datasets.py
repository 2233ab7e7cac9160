"""Synthetic demonstration sets for examples, tests and studies of option classes.

Like ``sklearn.datasets.make_*``: small generators whose ground truth is known, so that what a
policy learns can be checked against it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["make_choice_band", "make_random_band", "make_separable"]


def _rng(random_state: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(random_state, np.random.Generator):
        return random_state
    return np.random.default_rng(random_state)


def make_random_band(
    n_clean: int = 150,
    n_band: int = 150,
    *,
    random_state: int | np.random.Generator | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.object_], NDArray[np.bool_]]:
    """Forward (``"F"``) demonstrations on the left; ``"L"`` or ``"R"`` at random in a band.

    The clean region is ``0 <= x < 4``, the band ``5 <= x < 10`` (``0 <= y < 10`` for both). In
    the band the teacher chose left or right by a fair coin: the demonstrations conflict, as at
    the obstacle when both ways round are right.

    Returns
    -------
    X : ndarray of shape (n_clean + n_band, 2)
    y : ndarray of object (str), shape (n_clean + n_band,)
    in_band : ndarray of bool
        Which points lie in the band of random choices.
    """
    rng = _rng(random_state)
    X_f = np.column_stack([rng.uniform(0, 4, n_clean), rng.uniform(0, 10, n_clean)])
    X_b = np.column_stack([rng.uniform(5, 10, n_band), rng.uniform(0, 10, n_band)])
    y = np.array(["F"] * n_clean + [str(a) for a in rng.choice(["L", "R"], n_band)], dtype=object)
    in_band = np.r_[np.zeros(n_clean, bool), np.ones(n_band, bool)]
    return np.vstack([X_f, X_b]), y, in_band


def make_separable(
    n: int = 100, *, random_state: int | np.random.Generator | None = None
) -> tuple[NDArray[np.float64], NDArray[np.object_]]:
    """Three well separated blobs, one action each (``"F"``, ``"L"``, ``"R"``): no choice."""
    rng = _rng(random_state)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 9.0]])
    labels = np.array(["F", "L", "R"], dtype=object)
    idx = rng.integers(0, 3, n)
    return centres[idx] + rng.normal(0, 0.8, (n, 2)), labels[idx]


def make_choice_band(
    n: int = 400,
    *,
    band: tuple[float, float] = (4.0, 6.0),
    actions: tuple[str, str] = ("F", "L"),
    random_state: int | np.random.Generator | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.object_], NDArray[np.int_]]:
    """A band of random choices between two clean single-action regions.

    States are uniform on ``[0, 10) x [0, 10)``. Left of the band (``x < band[0]``) the teacher
    always chose ``actions[0]``, right of it (``x >= band[1]``) always ``actions[1]``; inside
    the band either, by a fair coin. The band's labels are not separable by any classifier; the
    two boundaries of the band with the clean regions are.

    Returns
    -------
    X : ndarray of shape (n, 2)
    y : ndarray of object (str), shape (n,)
    region : ndarray of int, shape (n,)
        0 left clean region, 1 band, 2 right clean region.
    """
    lo, hi = float(band[0]), float(band[1])
    if not 0 < lo < hi < 10:
        raise ValueError(f"band must satisfy 0 < band[0] < band[1] < 10; got {band!r}")
    if len(actions) != 2 or actions[0] == actions[1]:
        raise ValueError(f"actions must be two distinct actions; got {actions!r}")
    rng = _rng(random_state)
    X = rng.uniform(0, 10, size=(n, 2))
    region = np.where(X[:, 0] < lo, 0, np.where(X[:, 0] < hi, 1, 2))
    coin = rng.integers(0, 2, n)
    pick = np.where(region == 0, 0, np.where(region == 2, 1, coin))
    y = np.array([actions[int(i)] for i in pick], dtype=object)
    return X, y, region
