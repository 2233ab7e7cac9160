"""Option classes where the demonstrations are not separable: a local test of label mixing.

The paper (section V) defines an option class as a region whose labels "cannot be separated by
the classifier". Algorithm 1 approximates that by the classifier's low-confidence set, which
measured covers only about half of a region of random choices (ALGORITHM.md, section 4). This
module tests the definition directly and locally, one point at a time:

    A point belongs to an option region when, among its ``k`` nearest demonstrations, a
    leave-one-out nearest-neighbour classifier agrees with the labels no more often than chance
    agreement given the labels' proportions (a one-sided binomial test at level ``alpha``).

A clean boundary between two single-action regions has mixed neighbourhoods too, but there a
point's nearest neighbour nearly always shares its label, so the agreement beats chance and the
boundary stays separable. Where two actions were demonstrated at random, the nearest neighbour
agrees only by chance: no classifier can separate them, and the region becomes an option.

Two further rules keep option classes from swallowing structure:

- :func:`extend_ring` adds, once (no iteration), the points next to an option region that are
  themselves in conflict (a differently labelled neighbour within the linking radius) and carry
  one of its actions, so the region's rim is covered without growing into clean ground;
- :func:`restrict_throughout` keeps in an option's action set only the actions demonstrated
  *throughout* it: an action must occur among the ``k`` nearest demonstrations of at least a
  share ``throughout`` of the option's points. Points of a dropped action leave the option, so
  an option never offers an action the data show only at its edge (the O-FLR in front of the
  post where Forward collides).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.stats import binom

__all__ = [
    "LocalSeparability",
    "NeighbourGeometry",
    "extend_ring",
    "inseparable_groups",
    "inseparable_mask",
    "local_separability",
    "neighbour_geometry",
    "restrict_throughout",
    "split_region",
]


@dataclass(frozen=True, eq=False)
class LocalSeparability:
    """The local test of :func:`local_separability`, point by point.

    Attributes
    ----------
    neighbours : ndarray of int, shape (n_samples, k)
        Each point's ``k`` nearest demonstrations, itself first.
    agreement : ndarray of float, shape (n_samples,)
        Share of the neighbourhood whose leave-one-out nearest neighbour (inside it) has the
        same label.
    chance : ndarray of float, shape (n_samples,)
        Agreement expected from the labels' proportions alone: ``sum_a p_a ** 2``.
    p_value : ndarray of float, shape (n_samples,)
        One-sided binomial p-value of the agreement beating chance (1 for a neighbourhood of
        one label).
    mixed : ndarray of bool, shape (n_samples,)
        The point's *near* neighbourhood (itself and its ``max(3, k // 3)`` nearest
        demonstrations, :attr:`near`) holds more than one label: the point is in local conflict.
        The test's ``k`` points judge whether that conflict is separable; the near ones make
        sure the conflict is the point's own, not a minority label elsewhere in a sparse
        neighbourhood.
    """

    neighbours: NDArray[np.intp]
    agreement: NDArray[np.float64]
    chance: NDArray[np.float64]
    p_value: NDArray[np.float64]
    mixed: NDArray[np.bool_]

    @property
    def near(self) -> NDArray[np.intp]:
        """Each point and its ``max(3, k // 3)`` nearest demonstrations."""
        m = min(self.neighbours.shape[1], max(3, self.neighbours.shape[1] // 3) + 1)
        return self.neighbours[:, :m]

    def inseparable(self, alpha: float) -> NDArray[np.bool_]:
        """Mixed neighbourhoods whose agreement does not beat chance at level ``alpha``."""
        return self.mixed & (self.p_value > alpha)


def _check_k(k: int, name: str = "k") -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 3:
        raise ValueError(f"{name} must be an int >= 3; got {k!r}")
    return int(k)


@dataclass(frozen=True, eq=False)
class NeighbourGeometry:
    """Where each point's neighbours are: what :func:`local_separability` computes from ``X``.

    The labels do not enter it, so a retrain after one more demonstration can update it for the
    rows that new point reaches instead of recomputing it (:func:`neighbour_geometry`).

    Attributes
    ----------
    X : ndarray of shape (n_samples, n_features)
    neighbours : ndarray of int, shape (n_samples, k)
        Each point's ``k`` nearest demonstrations, itself first, before ``max_distance`` applies.
    distances : ndarray of shape (n_samples, k)
    valid : ndarray of bool, shape (n_samples, k)
        Within ``max_distance`` (the point itself always).
    nearest : ndarray of int, shape (n_samples, k)
        For each valid member of a neighbourhood, the index (inside it) of its nearest other
        valid member.
    """

    X: NDArray[np.float64]
    neighbours: NDArray[np.intp]
    distances: NDArray[np.float64]
    valid: NDArray[np.bool_]
    nearest: NDArray[np.intp]


def _within(dist: NDArray[np.float64], bound: float | None) -> NDArray[np.bool_]:
    """Neighbours within ``bound`` (all when ``None``); a point is always its own neighbour."""
    valid = np.ones(dist.shape, dtype=bool) if bound is None else dist <= bound
    valid[:, 0] = True
    return valid


def _nearest_within(
    X: NDArray[np.float64], nb: NDArray[np.intp], valid: NDArray[np.bool_]
) -> NDArray[np.intp]:
    """For each valid member of each neighbourhood, its nearest other valid member (an index)."""
    n, kk = nb.shape
    pts = X[nb]  # (n, kk, d)
    # Squared distances inside each neighbourhood, one coordinate at a time: in 2-D the same
    # numbers as einsum over the (n, k, k, d) differences, in 1.2 ms instead of 4.1 at 2,000
    # points, without building that array.
    d2 = np.zeros((n, kk, kk))
    for j in range(pts.shape[2]):
        col = pts[:, :, j]
        step = col[:, :, None] - col[:, None, :]
        step *= step
        d2 += step
    d2[:, np.arange(kk), np.arange(kk)] = np.inf
    d2[~np.broadcast_to(valid[:, None, :], d2.shape)] = np.inf
    return d2.argmin(axis=2)


def neighbour_geometry(
    X: ArrayLike,
    k: int = 12,
    max_distance: float | None = None,
    previous: NeighbourGeometry | None = None,
) -> NeighbourGeometry:
    """The neighbourhoods of :func:`local_separability`, updated from ``previous`` when it can.

    With ``previous`` computed for ``X`` without its last row (one more demonstration since),
    only the rows the new point enters (those whose k-th neighbour is not nearer than it), the
    new row, and the rows whose ``max_distance`` test changed are recomputed: at 2,000 points
    about 1 ms instead of 8 (benchmarks/run.py). The result is the full computation's: where
    two neighbours of a row are at exactly the same distance, their order could depend on the
    tree, and the whole is recomputed.
    """
    X = np.asarray(X, dtype=np.float64)
    n = X.shape[0]
    kk = min(_check_k(k), n)
    bound = None if max_distance is None else float(max_distance)
    tree = cKDTree(X)
    prev = previous
    if (
        prev is not None
        and prev.neighbours.shape[1] == kk
        and prev.X.shape[0] in (n - 1, n)
        and prev.X.shape[1] == X.shape[1]
        and np.array_equal(prev.X, X[: prev.X.shape[0]])
    ):
        m = prev.X.shape[0]
        nb = np.empty((n, kk), dtype=np.intp)
        dist = np.empty((n, kk))
        nb[:m], dist[:m] = prev.neighbours, prev.distances
        rows = np.arange(m, n)
        if m < n:
            reach = np.sqrt(((prev.X - X[-1]) ** 2).sum(axis=1))
            # Conservative: a row the new point might enter is recomputed by the tree.
            rows = np.r_[np.flatnonzero(reach <= prev.distances[:, -1] * (1 + 1e-9) + 1e-12), rows]
        if rows.size:
            d_rows, nb_rows = tree.query(X[rows], k=kk)
            nb[rows] = np.asarray(nb_rows, dtype=np.intp).reshape(rows.size, kk)
            dist[rows] = np.asarray(d_rows).reshape(rows.size, kk)
        if not np.any(dist[:, 1:] == dist[:, :-1]):
            valid = _within(dist, bound)
            redo = np.zeros(n, dtype=bool)
            redo[rows] = True
            redo[:m] |= (valid[:m] != prev.valid).any(axis=1)
            nearest = np.empty((n, kk), dtype=np.intp)
            nearest[:m] = prev.nearest
            idx = np.flatnonzero(redo)
            if idx.size:
                masked = np.where(valid[idx], nb[idx], nb[idx, :1])
                nearest[idx] = _nearest_within(X, masked, valid[idx])
            return NeighbourGeometry(X.copy(), nb, dist, valid, nearest)
    d_all, nb_all = tree.query(X, k=kk)
    nb = np.asarray(nb_all, dtype=np.intp).reshape(n, kk)
    dist = np.asarray(d_all).reshape(n, kk)
    valid = _within(dist, bound)
    nearest = _nearest_within(X, np.where(valid, nb, nb[:, :1]), valid)
    return NeighbourGeometry(X.copy(), nb, dist, valid, nearest)


def local_separability(
    X: ArrayLike,
    codes: ArrayLike,
    k: int = 12,
    max_distance: float | None = None,
    geometry: NeighbourGeometry | None = None,
) -> LocalSeparability:
    """Test, around every point, whether its neighbourhood's labels are separable.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features)
    codes : array-like of int, shape (n_samples,)
        The demonstrated action of each point, as an integer code.
    k : int, default=12
        Neighbourhood size, the point itself included (capped at ``n_samples``).
    max_distance : float or None, default=None
        Only demonstrations within this distance count as neighbours, so that in sparse data
        a neighbourhood stays local; a dropped neighbour is replaced by the point itself in
        :attr:`LocalSeparability.neighbours`.
    geometry : NeighbourGeometry, optional
        The neighbourhoods of ``X``, ``k`` and ``max_distance`` (:func:`neighbour_geometry`),
        when already computed.

    Returns
    -------
    LocalSeparability
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    k = _check_k(k)
    n = X.shape[0]
    kk = min(k, n)
    if kk < 2:
        zeros = np.zeros(n)
        return LocalSeparability(
            np.arange(n)[:, None], np.ones(n), np.ones(n), np.ones(n), zeros.astype(bool)
        )
    geo = neighbour_geometry(X, k, max_distance) if geometry is None else geometry
    valid = geo.valid
    nb = np.where(valid, geo.neighbours, geo.neighbours[:, :1])
    size = valid.sum(axis=1)
    lab = codes[nb]  # (n, kk)
    nearest = geo.nearest  # (n, kk): index inside the neighbourhood
    agree = (np.take_along_axis(lab, nearest, axis=1) == lab) & valid
    agree_n = agree.sum(axis=1)
    n_codes = int(codes.max()) + 1 if codes.size else 1
    counts = np.stack([((lab == c) & valid).sum(axis=1) for c in range(n_codes)], axis=1)
    shares = counts / size[:, None]
    chance = (shares**2).sum(axis=1)
    m = min(kk, max(3, k // 3) + 1)
    near = lab[:, :m]
    mixed = (near != near[:, :1]).any(axis=1)
    # P(agreements >= observed | Binomial(size, chance)): small when the labels are separable.
    pure = (counts > 0).sum(axis=1) == 1
    p_value = np.where(pure | (size < 2), 1.0, binom.sf(agree_n - 1, size, chance))
    return LocalSeparability(nb, agree_n / size, chance, p_value, mixed)


def inseparable_mask(
    X: ArrayLike, codes: ArrayLike, k: int = 12, alpha: float = 0.05
) -> NDArray[np.bool_]:
    """Points whose neighbourhood's labels are not separable (see :func:`local_separability`).

    Examples
    --------
    >>> from choicelfd.datasets import make_random_band
    >>> X, y, band = make_random_band(random_state=0)
    >>> codes = (y != "F").astype(int) + (y == "R")
    >>> m = inseparable_mask(X, codes)
    >>> bool(m[band].mean() > 0.8), bool(m[~band].mean() < 0.05)
    (True, True)
    """
    if not (0 < float(alpha) < 1):
        raise ValueError(f"alpha must be in (0, 1); got {alpha!r}")
    return local_separability(X, codes, k).inseparable(float(alpha))


def extend_ring(
    X: ArrayLike,
    codes: ArrayLike,
    members: ArrayLike,
    radius: float,
) -> NDArray[np.bool_]:
    """Add once the conflicting points beside an option region that carry one of its actions.

    A point joins when it lies within ``radius`` of a member, was demonstrated with an action
    some member within ``radius`` was also demonstrated with, and has a differently labelled
    neighbour within ``radius``. One ring only: the region's rim, not a flood fill.
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    members = np.asarray(members, dtype=bool)
    out = members.copy()
    if not members.any() or X.shape[0] < 2:
        return out
    # Every pair within ``radius`` at once, both ways round: the same neighbours as one
    # ``query_ball_point`` per point, in one call (2 ms instead of 14 at 2,000 points).
    pairs = cKDTree(X).query_pairs(radius, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    n = X.shape[0]
    same_member = np.zeros(n, dtype=bool)
    same_member[i[members[j] & (codes[j] == codes[i])]] = True
    differs = np.zeros(n, dtype=bool)
    differs[i[codes[j] != codes[i]]] = True
    out |= ~members & same_member & differs
    return out


def restrict_throughout(
    groups: list[tuple[NDArray[np.intp], frozenset[int]]],
    codes: ArrayLike,
    neighbours: NDArray[np.intp],
    throughout: float = 0.5,
    min_size: int = 3,
) -> list[tuple[NDArray[np.intp], frozenset[int]]]:
    """Keep in each option only the actions demonstrated throughout it.

    Parameters
    ----------
    groups : list of (indices, action codes)
        Candidate option classes (from :func:`~choicelfd.options.find_option_groups`).
    codes : array-like of int
        Demonstrated action codes.
    neighbours : ndarray of int, shape (n_samples, m)
        Each point and its nearest demonstrations (:attr:`LocalSeparability.near`).
    throughout : float, default=0.5
        An action stays when it occurs among the near neighbours of at least this share of
        the group's points. Dropping an action removes its points from the group; a group left
        with ``min_size`` points or fewer, or with one action, is no option.
    min_size : int, default=3

    Returns
    -------
    list of (indices, action codes)
    """
    codes = np.asarray(codes, dtype=np.intp)
    out = []
    for idx, acts in groups:
        current = idx
        kept = set(acts)
        while True:
            nb_codes = codes[neighbours[current]]  # (m, k)
            share = {a: float(np.mean((nb_codes == a).any(axis=1))) for a in kept}
            drop = {a for a, s in share.items() if s < throughout}
            if not drop:
                break
            kept -= drop
            current = current[np.isin(codes[current], sorted(kept))]
            if current.size == 0 or len(kept) < 2:
                break
        if current.size > min_size and len(kept) > 1:
            out.append((current, frozenset(int(a) for a in kept)))
    return out


def split_region(
    region: NDArray[np.intp],
    codes: ArrayLike,
    neighbours: NDArray[np.intp],
    members: ArrayLike,
    throughout: float | None = 0.5,
    min_size: int = 3,
) -> list[tuple[NDArray[np.intp], frozenset[int]]]:
    """The options of one region, split where its conflict is with actions an option lacks.

    A point stays in an option when its local conflict is the option's own: a point whose near
    neighbours (:attr:`LocalSeparability.near`) disagree with it only through actions the
    option does not offer belongs to another conflict (Forward beside Left at the left edge of
    the post is no part of an O-FR on its right). Such points leave the option, and the
    region's points the option did not keep (these and the points of actions dropped by
    :func:`restrict_throughout`) are grouped again (:func:`neighbourhood_components`) and
    split in turn. Each round takes points out of a region, so it ends.

    Parameters
    ----------
    region : ndarray of int
        Indices of one connected region of candidate points.
    codes : array-like of int
        Demonstrated action codes.
    neighbours : ndarray of int, shape (n_samples, m)
        Each point and its nearest demonstrations (:attr:`LocalSeparability.near`).
    members : array-like of bool
        The inseparable points: a region needs one of them to hold an option.
    throughout : float or None, default=0.5
        See :func:`restrict_throughout`; ``None`` keeps every action.
    min_size : int, default=3
        An option needs more than this many points.

    Returns
    -------
    list of (indices, action codes)
    """
    codes = np.asarray(codes, dtype=np.intp)
    members = np.asarray(members, dtype=bool)

    def may_hold_option(part: NDArray[np.intp]) -> bool:
        return (
            part.size > min_size and bool(members[part].any()) and np.unique(codes[part]).size > 1
        )

    out: list[tuple[NDArray[np.intp], frozenset[int]]] = []
    pending = [np.asarray(region, dtype=np.intp)]
    while pending:
        part = pending.pop()
        if not may_hold_option(part):
            continue
        acts = frozenset(int(a) for a in np.unique(codes[part]))
        groups = [(part, acts)]
        if throughout is not None:
            groups = restrict_throughout(groups, codes, neighbours, throughout, min_size)
        kept = part[:0]
        for idx, kept_acts in groups:
            nb = codes[neighbours[idx]]
            own = np.isin(nb, sorted(kept_acts))
            rival = (own & (nb != codes[idx][:, None])).any(axis=1)
            foreign = (~own).any(axis=1)
            idx = idx[rival | ~foreign]
            idx_acts = frozenset(int(a) for a in np.unique(codes[idx]))
            if idx.size > min_size and len(idx_acts) > 1:
                out.append((idx, idx_acts))
                kept = idx
        rest = np.setdiff1d(part, kept)
        # Nothing taken out, or too little left for any part of it to hold an option.
        if rest.size < part.size and may_hold_option(rest):
            pending.extend(_components_within(neighbours, rest))
    out.sort(key=lambda g: int(g[0].min()))
    return out


def neighbourhood_components(
    neighbours: NDArray[np.intp], mask: ArrayLike
) -> list[NDArray[np.intp]]:
    """Connected components of the points in ``mask``, linked through their neighbourhoods.

    Two members are linked when one is among the other's near neighbours
    (:attr:`LocalSeparability.near`, within the test's ``max_distance``), so a region of
    scattered points stays whole where a fixed linking radius would break it into pieces.
    """
    return _components_within(neighbours, np.flatnonzero(np.asarray(mask, dtype=bool)))


def _components_within(
    neighbours: NDArray[np.intp], idx: NDArray[np.intp]
) -> list[NDArray[np.intp]]:
    """:func:`neighbourhood_components` of the points ``idx`` (sorted), on their graph alone.

    The graph has ``len(idx)`` nodes, not one per point: a split regroups small remainders many
    times per fit.
    """
    pos = np.full(neighbours.shape[0], -1, dtype=np.intp)
    pos[idx] = np.arange(idx.size)
    rows = np.repeat(np.arange(idx.size), neighbours.shape[1])
    cols = pos[neighbours[idx]].ravel()
    keep = (cols >= 0) & (cols != rows)
    graph = coo_matrix(
        (np.ones(int(keep.sum()), dtype=np.int8), (rows[keep], cols[keep])),
        shape=(idx.size, idx.size),
    )
    _, comp = connected_components(graph, directed=False)
    groups = [idx[comp == c] for c in np.unique(comp)]
    groups.sort(key=lambda g: int(g.min()))
    return groups


def inseparable_groups(
    X: ArrayLike,
    codes: ArrayLike,
    separability: LocalSeparability,
    *,
    alpha: float = 0.05,
    radius: float | None = None,
    ring: bool = True,
    throughout: float | None = 0.5,
    min_size: int = 3,
    extra: ArrayLike | None = None,
    absorb: ArrayLike | None = None,
    split: bool = False,
) -> list[tuple[NDArray[np.intp], frozenset[int]]]:
    """The option classes of the ``"inseparable"`` rule: points, then regions, then actions.

    1. Members: points whose neighbourhood is not separable (:meth:`LocalSeparability.inseparable`),
       plus ``extra`` (e.g. the points of earlier option classes);
    2. with ``ring`` (and a ``radius``), the conflicting points at the rim (:func:`extend_ring`);
    3. regions: connected components through the neighbourhoods
       (:func:`neighbourhood_components`) of the members and of the ``absorb`` points (e.g. the
       points the classifier misclassifies); a region that holds at least one member, more
       than ``min_size`` points and more than one action is an option candidate;
    4. with ``throughout``, each candidate keeps only the actions demonstrated throughout it
       (:func:`restrict_throughout`).

    Returns
    -------
    list of (indices, action codes)
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    members = separability.inseparable(alpha)
    if extra is not None:
        members = members | np.asarray(extra, dtype=bool)
    if ring and radius is not None:
        members = extend_ring(X, codes, members, radius)
    candidates = members if absorb is None else members | np.asarray(absorb, dtype=bool)
    if split:
        groups = []
        for comp in neighbourhood_components(separability.near, candidates):
            groups.extend(
                split_region(comp, codes, separability.near, members, throughout, min_size)
            )
        return groups
    groups = []
    for comp in neighbourhood_components(separability.near, candidates):
        acts = frozenset(int(a) for a in np.unique(codes[comp]))
        if comp.size > min_size and len(acts) > 1 and members[comp].any():
            groups.append((comp, acts))
    if throughout is not None:
        groups = restrict_throughout(groups, codes, separability.near, throughout, min_size)
    return groups
