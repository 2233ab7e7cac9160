"""Which action the robot takes among equivalent ones, and what it does in a novel state.

Inside an option class any of its actions may be taken; a *choice rule* says with which weights
(paper, section V: "more frequently demonstrated actions are more likely to be selected"):

- :class:`ClassShares`: each action's share of the option class's demonstrated points (the
  paper's rule);
- :class:`NeighbourShares`: the actions of the nearest demonstrations, each weighted by a
  Gaussian kernel of its distance (a Nadaraya-Watson estimate of the teacher's choice where the
  robot is);
- :class:`LocalPosterior`: the option-free classifier's posterior at the robot's state.

A rule gives the weights (:meth:`ChoiceRule.weights`) and draws once from them
(:meth:`ChoiceRule.draw`, through :func:`~choicelfd.options.weighted_draw`, the package's one
weighted draw).

A *novel-state rule* says what the robot does far from every demonstration (where it asks when a
teacher is there and acts alone when none is): :class:`ClassifierAction` takes the acting
classifier's label, :class:`NearestDemonstrations` the actions of the nearest demonstrations.

Rules see the fitted policy through a :class:`PolicyView`: its demonstrations' neighbourhood, the
option-free classifier's posterior and the actions, nothing more.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator

from choicelfd._params import Number, ParamNamesOnce
from choicelfd.accel.neighbours import NearestIndex, NearestQuery
from choicelfd.classifiers.adapter import label_posterior
from choicelfd.options import OptionClass, label_name, weighted_draw

Vec = NDArray[np.float64]
Query = NearestQuery | None
Weights = Mapping[Hashable, float]

__all__ = [
    "ChoiceRule",
    "ClassShares",
    "ClassifierAction",
    "ClassifierPosterior",
    "LocalPosterior",
    "NearestDemonstrations",
    "NeighbourShares",
    "Neighbourhood",
    "NovelStateRule",
    "PolicyView",
]


@dataclass(frozen=True, eq=False)
class Neighbourhood:
    """The demonstrations as the neighbour rules see them.

    Attributes
    ----------
    index : NearestIndex
        Over the demonstrated states (:class:`~choicelfd.accel.neighbours.NearestIndex`).
    codes : ndarray of int
        Each demonstration's action, as an index into ``actions``.
    actions : sequence
        The demonstrated actions (the policy's ``classes_``).
    spacing : float
        The mean nearest-neighbour distance, the kernel's bandwidth.
    code_of : mapping
        The index of each action in ``actions``.
    """

    index: NearestIndex
    codes: NDArray[np.intp]
    actions: Sequence[Hashable]
    spacing: float
    code_of: Mapping[Hashable, int]

    def shares(self, x: Vec, k: int, query: Query = None) -> NDArray[np.float64]:
        """Kernel-weighted share of each action among the ``k`` nearest demonstrations to ``x``.

        The weights are taken relative to the nearest demonstration's, so they stay finite
        however far ``x`` lies. ``query``, decide()'s nearest-demonstration query of ``x`` for
        the novelty test (:meth:`~choicelfd.novelty.NoveltyTest.query`), gives the same
        neighbours from the same search, so there is no second one.
        """
        k = min(int(k), self.codes.size)
        dist, idx = (query if query is not None else self.index.query(x, k)).nearest(k)
        sq = dist**2
        h2 = self.spacing**2 if self.spacing > 0 else 1.0
        w = np.exp((sq.min() - sq) / (2.0 * h2))
        sums = np.bincount(self.codes[idx], weights=w, minlength=len(self.actions))
        return sums / sums.sum()

    @property
    def states(self) -> NDArray[np.float64]:
        """The demonstrated states, as the policy sees them (scaled)."""
        return self.index.X_


@dataclass(frozen=True, eq=False)
class PolicyView:
    """What a fitted policy shows its choice and novel-state rules.

    Attributes
    ----------
    neighbourhood : Neighbourhood
        The demonstrations, for rules that weigh the nearest ones.
    posterior : callable
        ``posterior(x)``: the option-free classifier's probability of each action at the state
        ``x`` (shape ``(n_features,)``), a mapping of action to probability.
    classes : sequence
        The demonstrated actions, in the policy's order (``classes_``).
    action_names : mapping or None
        How to write actions (``fit(action_names=)``).
    """

    neighbourhood: Neighbourhood
    posterior: Callable[[Vec], Weights]
    classes: Sequence[Hashable]
    action_names: Mapping[Hashable, str] | None = None


class ClassifierPosterior:
    """A fitted classifier's posterior at one state, by action (``PolicyView.posterior``):
    ``classifier`` fitted on action codes, indices into ``classes``."""

    def __init__(self, classifier: Any, classes: Sequence[Hashable]) -> None:
        self.classifier, self.classes = classifier, list(classes)

    def __call__(self, x: NDArray[np.float64]) -> dict[Hashable, float]:
        proba = label_posterior(self.classifier, x[None, :])[0]
        codes = self.classifier.classes_
        return {self.classes[int(c)]: float(p) for c, p in zip(codes, proba, strict=True)}


def _normalised(option: OptionClass, w: dict[Hashable, float]) -> Weights:
    """``w`` over its sum; the option's own weights where nothing weighs in."""
    total = sum(w.values())
    if not total > 0:
        return option.weights
    return {a: v / total for a, v in w.items()}


class ChoiceRule(ParamNamesOnce, BaseEstimator):
    """How the action is chosen among an option class's actions; subclasses say with which
    weights (:meth:`weights`)."""

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {}

    def weights(self, view: PolicyView, option: OptionClass, x: Vec, query: Query) -> Weights:
        """The probability of each of ``option``'s actions at the state ``x`` (shape
        ``(n_features,)``). ``query``, when decide() has one, holds ``x``'s nearest
        demonstrations (:class:`~choicelfd.accel.neighbours.NearestQuery`)."""
        raise NotImplementedError

    def draw(
        self,
        view: PolicyView,
        option: OptionClass,
        x: Vec,
        query: Query,
        rng: np.random.Generator,
        among: frozenset[Hashable] | set[Hashable] | None = None,
    ) -> Hashable:
        """One action of ``option`` at ``x``, drawn by :meth:`weights` (restricted to ``among``
        when given, as :func:`~choicelfd.options.weighted_draw` restricts)."""
        return weighted_draw(rng, self.weights(view, option, x, query), among)

    def neighbours(self) -> int:
        """How many nearest demonstrations the rule reads at a state (0: none); decide() fetches
        them with the novelty test's query."""
        return 0


class ClassShares(ChoiceRule):
    """By each action's share of the option class's demonstrated points (paper, section V)."""

    def weights(self, view: PolicyView, option: OptionClass, x: Vec, query: Query) -> Weights:
        return option.weights


class NeighbourShares(ChoiceRule):
    """By the actions of the ``k`` nearest demonstrations, kernel-weighted by their distance.

    Where none of the option's actions is among them, the class-wide shares.

    Parameters
    ----------
    k : int, default=12
        How many nearest demonstrations weigh in.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "k": [Number(Integral, 1, None, closed="left")],
    }

    def __init__(self, k: int = 12) -> None:
        self.k = k

    def neighbours(self) -> int:
        return int(self.k)

    def weights(self, view: PolicyView, option: OptionClass, x: Vec, query: Query) -> Weights:
        near = view.neighbourhood
        share = near.shares(x, self.k, query)
        return _normalised(option, {a: float(share[near.code_of[a]]) for a in option.weights})


class LocalPosterior(ChoiceRule):
    """By the option-free classifier's posterior of each action at the robot's state."""

    def weights(self, view: PolicyView, option: OptionClass, x: Vec, query: Query) -> Weights:
        post = view.posterior(x)
        return _normalised(option, {a: post.get(a, 0.0) for a in option.weights})


class NovelStateRule(ParamNamesOnce, BaseEstimator):
    """What the robot does in a novel state (far from every demonstration)."""

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {}

    def keeps_options(self) -> bool:
        """Whether an option class of the acting classifier also governs novel states."""
        return True

    def choices(self, view: PolicyView, x: Vec, query: Query) -> OptionClass | None:
        """The actions to choose among at the novel state ``x``; ``None``: the classifier's."""
        return None

    def neighbours(self) -> int:
        """How many nearest demonstrations the rule reads at a state (0: none)."""
        return 0


class ClassifierAction(NovelStateRule):
    """The acting classifier's label, as near the data.

    Parameters
    ----------
    options_in_novel_states : bool, default=True
        Whether an option class also governs novel states. ``False``: an option class holds
        only where there are data; in a novel state the robot takes the option-free
        classifier's action.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "options_in_novel_states": ["boolean"],
    }

    def __init__(self, options_in_novel_states: bool = True) -> None:
        self.options_in_novel_states = options_in_novel_states

    def keeps_options(self) -> bool:
        return bool(self.options_in_novel_states)


class NearestDemonstrations(NovelStateRule):
    """The actions of the nearest demonstrations, kernel-weighted as :class:`NeighbourShares`.

    The commitment is honoured as in an option class. It changes only the unsupervised action:
    the robot still asks.

    Parameters
    ----------
    k : int, default=12
        How many nearest demonstrations weigh in.
    min_share : float, default=0.01
        An action with a smaller share (demonstrated only beyond the nearest ones) is left out.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "k": [Number(Integral, 1, None, closed="left")],
        "min_share": [Number(Real, 0, 1, closed="left")],
    }

    def __init__(self, k: int = 12, min_share: float = 0.01) -> None:
        self.k = k
        self.min_share = min_share

    def neighbours(self) -> int:
        return int(self.k)

    def choices(self, view: PolicyView, x: Vec, query: Query) -> OptionClass:
        share = view.neighbourhood.shares(x, self.k, query)
        keep = np.flatnonzero(share >= self.min_share)
        acts = [view.classes[int(i)] for i in keep]
        weights = MappingProxyType(dict(zip(acts, share[keep] / share[keep].sum(), strict=True)))
        name = label_name(frozenset(acts), list(view.classes), view.action_names)
        return OptionClass(frozenset(acts), np.empty(0, dtype=np.intp), weights, name)
