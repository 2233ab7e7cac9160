"""The library's option finder: option classes where the demonstrations are not separable."""

from __future__ import annotations

import contextvars
from concurrent.futures import ThreadPoolExecutor
from numbers import Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from sklearn.utils._param_validation import StrOptions

from choicelfd._params import Number
from choicelfd.accel.cache import FitCache
from choicelfd.choice_regions import (
    coincident_radius,
    confirm_pairs,
    out_of_bag_votes,
)
from choicelfd.classifiers.select import discrete_states
from choicelfd.options.finder import (
    Codes,
    EvidenceFinder,
    FitData,
    Groups,
    LabelFit,
    OnePass,
    Points,
)
from choicelfd.separability import (
    SplitMemo,
    inseparable_groups,
    local_separability,
    neighbour_geometry,
)

__all__ = ["InseparableOptions"]


#: The evidence each value of ``InseparableOptions(confirm=)`` asks of an option's pairs.
_CONFIRM: dict[str | None, frozenset[str]] = {
    None: frozenset(),
    "forest": frozenset({"forest"}),
    "coincide": frozenset({"coincide"}),
    "both": frozenset({"forest", "coincide"}),
}


def _same_place(X: Points, trials: NDArray[Any] | None) -> float | None:
    """The radius of "another trial showed it at the same place": 0 (the same state) where
    states are discrete, half a trial's typical step where they are continuous; ``None``
    (no test) without two trials, as only another trial can show the other action there."""
    if trials is None or np.unique(trials).size < 2:
        return None
    return 0.0 if discrete_states(X) else coincident_radius(X, trials)


#: Level at which a confirmation refuses a pair the local test found inseparable: the burden of
#: proof is on the rule, so a real choice is refused only on strong evidence (a sharp rule's
#: p-values are far smaller).
_CONFIRM_ALPHA = 0.01


class InseparableOptions(EvidenceFinder):
    """Option classes where the demonstrations are not separable (:mod:`choicelfd.separability`).

    A point belongs to an option region when a leave-one-out nearest-neighbour classifier over
    its ``k`` nearest demonstrations agrees with their labels no better than chance.

    Parameters
    ----------
    k : int, default=12
        Neighbourhood size of the test.
    alpha : float, default=0.05
        Level of the test: a neighbourhood whose agreement beats chance with p-value at most
        ``alpha`` is separable.
    throughout : float or None, default=0.5
        An option keeps an action only if it occurs among the nearest demonstrations of at
        least this share of its points; ``None`` keeps every action.
    ring : bool, default=True
        Add once the conflicting points at the region's rim that carry one of its actions.
    absorb : bool, default=True
        Points the classifier misclassifies join an inseparable region they touch.
    split : bool, default=True
        A point stays in an option only while its conflict is the option's own; the rest of
        the region is grouped and tested again (:func:`~choicelfd.separability.split_region`).
    scale : float, default=1.5
        Linking radius (for the ring) in mean nearest-neighbour distances.
    reach : float, default=3.0
        Only demonstrations within ``reach`` linking radii count as a point's neighbours, so
        that in sparse data a neighbourhood stays local.
    passes : int, default=1
        Passes per fit, as in :class:`Algorithm1Options`.
    min_size : int, default=3
        An option class needs *more than* this many points.
    confirm : {"forest", "coincide", "both"} or None, default="both"
        What else each pair of an option's actions must show
        (:func:`~choicelfd.choice_regions.confirm_pairs`; a pair is refused at level 0.01, so
        that a choice the local test found falls only to strong evidence). ``"forest"``: a
        10-tree random forest's out-of-bag predictions
        (:func:`~choicelfd.choice_regions.out_of_bag_votes`) name a point's action no more often
        than the majority share (else a rule decides there, not the teacher's choice).
        ``"coincide"``: when the fit is given two trials or more (``groups``, as the learner
        passes them), more than ``min_size`` of its points have the other action shown by
        another trial at the same place: the same state where the states are discrete
        (:func:`~choicelfd.classifiers.select.discrete_states`: a grid, one-hot codes), else within
        half a trial's typical step (:func:`~choicelfd.choice_regions.coincident_radius`).
        ``"both"``: both. ``None``: the local test alone.
    corrections : bool, default=True
        When the fit says which action each demonstration corrected (``corrects``, as the
        learner passes it), a pair is also refused where the teacher corrected one of its
        actions into the other on more than ``min_size`` of its points: a teacher who rejects
        an action in a state says it is not right there, which is what an option class claims
        it is. A teacher who accepts every right action (a lenient one) corrects neither
        action of a real choice.
    refute : bool, default=True
        A correction refutes the action it rejected at its place (within the policy's
        same-place radius, ``place_radius_``): the policy never offers that action there,
        whatever option class the state falls in. One correction is enough.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **EvidenceFinder._parameter_constraints,
        "confirm": [StrOptions(set(_CONFIRM) - {None}), None],
        "throughout": [Number(Real, 0, 1, closed="both"), None],
        "ring": ["boolean"],
        "absorb": ["boolean"],
        "split": ["boolean"],
        "reach": [Number(Real, 0, None, closed="neither")],
    }

    def __init__(
        self,
        k: int = 12,
        alpha: float = 0.05,
        throughout: float | None = 0.5,
        *,
        ring: bool = True,
        absorb: bool = True,
        split: bool = True,
        scale: float = 1.5,
        reach: float = 3.0,
        passes: int = 1,
        min_size: int = 3,
        confirm: str | None = "both",
        corrections: bool = True,
        refute: bool = True,
    ) -> None:
        self.k = k
        self.alpha = alpha
        self.throughout = throughout
        self.ring = ring
        self.absorb = absorb
        self.split = split
        self.scale = scale
        self.reach = reach
        self.passes = passes
        self.min_size = min_size
        self.confirm = confirm
        self.corrections = corrections
        self.refute = refute

    def neighbours(self) -> int:
        return int(self.k)

    def prepare(
        self, X: Points, codes: Codes, *, seed: int | None = 0, cache: FitCache | None = None
    ) -> None:
        """Grow the confirmation's out-of-bag forest in a thread beside the option-free fit.

        Only with a cache whose last fit read the forest (a retrain that will most likely
        read it again) and from ``_PREFETCH_FROM`` point-features: scikit-learn grows a tree
        without the GIL, so the forest and the mixtures' EM share the machine's cores. The
        votes are the same (:func:`~choicelfd.choice_regions.out_of_bag_votes` of the same
        arguments); a fit that finds no candidate leaves them unread.
        """
        if cache is None:
            return
        wanted, cache.read_votes = cache.read_votes, False
        if not wanted or X.size < _PREFETCH_FROM or "forest" not in _CONFIRM[self.confirm]:
            return
        # A pool of its own each time (shut down at once: its thread ends with the forest),
        # so that a process forked from this one never inherits a pool whose thread it lacks;
        # the forest runs in this context (a new thread would start from a fresh one).
        pool = ThreadPoolExecutor(1, thread_name_prefix="choicelfd-forest")
        try:
            context = contextvars.copy_context()
            future = pool.submit(context.run, out_of_bag_votes, X, codes, seed=seed)
        finally:
            pool.shutdown(wait=False)
        cache.pending_votes = (X, codes, seed, future)

    def _one_pass(self, fit_data: FitData) -> OnePass:
        X, codes, radius, cache = fit_data.X, fit_data.codes, fit_data.radius, fit_data.cache
        seed, trials = fit_data.seed, fit_data.trials
        corrects = fit_data.corrects if self.corrections else None
        # The neighbourhoods of the last retrain's demonstrations, updated for this one's, read
        # from the cache's nearest-neighbour table when the policy keeps one for this k.
        reach = self.reach * radius
        previous = None if cache is None else cache.geometry
        table = None if cache is None else cache.neighbours
        geometry = neighbour_geometry(X, self.k, reach, previous, table=table)
        if cache is not None:
            cache.geometry = geometry
        separability = local_separability(X, codes, self.k, reach, geometry=geometry)
        # The regions' splits, found again where a region reads what it read last retrain.
        split_memo = SplitMemo(None if cache is None else cache.split_memo)
        if cache is not None:
            cache.split_memo = split_memo
        # The evidence the confirmation reads depends on the fit's data only: gathered once,
        # at the first pass that finds candidates, for every pass.
        gathered: list[tuple[NDArray[np.float64] | None, float | None]] = []

        def confirmed(groups: Groups) -> Groups:
            if (self.confirm is None and corrects is None) or not groups:
                return groups
            if not gathered:
                evidence = _CONFIRM[self.confirm]
                gathered.append(
                    (
                        _votes(X, codes, seed, cache) if "forest" in evidence else None,
                        _same_place(X, trials) if "coincide" in evidence else None,
                    )
                )
            votes, same_place = gathered[0]
            return confirm_pairs(
                X,
                codes,
                groups,
                votes=votes,
                core=separability.mixed,
                trials=trials,
                radius=same_place,
                corrects=corrects,
                alpha=_CONFIRM_ALPHA,
                min_size=self.min_size,
            )

        def one_pass(earlier: NDArray[np.bool_], fit: LabelFit) -> Groups:
            return confirmed(
                inseparable_groups(
                    X,
                    codes,
                    separability,
                    alpha=float(self.alpha),
                    radius=radius,
                    ring=self.ring,
                    throughout=self.throughout,
                    min_size=self.min_size,
                    extra=earlier,
                    absorb=fit.misclassified if self.absorb else None,
                    split=bool(self.split),
                    split_memo=split_memo,
                )
            )

        return one_pass


#: Point-features (demonstrations x features) from which InseparableOptions.prepare grows the
#: forest beside the option-free fit (below, a thread costs more than the forest).
_PREFETCH_FROM = 8192


def _votes(X: Points, codes: Codes, seed: int | None, cache: FitCache | None) -> NDArray:
    """The out-of-bag votes of ``X``, ``codes``: the ones ``prepare`` started for these very
    arrays, else computed here."""
    if cache is None:
        return out_of_bag_votes(X, codes, seed=seed)
    cache.read_votes = True
    pending, cache.pending_votes = cache.pending_votes, None
    if pending is not None:
        px, pcodes, pseed, future = pending
        if px is X and pcodes is codes and pseed == seed:
            return future.result()
    return out_of_bag_votes(X, codes, seed=seed)
