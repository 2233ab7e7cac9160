"""The oracle of valid actions in the obstacle domain: which actions a good teacher accepts where.

The oracle is a pure function of the robot's *true* position and of the side it has already
committed to (the direction of its first sidestep, see :func:`committed_side`). It encodes the
domain of the paper's section III and ALGORITHM.md section 7, region by region:

========================  =========================================================================
region                    valid actions
========================  =========================================================================
clear                     ``|y| >= SAFE_CLEARANCE``, or past the post: only F.
far                       ``x > AVOID_FAR`` (more than 1 m ahead): only F.
avoidance band            ``AVOID_NEAR <= x <= AVOID_FAR``: F, and the sidesteps still open (both
                          before committing, only the committed side after).
close, not committed      ``x < AVOID_NEAR``, in the post's way: L and R (the equivalent choice).
close, committed          only the committed side, plus F while a forward step still ends outside
                          the contact zone (``x - STEP >= CONTACT_X + FORWARD_MARGIN``).
========================  =========================================================================

A sidestep that would end inside the post is never valid. Should these rules leave nothing (a
robot that reversed its committed side and now stands beside the post), the oracle falls back to
the actions that do not collide, so the set is never empty.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from choicelfd.envs.domain import (
    AVOID_FAR,
    AVOID_NEAR,
    CLEARANCE,
    CONTACT_X,
    FORWARD_MARGIN,
    SAFE_CLEARANCE,
    STEP,
    WANDER_MARGIN,
    Action,
)

__all__ = ["collides", "committed_side", "tolerated_actions", "valid_actions"]

_ALL = frozenset(Action)
_SIDES = (Action.L, Action.R)


def _xy(state: Any) -> tuple[float, float]:
    try:
        arr = np.asarray(state, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"state must be a finite (x, y) pair in mm, got {state!r}") from None
    if arr.shape == (2,):
        x, y = arr.tolist()
        if math.isfinite(x) and math.isfinite(y):
            return x, y
    raise ValueError(f"state must be a finite (x, y) pair in mm, got {state!r} (shape {arr.shape})")


def _hits_post(x: float, y: float) -> bool:
    return abs(x) < CONTACT_X and abs(y) < CLEARANCE


def _check_side(side: Any) -> Action | None:
    if side is None:
        return None
    try:
        action = Action(side)
    except ValueError:
        action = None
    if action not in _SIDES:
        raise ValueError(f"side must be Action.L, Action.R or None, got {side!r}")
    return action


def collides(state: Any) -> bool:
    """Return whether the robot's body at true position ``state`` overlaps the post."""
    return _hits_post(*_xy(state))


def committed_side(actions: Iterable[Any]) -> Action | None:
    """Return the side a trajectory has committed to: the direction of its first sidestep.

    Parameters
    ----------
    actions : iterable of Action or int
        The actions executed so far, in order.

    Returns
    -------
    Action or None
        ``Action.L`` or ``Action.R``; ``None`` while the robot has only walked forward.
    """
    for a in actions:
        action = Action(a)
        if action in _SIDES:
            return action
    return None


def _after(x: float, y: float, action: Action) -> tuple[float, float]:
    if action is Action.F:
        return x - STEP, y
    return x, y + (STEP if action is Action.L else -STEP)


def valid_actions(state: Any, side: Any = None) -> frozenset[Action]:
    """Return the set of actions that are valid at true position ``state``.

    Parameters
    ----------
    state : array-like of shape (2,)
        The robot's true ``(x, y)`` relative to the post, in mm (see :mod:`choicelfd.envs.domain`).
    side : Action.L, Action.R or None, default None
        The side the robot has committed to (:func:`committed_side`), ``None`` before any sidestep.

    Returns
    -------
    frozenset of Action
        Never empty.

    Examples
    --------
    >>> from choicelfd.envs import Action, valid_actions
    >>> sorted(a.name for a in valid_actions((1400.0, 0.0)))
    ['F']
    >>> sorted(a.name for a in valid_actions((300.0, 0.0)))
    ['L', 'R']
    >>> sorted(a.name for a in valid_actions((300.0, 100.0), side=Action.L))
    ['F', 'L']
    """
    x, y = _xy(state)
    committed = _check_side(side)
    if abs(y) >= SAFE_CLEARANCE or x < -CONTACT_X or x > AVOID_FAR:
        return frozenset({Action.F})
    open_sides = {s for s in _SIDES if committed is None or s is committed}
    open_sides = {s for s in open_sides if not _hits_post(*_after(x, y, s))}
    if x >= AVOID_NEAR:
        valid = {Action.F} | open_sides
    elif committed is None:
        valid = open_sides
    else:
        room = x - STEP >= CONTACT_X + FORWARD_MARGIN
        valid = open_sides | ({Action.F} if room else set())
    if not valid:
        valid = {a for a in _ALL if not _hits_post(*_after(x, y, a))} or set(_ALL)
    return frozenset(valid)


def tolerated_actions(state: Any, valid: Any) -> frozenset[Action]:
    """Return the actions a lenient teacher lets pass at true position ``state``.

    The valid actions (``valid``, from :func:`valid_actions`), plus a sidestep *away* from the post
    once the robot is clear of it and not yet more than ``WANDER_MARGIN`` past the safe clearance.
    A lenient teacher corrects only real mistakes: towards a collision, reversing a committed
    side, forward too early, wandering far past clearance (ALGORITHM.md, section 7). The
    extra sidestep is not an equivalent choice (it is not in ``valid``, and OR does not count it);
    it is a harmless deviation not worth a correction.

    Examples
    --------
    >>> from choicelfd.envs import Action, tolerated_actions, valid_actions
    >>> state = (200.0, 260.0)  # clear on the left
    >>> sorted(a.name for a in tolerated_actions(state, valid_actions(state, Action.L)))
    ['F', 'L']
    >>> far = (200.0, 400.0)
    >>> sorted(a.name for a in tolerated_actions(far, valid_actions(far, Action.L)))
    ['F']
    """
    x, y = _xy(state)
    out = set(valid)
    if SAFE_CLEARANCE <= abs(y) < SAFE_CLEARANCE + WANDER_MARGIN and x >= -CONTACT_X:
        out.add(Action.L if y > 0 else Action.R)
    return frozenset(out)
