"""Commitment: once the robot has chosen a side, it keeps to it (paper, section III).

A commitment rule says how an option class honours the action a trial is committed to: the last
action taken that *binds* (one of the rule's ``actions``; all when ``None``). In the obstacle
domain only the sidesteps should bind: committing to Forward in front of the post walks into it.

- :class:`Keep`: keep the committed action while the option offers it (ALGORITHM.md, section 4).
- :class:`NoReverse`: never take another binding action, draw freely among the rest (having
  sidestepped left, walk on or keep left, never turn right).
- :class:`Hold`: keep the committed action while the option offers another binding one, and
  elsewhere draw as :class:`NoReverse` does.

``commitment=None`` on the policy draws anew at every step. :class:`Episode` runs a policy
through one episode and carries its commitment from step to step.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator

from choicelfd._params import ParamNamesOnce
from choicelfd.decision import Decision

__all__ = ["CommitmentRule", "Decider", "Episode", "Hold", "Keep", "NoReverse"]


class CommitmentRule(ParamNamesOnce, BaseEstimator):
    """How an option class honours the trial's commitment; subclasses say how.

    Parameters
    ----------
    actions : iterable or None, default=None
        The actions that bind a commitment; ``None`` means all.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "actions": ["array-like", None],
    }

    def __init__(self, actions: Iterable[Hashable] | None = None) -> None:
        self.actions = actions

    def binds(self, action: Hashable) -> bool:
        """Whether taking ``action`` commits the trial to it."""
        return self.actions is None or action in frozenset(self.actions)

    def next(self, commitment: Hashable | None, action: Hashable) -> Hashable | None:
        """The commitment after taking ``action``: ``action`` if it binds, else unchanged.

        Examples
        --------
        >>> rule = NoReverse(actions={"L", "R"})
        >>> rule.next(None, "F"), rule.next(None, "L"), rule.next("L", "F")
        (None, 'L', 'L')
        """
        return action if self.binds(action) else commitment

    def honour(
        self, committed: Hashable | None, choices: frozenset[Hashable]
    ) -> tuple[Hashable | None, set[Hashable] | None]:
        """``(action to keep, actions to draw among)``; ``(None, None)`` draws freely."""
        if committed is None or not self.binds(committed):
            return None, None
        rivals = any(a != committed and self.binds(a) for a in choices)
        return self._honour(committed, choices, rivals)

    def _honour(
        self, committed: Hashable, choices: frozenset[Hashable], rivals: bool
    ) -> tuple[Hashable | None, set[Hashable] | None]:
        raise NotImplementedError

    def _unreversed(self, committed: Hashable, choices: frozenset[Hashable]) -> set[Hashable]:
        return {a for a in choices if a == committed or not self.binds(a)}


class Keep(CommitmentRule):
    """Keep the committed action while the option offers it."""

    def _honour(
        self, committed: Hashable, choices: frozenset[Hashable], rivals: bool
    ) -> tuple[Hashable | None, set[Hashable] | None]:
        return (committed, None) if committed in choices else (None, None)


class NoReverse(CommitmentRule):
    """Never take another binding action while committed; draw freely among the rest."""

    def _honour(
        self, committed: Hashable, choices: frozenset[Hashable], rivals: bool
    ) -> tuple[Hashable | None, set[Hashable] | None]:
        return (None, self._unreversed(committed, choices)) if rivals else (None, None)


class Hold(CommitmentRule):
    """Keep the committed action where the option offers another binding one, else no-reverse."""

    def _honour(
        self, committed: Hashable, choices: frozenset[Hashable], rivals: bool
    ) -> tuple[Hashable | None, set[Hashable] | None]:
        if not rivals:
            return None, None
        if committed in choices:
            return committed, None
        return None, self._unreversed(committed, choices)


class Decider(Protocol):
    """What an :class:`Episode` runs: a fitted :class:`~choicelfd.ConfidencePolicy`."""

    def decide(
        self,
        state: ArrayLike,
        *,
        commitment: Hashable | None = None,
        rng: np.random.Generator | None = None,
    ) -> Decision: ...

    def next_commitment(self, commitment: Hashable | None, action: Hashable) -> Hashable | None: ...


class Episode:
    """A policy run through one episode (a trial), carrying its commitment.

    Parameters
    ----------
    policy : ConfidencePolicy
        The policy that decides; a learner swaps in each retrained one (``episode.policy = ...``).
    rng : numpy.random.Generator, optional
        Source of the choices among an option's actions; the policy's own when ``None``.

    Attributes
    ----------
    commitment : hashable or None
        The action this episode is committed to (see :meth:`executed`); ``None`` at the start.

    Examples
    --------
    >>> import numpy as np
    >>> from choicelfd import ConfidencePolicy
    >>> policy = ConfidencePolicy(random_state=0).fit([[0.0], [1.0]], ["F", "L"])
    >>> episode = Episode(policy)
    >>> action = episode.decide([0.1]).action
    >>> episode.executed(action)
    >>> episode.commitment
    'F'
    """

    def __init__(self, policy: Decider, rng: np.random.Generator | None = None) -> None:
        self.policy = policy
        self.rng = rng
        self.commitment: Hashable | None = None

    def decide(self, state: ArrayLike) -> Decision:
        """The policy's decision for ``state``, honouring the episode's commitment."""
        return self.policy.decide(state, commitment=self.commitment, rng=self.rng)

    def executed(self, action: Hashable) -> None:
        """Record the action the robot took, which may commit the episode to it."""
        self.commitment = self.policy.next_commitment(self.commitment, action)

    def reset(self) -> None:
        """Start a new episode: no commitment."""
        self.commitment = None
