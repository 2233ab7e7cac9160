"""Option classes and how they are named and drawn from: an option class ``O-A`` is the set
``A`` of actions the robot may choose among, each drawn by its share of the demonstrations.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "OptionClass",
    "action_name",
    "action_shares",
    "label_name",
    "option_name",
    "weighted_draw",
]


def action_name(action: Hashable, names: Mapping[Hashable, str] | None = None) -> str:
    """An action as text: its name in ``names``, an enum member's ``name``, or ``str``."""
    if names is not None and action in names:
        return str(names[action])
    return str(getattr(action, "name", action))


def option_name(
    actions: Iterable[Hashable],
    order: Sequence[Hashable] | None = None,
    names: Mapping[Hashable, str] | None = None,
) -> str:
    """The paper's name of an option class: ``O-`` and its actions, e.g. ``O-FL``.

    Actions are written by :func:`action_name` (their name in ``names``, an ``enum`` member's
    ``name``, or ``str``), in ``order`` when given; single-character names are joined directly
    (``O-FLR``), longer ones with ``|`` (``O-DOWN|RIGHT``), and actions without a name that are
    not strings in braces (``O-{1,2}``).
    """
    acts = list(actions)
    if order is not None:
        rank = {a: i for i, a in enumerate(order)}
        acts.sort(key=lambda a: rank.get(a, len(rank)))
    texts = [action_name(a, names) for a in acts]
    named = names if names is not None else {}
    if not all(a in named or isinstance(getattr(a, "name", a), str) for a in acts):
        return "O-{" + ",".join(texts) + "}"
    sep = "" if all(len(n) == 1 for n in texts) else "|"
    return "O-" + sep.join(texts)


def label_name(
    label: frozenset[Hashable],
    order: Sequence[Hashable],
    names: Mapping[Hashable, str] | None = None,
) -> str:
    """The name of a policy label: its action's for a set of one, else :func:`option_name`."""
    if len(label) == 1:
        return action_name(next(iter(label)), names)
    return option_name(label, order, names)


def weighted_draw(
    rng: np.random.Generator,
    weights: Mapping[Hashable, float],
    among: frozenset[Hashable] | set[Hashable] | None = None,
) -> Hashable:
    """One action of ``weights``, drawn with probability proportional to its weight.

    The one weighted draw of the package: every choice among an option's actions goes through
    it, with one ``rng.random()`` a draw. ``among`` restricts the draw to some of the actions
    (their weights renormalised, or equal when none of them has any); when it leaves none, all
    are drawn from.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> draws = [weighted_draw(rng, {"L": 0.75, "R": 0.25}) for _ in range(1000)]
    >>> 0.7 < draws.count("L") / 1000 < 0.8
    True
    >>> weighted_draw(rng, {"L": 0.75, "R": 0.25}, among={"R"})
    'R'
    """
    acts = list(weights)
    if among is not None and any(a in among for a in acts):
        acts = [a for a in acts if a in among]
    p = [float(weights[a]) for a in acts]
    total = sum(p)
    if not total > 0:
        p, total = [1.0] * len(acts), float(len(acts))
    cdf, run = [], 0.0
    for w in p:
        run += w / total
        cdf.append(run)
    u = rng.random()
    last = cdf[-1]
    return acts[sum(c / last <= u for c in cdf)]


@dataclass(frozen=True, eq=False)
class OptionClass:
    """A region where several actions were demonstrated and any of them may be taken.

    Attributes
    ----------
    actions : frozenset
        The actions among which the robot chooses (``A`` of ``O-A``).
    indices : ndarray of int
        The training points relabelled into this class (read-only).
    weights : Mapping
        Probability of choosing each action: its share of the class's demonstrated points
        (paper, section V: "more frequently demonstrated actions are more likely to be selected").
    name : str
        ``O-`` followed by the actions, e.g. ``O-LR``.
    """

    actions: frozenset[Hashable]
    indices: NDArray[np.intp]
    weights: Mapping[Hashable, float]
    name: str

    @classmethod
    def from_points(
        cls,
        indices: ArrayLike,
        point_actions: Sequence[Hashable] | NDArray,
        order: Sequence[Hashable] | None = None,
        names: Mapping[Hashable, str] | None = None,
    ) -> OptionClass:
        """Build the class of the points ``indices``, whose demonstrated actions are given
        (named as :func:`option_name` names them)."""
        idx = np.array(sorted(np.asarray(indices, dtype=np.intp).tolist()), dtype=np.intp)
        idx.setflags(write=False)
        acts = [point_actions[i] for i in idx]
        counts: dict[Hashable, int] = {}
        for a in acts:
            counts[a] = counts.get(a, 0) + 1
        if order is not None:
            rank = {a: i for i, a in enumerate(order)}
            counts = dict(sorted(counts.items(), key=lambda kv: rank.get(kv[0], len(rank))))
        total = sum(counts.values())
        weights = MappingProxyType({a: c / total for a, c in counts.items()})
        return cls(frozenset(counts), idx, weights, option_name(counts, order, names))

    def choose(
        self,
        rng: np.random.Generator,
        among: frozenset[Hashable] | set[Hashable] | None = None,
    ) -> Hashable:
        """Draw one action, with probability proportional to how often it was demonstrated
        (:func:`weighted_draw` of :attr:`weights`, restricted to ``among`` when given)."""
        return weighted_draw(rng, self.weights, among)

    def __reduce__(self) -> tuple[Any, ...]:
        # A mappingproxy does not pickle: the weights travel as a dict and are wrapped again, so
        # fitted policies pickle, deepcopy and joblib-dump.
        proxy = isinstance(self.weights, MappingProxyType)
        writeable = bool(self.indices.flags.writeable)
        state = (self.actions, self.indices, writeable, dict(self.weights), self.name, proxy)
        return (_restore_option, state)

    def __repr__(self) -> str:
        w = ", ".join(f"{getattr(a, 'name', a)}: {p:.2f}" for a, p in self.weights.items())
        return f"OptionClass({self.name}, {len(self.indices)} points, weights={{{w}}})"


def _restore_option(
    actions: frozenset[Hashable],
    indices: NDArray[np.intp],
    writeable: bool,
    weights: dict[Hashable, float],
    name: str,
    proxy: bool,
) -> OptionClass:
    idx = np.array(indices, dtype=np.intp)
    idx.setflags(write=writeable)
    return OptionClass(actions, idx, MappingProxyType(weights) if proxy else weights, name)


def action_shares(
    labels: Sequence[frozenset[Hashable]],
    option_of_label: Mapping[int, OptionClass],
    actions: Sequence[Hashable],
) -> NDArray[np.float64]:
    """``(n_labels, n_actions)``: each label's probability spread over the actions.

    An action's label puts all of it on the action; an option class splits it by its choice
    weights (rows sum to 1).
    """
    code_of = {a: i for i, a in enumerate(actions)}
    spread = np.zeros((len(labels), len(actions)))
    for k, members in enumerate(labels):
        option = option_of_label.get(k)
        if option is None:
            spread[k, code_of[next(iter(members))]] = 1.0
        else:
            for a, w in option.weights.items():
                spread[k, code_of[a]] = w
            spread[k] /= spread[k].sum()
    return spread
