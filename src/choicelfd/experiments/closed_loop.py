"""Run a learned policy in the obstacle domain with no teacher: does it get past the post?

The paper ran its final policies on the real QRIO (section VI: "Each of these policies was
successfully applied to performing the obstacle avoidance task"). Here each final policy walks
episodes of :class:`~choicelfd.envs.ObstacleAvoidanceEnv` on its own, acting on its noisy
observations. Where it would have asked for help there is nobody to ask, so it takes its most
likely action (an option class's draw); how often that happened is reported.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from choicelfd.envs import MAX_EPISODE_STEPS, Action, ObstacleAvoidanceEnv
from choicelfd.policy import ConfidencePolicy

__all__ = ["ClosedLoopResult", "is_oscillation", "run_closed_loop"]

_SIDES = (Action.L, Action.R)


def is_oscillation(actions: Iterable[Hashable]) -> bool:
    """Whether a trajectory reverses a committed sidestep.

    The robot commits to a side with its first sidestep (paper, section III: "Once the robot has
    committed to a direction and has shifted its position, however, it must commit to this course
    to avoid oscillation"). Any later sidestep the other way is an oscillation, however many
    forward steps lie between.

    Examples
    --------
    >>> from choicelfd.envs import Action
    >>> is_oscillation([Action.F, Action.L, Action.F, Action.L])
    False
    >>> is_oscillation([Action.L, Action.F, Action.R])
    True
    """
    side = None
    for a in actions:
        act = Action(a)  # type: ignore[arg-type]
        if act not in _SIDES:
            continue
        if side is None:
            side = act
        elif act is not side:
            return True
    return False


@dataclass(frozen=True)
class ClosedLoopResult:
    """How a policy fared on its own over several episodes.

    Attributes
    ----------
    episodes : int
    successes : int
        Episodes that passed the post with no collision and no oscillation, within the time limit.
    collisions : int
    oscillations : int
        Episodes that reversed a committed sidestep (:func:`is_oscillation`).
    timeouts : int
        Episodes still short of the post after ``max_steps``.
    steps : int
        Steps taken over all episodes.
    unconfident_steps : int
        Steps where the policy would have asked a teacher (not autonomous).
    """

    episodes: int
    successes: int
    collisions: int
    oscillations: int
    timeouts: int
    steps: int
    unconfident_steps: int

    @property
    def success_rate(self) -> float:
        """The share of successful episodes."""
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def unconfident_share(self) -> float:
        """The share of steps where the policy would have asked."""
        return self.unconfident_steps / self.steps if self.steps else 0.0


def run_closed_loop(
    policy: ConfidencePolicy,
    episodes: int = 20,
    seed: int = 0,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    max_steps: int = MAX_EPISODE_STEPS,
) -> ClosedLoopResult:
    """Run ``policy`` alone for ``episodes`` episodes of the obstacle domain.

    Parameters
    ----------
    policy : ConfidencePolicy
        A fitted policy whose actions are :class:`~choicelfd.envs.Action` values.
    episodes : int, default 20
    seed : int, default 0
        Episode ``i`` resets the environment with a seed drawn from ``SeedSequence(seed)``'s
        ``i``-th child, and the choices among an option's actions come from its own child, so
        two policies run with the same seed meet the same starting positions.
    env_kwargs : mapping, optional
        Keyword arguments of :class:`~choicelfd.envs.ObstacleAvoidanceEnv` (e.g. sensor noise).
    max_steps : int, default 60
        The registered time limit.

    Returns
    -------
    ClosedLoopResult
    """
    if not isinstance(policy, ConfidencePolicy) or not hasattr(policy, "classifier_"):
        raise TypeError(f"policy must be a fitted ConfidencePolicy; got {type(policy).__name__}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive int; got {episodes!r}")
    env = ObstacleAvoidanceEnv(**dict(env_kwargs or {}))
    children = np.random.SeedSequence(seed).spawn(2 * episodes)
    successes = collisions = oscillations = timeouts = steps = unconfident = 0
    for i in range(episodes):
        env_seed = int(children[2 * i].generate_state(1)[0])
        rng = np.random.default_rng(children[2 * i + 1])
        obs, info = env.reset(seed=env_seed)
        episode = policy.episode(rng)
        taken: list[Action] = []
        done = False
        while not done and len(taken) < max_steps:
            decision = episode.decide(obs)
            unconfident += not decision.autonomous
            action = Action(decision.action)  # type: ignore[arg-type]
            obs, _, done, _, info = env.step(int(action))
            taken.append(action)
            episode.executed(action)
        steps += len(taken)
        oscillated = is_oscillation(taken)
        collisions += bool(info["collided"])
        oscillations += oscillated
        timeouts += not done
        successes += bool(info["passed"]) and not oscillated
    return ClosedLoopResult(
        episodes, successes, collisions, oscillations, timeouts, steps, unconfident
    )
