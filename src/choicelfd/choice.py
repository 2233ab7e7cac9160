"""Which action the robot takes among equivalent ones, and what it does in a novel state.

Inside an option class any of its actions may be taken; a *choice rule* says with which weights
(paper, section V: "more frequently demonstrated actions are more likely to be selected"):

- :class:`ClassShares`: each action's share of the option class's demonstrated points (the
  paper's rule);
- :class:`NeighbourShares`: the actions of the nearest demonstrations, each weighted by a
  Gaussian kernel of its distance (a Nadaraya-Watson estimate of the teacher's choice where the
  robot is);
- :class:`LocalPosterior`: the option-free classifier's posterior at the robot's state.

A *novel-state rule* says what the robot does far from every demonstration (where it asks when a
teacher is there and acts alone when none is): :class:`ClassifierAction` takes the acting
classifier's label, :class:`NearestDemonstrations` the actions of the nearest demonstrations.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator

from choicelfd._params import Number
from choicelfd.accel.neighbours import NearestIndex, NearestQuery
from choicelfd.classifiers.gmm import GMMClassifier
from choicelfd.options import OptionClass, draw_by_weights, label_name

if TYPE_CHECKING:
    from choicelfd.policy import ConfidencePolicy as Policy

Vec = NDArray[np.float64]
Pick = tuple[OptionClass, bool]
Query = NearestQuery | None

__all__ = [
    "ChoiceRule",
    "ClassShares",
    "ClassifierAction",
    "LocalPosterior",
    "NearestDemonstrations",
    "NeighbourShares",
    "Neighbourhood",
    "NovelStateRule",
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

    def shares(
        self, x: NDArray[np.float64], k: int, query: NearestQuery | None = None
    ) -> NDArray[np.float64]:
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


def _normalised(w: Sequence[float]) -> list[float] | None:
    """``w`` over its sum, or ``None`` where nothing weighs in."""
    total = sum(w)
    if not total > 0:
        return None
    return [v / total for v in w]


def _reweighted(option: OptionClass, w: dict[Hashable, float]) -> OptionClass | None:
    p = _normalised(list(w.values()))
    if p is None:
        return None
    return OptionClass(option.actions, option.indices, dict(zip(w, p, strict=True)), option.name)


class ChoiceRule(BaseEstimator):
    """How the action is chosen among an option class's actions; subclasses say how."""

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {}

    def option_at(self, policy: Policy, option: OptionClass, x: Vec, query: Query) -> Pick:
        """``option`` with the weights to draw with at state ``x`` (shape ``(1, n_features)``).

        The flag says whether they are the class-wide shares (``option``'s own weights).
        ``query``, when decide() has one, holds ``x``'s nearest demonstrations
        (:class:`~choicelfd.accel.neighbours.NearestQuery`).
        """
        raise NotImplementedError

    def neighbours(self) -> int:
        """How many nearest demonstrations the rule reads at a state (0: none); decide() fetches
        them with the novelty test's query."""
        return 0


class ClassShares(ChoiceRule):
    """By each action's share of the option class's demonstrated points (paper, section V)."""

    def option_at(self, policy: Policy, option: OptionClass, x: Vec, query: Query) -> Pick:
        return option, True


class NeighbourShares(ChoiceRule):
    """By the actions of the ``k`` nearest demonstrations, kernel-weighted by their distance.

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

    def option_at(self, policy: Policy, option: OptionClass, x: Vec, query: Query) -> Pick:
        near = policy.neighbourhood_
        share = near.shares(x[0], self.k, query)
        w = {a: float(share[near.code_of[a]]) for a in option.weights}
        return _reweighted(option, w) or option, False

    def draw_at(
        self,
        policy: Policy,
        actions: Sequence[Hashable],
        codes: Sequence[int],
        x: NDArray[np.float64],
        query: Query,
        rng: np.random.Generator,
    ) -> Hashable | None:
        """The action :meth:`option_at`'s class would draw at one state ``x`` (shape
        ``(n_features,)``), without building it: an option class's ``actions`` in the order of
        its weights and their ``codes`` in the neighbourhood's shares. ``None`` where no
        neighbour weighs in (the class-wide shares are drawn from then). The same action from
        the same stream as ``option_at(...)[0].choose(rng)`` (tested): 43-50 against 58-73 µs
        of a decision in an option class, measured with 1k and 10k demonstrations."""
        share = policy.neighbourhood_.shares(x, self.k, query).tolist()
        p = _normalised([share[c] for c in codes])
        if p is None:
            return None
        return draw_by_weights(actions, p, sum(p), rng)


class LocalPosterior(ChoiceRule):
    """By the option-free classifier's posterior of each action at the robot's state."""

    def option_at(self, policy: Policy, option: OptionClass, x: Vec, query: Query) -> Pick:
        clf = policy.base_classifier_
        if isinstance(clf, GMMClassifier):
            proba = clf.classify_codes(x)[0][0]
        else:
            proba = clf.predict_proba(x)[0]
        post = {policy.classes_[int(c)]: float(p) for c, p in zip(clf.classes_, proba, strict=True)}
        return _reweighted(option, {a: post.get(a, 0.0) for a in option.weights}) or option, False


class NovelStateRule(BaseEstimator):
    """What the robot does in a novel state (far from every demonstration)."""

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {}

    def keeps_options(self) -> bool:
        """Whether an option class of the acting classifier also governs novel states."""
        return True

    def choices(self, policy: Policy, x: Vec, query: Query) -> OptionClass | None:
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

    def choices(self, policy: Policy, x: Vec, query: Query) -> OptionClass:
        share = policy.neighbourhood_.shares(x, self.k, query)
        keep = np.flatnonzero(share >= self.min_share)
        acts = [policy.classes_[i] for i in keep]
        weights = MappingProxyType(dict(zip(acts, share[keep] / share[keep].sum(), strict=True)))
        name = label_name(
            frozenset(acts), list(policy.classes_), getattr(policy, "action_names_", None)
        )
        return OptionClass(frozenset(acts), np.empty(0, dtype=np.intp), weights, name)
