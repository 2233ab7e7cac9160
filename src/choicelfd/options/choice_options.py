"""An alternative option finder: option classes where a whole conflict region shows no gradient."""

from __future__ import annotations

from numbers import Integral
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from choicelfd._params import Number
from choicelfd.choice_regions import (
    choice_groups,
    confirm_pairs,
)
from choicelfd.options.finder import (
    EvidenceFinder,
    FitData,
    Groups,
    LabelFit,
    OnePass,
)
from choicelfd.options.inseparable import _CONFIRM_ALPHA, _same_place

__all__ = ["ChoiceOptions"]


class ChoiceOptions(EvidenceFinder):
    """Option classes where the teacher chose: conflicts without a gradient, shown across trials.

    An alternative to :class:`InseparableOptions` that tests a whole region for a gradient
    (:func:`~choicelfd.choice_regions.choice_groups`, then
    :func:`~choicelfd.choice_regions.confirm_pairs`); its measured trade-off is in the docs
    ("Honest confidence"):

    1. *Conflict points*: a point whose nearest demonstrations (the ``k // 3`` nearest, within
       ``2 * scale`` mean nearest-neighbour distances) hold another action.
    2. *Regions*: connected components of the conflict points through those neighbours.
    3. *Pairs*: two actions of a region are a choice when there are enough of their points to
       have seen a rule (the majority share to the power of their number at most ``alpha``:
       otherwise the robot keeps asking, which brings the data that decide) and a logistic
       regression finds no gradient of their shares across their conflict (a rule's boundary
       blurred by noise has one; a likelihood-ratio test at level ``alpha``).
    4. *Evidence of the teacher's choice*: with ``coincide``, when the fit is given two trials
       or more, more than ``min_size`` of a pair's points have the other action shown at the
       same place by another trial (the same state where states are discrete, else within half
       a trial's typical step). With ``corrections``, a pair is refused where the teacher
       corrected one of its actions into the other on more than ``min_size`` of its points.
       With ``refute``, a correction refutes the action it rejected at its place: the policy
       never offers it there (:meth:`refutes`).
    5. Every maximal set of pairwise chosen actions is an option class over the region's points
       of those actions.

    Parameters
    ----------
    k : int, default=12
        Neighbourhood size; the conflict test reads the ``k // 3`` nearest.
    alpha : float, default=0.05
        Level of the gradient test and of the enough-points rule.
    degree : {1, 2}, default=1
        The gradient test's logistic regression: linear, or with the quadratic terms.
    scale : float, default=1.5
        Neighbours farther than ``2 * scale`` mean nearest-neighbour distances do not count.
    passes : int, default=1
    min_size : int, default=3
        An option class needs *more than* this many points.
    coincide : bool, default=True
        Ask that each pair be shown at the same place by two trials (step 4).
    local_pairs : bool, default=True
        Test each pair on its own conflict only (the points of one with the other among their
        nearest demonstrations), so that one region with two conflicts (F or L on one side, F or
        R on the other) becomes two options instead of none.
    corrections : bool, default=True
        Read the teacher's corrections as evidence against a pair (step 4).
    refute : bool, default=True
        A correction refutes the action it rejected at its place: the policy never offers it
        there (step 4).
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **EvidenceFinder._parameter_constraints,
        "degree": [Number(Integral, 1, 2, closed="both")],
        "coincide": ["boolean"],
        "local_pairs": ["boolean"],
    }

    def __init__(
        self,
        k: int = 12,
        alpha: float = 0.05,
        *,
        degree: int = 1,
        scale: float = 1.5,
        passes: int = 1,
        min_size: int = 3,
        coincide: bool = True,
        local_pairs: bool = True,
        corrections: bool = True,
        refute: bool = True,
    ) -> None:
        self.corrections = corrections
        self.refute = refute
        self.k = k
        self.alpha = alpha
        self.degree = degree
        self.scale = scale
        self.passes = passes
        self.min_size = min_size
        self.coincide = coincide
        self.local_pairs = local_pairs

    def _one_pass(self, fit_data: FitData) -> OnePass:
        X, codes, trials = fit_data.X, fit_data.codes, fit_data.trials
        corrects = fit_data.corrects if self.corrections else None
        same = _same_place(X, trials) if self.coincide else None
        groups = choice_groups(
            X,
            codes,
            k=self.k,
            alpha=float(self.alpha),
            degree=int(self.degree),
            min_size=self.min_size,
            link_scale=self.scale * 2,
            local_pairs=self.local_pairs,
        )
        if groups and (same is not None or corrects is not None):
            groups = confirm_pairs(
                X,
                codes,
                groups,
                trials=trials,
                radius=same,
                corrects=corrects,
                alpha=_CONFIRM_ALPHA,
                min_size=self.min_size,
            )

        def one_pass(earlier: NDArray[np.bool_], fit: LabelFit) -> Groups:
            return groups

        return one_pass
