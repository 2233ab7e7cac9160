"""A simulated teacher for the obstacle domain that behaves like the paper's human teacher."""

from __future__ import annotations

import logging
from collections.abc import Hashable
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from choicelfd.envs.domain import (
    AVOID_FAR,
    AVOID_NEAR,
    CONTACT_X,
    IN_FRONT,
    SAFE_CLEARANCE,
    Action,
)
from choicelfd.envs.oracle import tolerated_actions, valid_actions

__all__ = ["STRICTNESS", "SimulatedTeacher"]

logger = logging.getLogger(__name__)

#: The accepted values of ``strictness``.
STRICTNESS: tuple[str, ...] = ("lenient", "strict")

# When the teacher's own plan is not valid (only after the robot reversed its side next to the
# post), it falls back to the first valid action in this order: away from the post first.
_FALLBACK = (Action.F, Action.L, Action.R)


def _as_side(value: Any, name: str) -> Action:
    try:
        action = Action(value)
    except ValueError:
        action = None
    if action not in (Action.L, Action.R):
        raise ValueError(f"{name} must be Action.L or Action.R, got {value!r}")
    return action


class SimulatedTeacher:
    """The paper's human teacher, simulated: walk forward, sidestep one way round the post, walk on.

    Each trial (each :meth:`reset`) the teacher draws the distance ahead of the post at which it
    will start avoiding, uniformly within the band of 0.5-1 m the paper names (section IV-C). It
    walks forward until the robot is that close, then sidesteps until the robot is clear of the
    post (``|y| >= SAFE_CLEARANCE``), then walks forward past it. When the robot is in front of the
    post (less than half a step off centre) the side is chosen at random; once the robot has
    sidestepped, the teacher keeps to that side (paper, section III).

    How it sees the true state
        Bound to an environment (``env=`` or :meth:`bind`), the teacher ignores the noisy state the
        learner passes in and reads the true position and committed side from
        ``env.unwrapped.true_state`` and ``env.unwrapped.committed_side``: the person watches the
        robot, not its sensor readings (section IV-C: "these demonstrations may still appear to be
        inconsistent to the robot"). Unbound, it takes the state it is given as the truth and
        remembers the sides it has itself demonstrated or accepted.

    Parameters
    ----------
    env : gymnasium.Env or None, default None
        An :class:`~choicelfd.envs.ObstacleAvoidanceEnv`, possibly wrapped.
    strictness : {"lenient", "strict"}, default "lenient"
        ``"lenient"`` corrects only real mistakes, actions the oracle calls invalid (towards the
        post, reversing the committed side, wandering sideways more than a step past clearance,
        avoiding while still far; see :func:`~choicelfd.envs.tolerated_actions`). ``"strict"``
        corrects every action that differs from its own plan, including a choice among equivalent
        actions (the other side, an early or late sidestep). Lenient is the
        default because it is what the paper's Corrective Demonstration is for, "indicates to the
        robot that the wrong action was selected" (section IV-B): a teacher who thinks left and
        right equally good does not overrule one with the other (measured:
        docs/reproduction.md).
    inconsistency : float in [0, 1], default 1.0
        How arbitrary the teacher's choices are. 1 is the paper's teacher: avoidance distance
        uniform over the whole 0.5-1 m band and a fair coin for the side. 0 is a perfectly
        consistent teacher (Fig. 3a): always the band's middle, 0.75 m, always ``preferred_side``.
        In between, the distance range shrinks around 0.75 m and the other side is taken with
        probability ``inconsistency / 2``.
    sensor_noise : float, default 0.0
        Standard deviation, in mm, of the teacher's own perception of the true position. 0: the
        teacher sees the truth.
    preferred_side : Action.L or Action.R, default Action.L
        The side a consistent teacher takes when the robot is in front of the post.
    seed : int, numpy Generator or None, default None
        Source of the teacher's randomness; :meth:`reset` may reseed it.
    """

    def __init__(
        self,
        env: Any = None,
        *,
        strictness: Literal["lenient", "strict"] = "lenient",
        inconsistency: float = 1.0,
        sensor_noise: float = 0.0,
        preferred_side: Action = Action.L,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        if strictness not in STRICTNESS:
            raise ValueError(f"strictness must be one of {STRICTNESS}, got {strictness!r}")
        for name, value, hi in (
            ("inconsistency", inconsistency, 1.0),
            ("sensor_noise", sensor_noise, np.inf),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
            if not 0.0 <= value <= hi or np.isnan(value):
                raise ValueError(f"{name} must be in [0, {hi}], got {value!r}")
        self.strictness = strictness
        self.inconsistency = float(inconsistency)
        self.sensor_noise = float(sensor_noise)
        self.preferred_side = _as_side(preferred_side, "preferred_side")
        self._rng = self._make_rng(seed)
        self._env: Any = None
        if env is not None:
            self.bind(env)
        self.avoid_distance = 0.0
        self._side: Action | None = None
        self._intended: Action | None = None
        self.reset()

    @staticmethod
    def _make_rng(seed: Any) -> np.random.Generator:
        if isinstance(seed, np.random.Generator):
            return seed
        if seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)):
            return np.random.default_rng(seed)
        raise TypeError(f"seed must be an int, a numpy Generator or None, got {seed!r}")

    # -- setup -----------------------------------------------------------------------------------

    def bind(self, env: Any) -> SimulatedTeacher:
        """Watch ``env``: read the true state and committed side from it. Returns ``self``."""
        base = getattr(env, "unwrapped", env)
        if not (hasattr(base, "true_state") and hasattr(base, "committed_side")):
            raise TypeError(
                "env must be an ObstacleAvoidanceEnv (with true_state and committed_side), "
                f"got {type(env).__name__}"
            )
        self._env = base
        return self

    def reset(self, seed: int | None = None) -> None:
        """Start a new trial: draw a new avoidance distance and forget the side."""
        if seed is not None:
            self._rng = self._make_rng(seed)
        mid, half = (AVOID_NEAR + AVOID_FAR) / 2, (AVOID_FAR - AVOID_NEAR) / 2
        spread = self.inconsistency * half
        self.avoid_distance = float(self._rng.uniform(mid - spread, mid + spread))
        self._side = None  # committed by the actions executed (used when unbound)
        self._intended = None  # the side the teacher picked, before the robot sidestepped

    # -- what the teacher perceives --------------------------------------------------------------

    def _truth(self, state: Any) -> tuple[NDArray[np.float64], Action | None]:
        if self._env is not None:
            true, side = np.asarray(self._env.true_state, dtype=float), self._env.committed_side
        else:
            true = np.asarray(state, dtype=float)
            if true.shape != (2,) or not np.all(np.isfinite(true)):
                raise ValueError(f"state must be a finite (x, y) pair in mm, got {state!r}")
            side = self._side
        return true, side

    def _choose_side(self, y: float) -> Action:
        if abs(y) >= IN_FRONT:
            return Action.L if y > 0 else Action.R
        other = Action.R if self.preferred_side is Action.L else Action.L
        return other if self._rng.random() < self.inconsistency / 2 else self.preferred_side

    def plan(self, true_state: Any, side: Action | None = None) -> Action:
        """The action the teacher would take at ``true_state`` having committed to ``side``."""
        x, y = np.asarray(true_state, dtype=float)
        if self.sensor_noise > 0:
            x, y = np.array([x, y]) + self._rng.normal(0.0, self.sensor_noise, size=2)
        if abs(y) >= SAFE_CLEARANCE or x < -CONTACT_X or x > self.avoid_distance:
            return Action.F
        if side is None:
            # the teacher's pick is made once per trial, however often it is asked
            if self._intended is None:
                self._intended = self._choose_side(y)
            side = self._intended
        return side

    def _planned(self, state: Any) -> tuple[Action, frozenset[Action]]:
        true, side = self._truth(state)
        action = self.plan(true, side)
        valid = valid_actions(true, side)
        if action not in valid:
            fallback = next(a for a in _FALLBACK if a in valid)
            logger.debug("plan %s invalid at %s; falling back to %s", action.name, true, fallback)
            action = fallback
        return action, valid

    def _executed(self, action: Action) -> None:
        if self._side is None and action is not Action.F:
            self._side = action

    # -- the Teacher protocol --------------------------------------------------------------------

    def demonstrate(self, state: NDArray[np.floating]) -> Hashable:
        """Return the action the teacher demonstrates at the robot's current position."""
        action, _ = self._planned(state)
        self._executed(action)
        return action

    def correct(self, state: NDArray[np.floating], action: Hashable) -> Hashable | None:
        """Return the right action if ``action`` is a mistake (``strictness``), else ``None``."""
        try:
            proposed = Action(action)  # type: ignore[arg-type]
        except (ValueError, TypeError):
            raise ValueError(f"action must be an Action or 0-2, got {action!r}") from None
        planned, valid = self._planned(state)
        if self.strictness == "lenient":
            true, _ = self._truth(state)
            wrong = proposed not in tolerated_actions(true, valid)
        else:
            wrong = proposed is not planned
        self._executed(planned if wrong else proposed)
        return planned if wrong else None

    def __repr__(self) -> str:
        return (
            f"SimulatedTeacher(strictness={self.strictness!r}, inconsistency={self.inconsistency}, "
            f"sensor_noise={self.sensor_noise}, bound={self._env is not None})"
        )
