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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.stats import binom

from choicelfd.accel.table import NeighbourTable, nearest_neighbours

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
    geometry : NeighbourGeometry or None
        The neighbourhoods the test was computed from (their pairs within a radius serve
        :func:`extend_ring`).
    """

    neighbours: NDArray[np.intp]
    agreement: NDArray[np.float64]
    chance: NDArray[np.float64]
    p_value: NDArray[np.float64]
    mixed: NDArray[np.bool_]
    geometry: NeighbourGeometry | None = None

    @property
    def near(self) -> NDArray[np.intp]:
        """Each point and its ``max(3, k // 3)`` nearest demonstrations."""
        m = min(self.neighbours.shape[1], max(3, self.neighbours.shape[1] // 3) + 1)
        return self.neighbours[:, :m]

    def inseparable(self, alpha: float) -> NDArray[np.bool_]:
        """Mixed neighbourhoods whose agreement does not beat chance at level ``alpha``."""
        return self.mixed & (self.p_value > alpha)


def _among(values: NDArray[np.intp], acts: Any) -> NDArray[np.bool_]:
    """Which of the action codes ``values`` are among ``acts``: ``np.isin`` by a lookup
    table, a tenth of its cost on the few codes of one option (the same mask)."""
    acts = np.asarray(acts, dtype=np.intp)
    if values.size == 0:
        return np.zeros(values.shape, dtype=bool)
    table = np.zeros(max(int(values.max()), int(acts.max(initial=0))) + 1, dtype=bool)
    table[acts] = True
    return table[values]


def _distinct(values: NDArray[np.intp]) -> NDArray[np.intp]:
    """``np.unique(values)`` of action codes, by counting where they are non-negative: the
    same sorted codes, faster on the few codes of one region (a split asks it thousands of
    times per fit at 20k demonstrations; docs, Performance)."""
    if values.size and values.min() >= 0:
        return np.flatnonzero(np.bincount(values))
    return np.unique(values)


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
    table : NeighbourTable or None
        The nearest-neighbour table the neighbourhoods were read from.
    """

    X: NDArray[np.float64]
    neighbours: NDArray[np.intp]
    distances: NDArray[np.float64]
    valid: NDArray[np.bool_]
    nearest: NDArray[np.intp]
    table: NeighbourTable | None = None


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
    # Squared distances inside each neighbourhood, one coordinate at a time: the same numbers
    # as einsum over the (n, k, k, d) differences, without building that array.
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
    *,
    table: NeighbourTable | None = None,
) -> NeighbourGeometry:
    """The neighbourhoods of :func:`local_separability`, updated from ``previous`` when it can.

    The neighbours come from ``table`` (a :class:`NeighbourTable` of ``X`` for ``k``) when
    given, else from ``previous``'s table updated for ``X`` (:func:`nearest_neighbours`). With
    ``previous`` computed for ``X`` without its last row (one more demonstration since), only
    the rows whose neighbours changed and the rows whose ``max_distance`` test changed are
    recomputed. The result is the full computation's: where two neighbours of a row are at
    exactly the same distance, their order could depend on the tree, and the whole is
    recomputed.
    """
    X = np.asarray(X, dtype=np.float64)
    n = X.shape[0]
    k = _check_k(k)
    kk = min(k, n)
    bound = None if max_distance is None else float(max_distance)
    prev = previous
    if table is None or table.k != k or not table.matches(X):
        table = nearest_neighbours(X, k, previous=None if prev is None else prev.table)
    if table.ties:  # the whole, from a tree asked for exactly k neighbours
        tree = table.tree if table.tree is not None else cKDTree(X)
        dist, nb = tree.query(X, k=kk)
        nb, dist = np.asarray(nb, dtype=np.intp).reshape(n, kk), np.asarray(dist).reshape(n, kk)
        valid = _within(dist, bound)
        nearest = _nearest_within(X, np.where(valid, nb, nb[:, :1]), valid)
        return NeighbourGeometry(table.X, nb, dist, valid, nearest, table)
    nb = np.ascontiguousarray(table.neighbours[:, :kk])
    dist = np.ascontiguousarray(table.distances[:, :kk])
    valid = _within(dist, bound)
    if (
        prev is not None
        and prev.neighbours.shape[1] == kk
        and prev.X.shape[0] in (n - 1, n)
        and prev.X.shape[1] == X.shape[1]
        and np.array_equal(prev.X, X[: prev.X.shape[0]])
    ):
        m = prev.X.shape[0]
        redo = np.ones(n, dtype=bool)
        redo[:m] = (nb[:m] != prev.neighbours).any(axis=1) | (valid[:m] != prev.valid).any(axis=1)
        nearest = np.empty((n, kk), dtype=np.intp)
        nearest[:m] = prev.nearest
        idx = np.flatnonzero(redo)
        if idx.size:
            masked = np.where(valid[idx], nb[idx], nb[idx, :1])
            nearest[idx] = _nearest_within(X, masked, valid[idx])
    else:
        nearest = _nearest_within(X, np.where(valid, nb, nb[:, :1]), valid)
    return NeighbourGeometry(table.X, nb, dist, valid, nearest, table)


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
    return LocalSeparability(nb, agree_n / size, chance, p_value, mixed, geo)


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
    *,
    table: NeighbourTable | None = None,
) -> NDArray[np.bool_]:
    """Add once the conflicting points beside an option region that carry one of its actions.

    A point joins when it lies within ``radius`` of a member, was demonstrated with an action
    some member within ``radius`` was also demonstrated with, and has a differently labelled
    neighbour within ``radius``. One ring only: the region's rim, not a flood fill. With
    ``table`` (a :class:`NeighbourTable` of ``X``), the pairs within ``radius`` come from the
    ones it keeps (:meth:`NeighbourTable.pairs_within`) instead of a query over all points.
    """
    X = np.asarray(X, dtype=np.float64)
    codes = np.asarray(codes, dtype=np.intp)
    members = np.asarray(members, dtype=bool)
    out = members.copy()
    if not members.any() or X.shape[0] < 2:
        return out
    if table is not None and table.matches(X):
        i, j = table.pairs_within(radius)
    else:
        # Every pair within ``radius`` at once, both ways round: the same neighbours as one
        # ``query_ball_point`` per point, in one call.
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
            current = current[_among(codes[current], sorted(kept))]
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
            part.size > min_size and bool(members[part].any()) and _distinct(codes[part]).size > 1
        )

    out: list[tuple[NDArray[np.intp], frozenset[int]]] = []
    pending = [np.asarray(region, dtype=np.intp)]
    while pending:
        part = pending.pop()
        if not may_hold_option(part):
            continue
        acts = frozenset(_distinct(codes[part]).tolist())
        groups = [(part, acts)]
        if throughout is not None:
            groups = restrict_throughout(groups, codes, neighbours, throughout, min_size)
        kept = part[:0]
        for idx, kept_acts in groups:
            nb = codes[neighbours[idx]]
            own = _among(nb, sorted(kept_acts))
            rival = (own & (nb != codes[idx][:, None])).any(axis=1)
            foreign = (~own).any(axis=1)
            idx = idx[rival | ~foreign]
            idx_acts = frozenset(_distinct(codes[idx]).tolist())
            if idx.size > min_size and len(idx_acts) > 1:
                out.append((idx, idx_acts))
                kept = idx
        # np.setdiff1d(part, kept), sorted, by a mask (a tenth of its cost on small parts)
        inside = np.zeros(codes.size, dtype=bool)
        inside[part] = True
        inside[kept] = False
        rest = np.flatnonzero(inside)
        # Nothing taken out, or too little left for any part of it to hold an option.
        if rest.size < part.size and may_hold_option(rest):
            pending.extend(_components_within(neighbours, rest))
    out.sort(key=lambda g: int(g[0].min()))
    return out


class SplitMemo:
    """The splits of one fit's regions (:func:`split_region`), looked up by what they read.

    A split reads a region's points, their actions, their neighbourhoods' rows, the actions
    of those neighbours and which points are members; nothing else. A retrain after one more
    demonstration leaves most regions with all of these the same, and finds their splits here
    (what it saves: docs, Performance). It keeps the splits its fit
    used and those of the fit before (``previous``), so it never holds more than two fits'.
    """

    def __init__(self, previous: SplitMemo | None = None) -> None:
        self._entries: dict[tuple[Any, ...], list[tuple[NDArray[np.intp], frozenset[int]]]] = {}
        self._previous = {} if previous is None else previous._entries
        self.hits = 0

    def __len__(self) -> int:
        return len(self._entries)

    def split(
        self,
        region: NDArray[np.intp],
        codes: NDArray[np.intp],
        neighbours: NDArray[np.intp],
        members: NDArray[np.bool_],
        throughout: float | None,
        min_size: int,
    ) -> list[tuple[NDArray[np.intp], frozenset[int]]]:
        """:func:`split_region` of ``region``, from the memo when it read the same."""
        rows = neighbours[region]
        key = (
            throughout,
            min_size,
            rows.shape,
            region.astype(np.intp, copy=False).tobytes(),
            rows.astype(np.intp, copy=False).tobytes(),
            codes[rows].astype(np.intp, copy=False).tobytes(),
            members[region].tobytes(),
        )
        found = self._entries.get(key)
        if found is None:
            found = self._previous.get(key)
        if found is None:
            found = split_region(region, codes, neighbours, members, throughout, min_size)
            for idx, _ in found:
                idx.flags.writeable = False  # shared with later fits
        else:
            self.hits += 1
        self._entries[key] = found
        return list(found)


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
    if idx.size == 0:
        return []
    pos = np.full(neighbours.shape[0], -1, dtype=np.intp)
    pos[idx] = np.arange(idx.size)
    rows = np.repeat(np.arange(idx.size), neighbours.shape[1])
    cols = pos[neighbours[idx]].ravel()
    keep = (cols >= 0) & (cols != rows)
    graph = coo_matrix(
        (np.ones(int(keep.sum()), dtype=np.int8), (rows[keep], cols[keep])),
        shape=(idx.size, idx.size),
    )
    n_comp, comp = connected_components(graph, directed=False)
    # Each component's points in their order, by one stable sort rather than a mask each.
    order = np.argsort(comp, kind="stable")
    groups = np.split(idx[order], np.cumsum(np.bincount(comp, minlength=n_comp))[:-1])
    groups.sort(key=lambda g: int(g[0]))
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
    split_memo: SplitMemo | None = None,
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
       (:func:`restrict_throughout`); with ``split``, each region is split where its conflict
       is with actions an option lacks (:func:`split_region`), through ``split_memo`` (a
       :class:`SplitMemo`) when one is given.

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
        geo = separability.geometry
        members = extend_ring(X, codes, members, radius, table=None if geo is None else geo.table)
    candidates = members if absorb is None else members | np.asarray(absorb, dtype=bool)
    if split:
        memo = SplitMemo() if split_memo is None else split_memo
        groups = []
        for comp in neighbourhood_components(separability.near, candidates):
            groups.extend(memo.split(comp, codes, separability.near, members, throughout, min_size))
        return groups
    groups = []
    for comp in neighbourhood_components(separability.near, candidates):
        acts = frozenset(_distinct(codes[comp]).tolist())
        if comp.size > min_size and len(acts) > 1 and members[comp].any():
            groups.append((comp, acts))
    if throughout is not None:
        groups = restrict_throughout(groups, codes, separability.near, throughout, min_size)
    return groups
