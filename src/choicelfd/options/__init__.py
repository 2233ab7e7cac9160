"""Option classes: the choice between equivalent actions, learned from conflicting demonstrations.

Paper, section V, Algorithm 1::

    M <- PointsInLowConfidenceRegion(D)
    d <- MeanNearestNeighborDist(D)            (scaled by 1.5)
    C <- ConnectedComponents(M, d)
    for c in C:
        A <- ActionClasses(c)
        if Size(c) > 3 and Size(A) > 1: CreateClass(D, c, Option-A)
    UpdateClassifier(D); ResetClass(D)

An *option finder* runs this at every fit of :class:`~choicelfd.ConfidencePolicy`:
:class:`Algorithm1Options` is the paper's algorithm (with its ablation switches), and
:class:`InseparableOptions` the library's own method, which tests the paper's definition ("cannot
be separated") directly (:mod:`choicelfd.separability`). Labels are frozensets of actions: an
action label is a set of one, an option class ``O-A`` is the set ``A``.
"""

from __future__ import annotations

from choicelfd.options.algorithm1 import (
    Algorithm1Options,
    conflict_mask,
    find_option_groups,
    grow_groups,
    radius_components,
)
from choicelfd.options.choice_options import ChoiceOptions
from choicelfd.options.classes import (
    OptionClass,
    action_name,
    action_shares,
    label_name,
    option_name,
    weighted_draw,
)
from choicelfd.options.finder import (
    EvidenceFinder,
    FitData,
    LabelFit,
    OptionFinder,
    fit_labels,
    relabel,
)
from choicelfd.options.inseparable import InseparableOptions

__all__ = [
    "Algorithm1Options",
    "ChoiceOptions",
    "EvidenceFinder",
    "FitData",
    "InseparableOptions",
    "LabelFit",
    "OptionClass",
    "OptionFinder",
    "action_name",
    "action_shares",
    "conflict_mask",
    "find_option_groups",
    "fit_labels",
    "grow_groups",
    "label_name",
    "option_name",
    "radius_components",
    "relabel",
    "weighted_draw",
]
