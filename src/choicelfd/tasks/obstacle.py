"""The paper's obstacle-avoidance domain as a :class:`~choicelfd.tasks.Task`.

It is the one way the domain is taught and stored outside the Table I replay: the teaching
console teaches it as it teaches any task (:class:`~choicelfd.web.TeachingConsole`), and its
sessions and libraries are those of any task (:class:`~choicelfd.web.session.SessionStore`,
:class:`~choicelfd.data.TrialLibrary`), which keep the true state :func:`true_state` reads.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from choicelfd.envs import MAX_EPISODE_STEPS, Action, ObstacleAvoidanceEnv, tolerated_actions
from choicelfd.tasks.base import Task
from choicelfd.teachers.simulated import SimulatedTeacher

__all__ = ["obstacle_task", "true_state"]


def true_state(env: gym.Env) -> tuple[float, float]:
    """Where the robot truly is in the obstacle environment ``env`` (mm; it sees a noisy one)."""
    x, y = env.unwrapped.true_state  # type: ignore[attr-defined]
    return float(x), float(y)


def obstacle_task(
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    strictness: str = "lenient",
    inconsistency: float = 1.0,
) -> Task:
    """The obstacle domain: walk past the post, sidestepping left or right (paper, section III).

    The teacher is :class:`~choicelfd.teachers.SimulatedTeacher` watching the environment; the
    sidesteps bind (once the robot has sidestepped one way it must not reverse).
    """
    kwargs = dict(env_kwargs or {})

    def make_env() -> gym.Env:
        return ObstacleAvoidanceEnv(**kwargs)

    def make_teacher(env: gym.Env, rng: np.random.Generator) -> SimulatedTeacher:
        return SimulatedTeacher(
            env,
            strictness=strictness,  # type: ignore[arg-type]
            inconsistency=inconsistency,
            seed=rng,
        )

    def valid(env: gym.Env) -> frozenset[Hashable]:
        return frozenset(env.unwrapped.valid_actions())  # type: ignore[attr-defined]

    def tolerated(env: gym.Env) -> frozenset[Hashable]:
        base = env.unwrapped
        return frozenset(tolerated_actions(base.true_state, base.valid_actions()))  # type: ignore[attr-defined]

    def success(
        observation: Any, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
    ) -> bool:
        return bool(info.get("passed")) and not bool(info.get("collided"))

    return Task(
        name="obstacle",
        make_env=make_env,
        make_teacher=make_teacher,
        valid_actions=valid,
        success=success,
        actions=tuple(Action),
        action_names=tuple(a.name for a in Action),
        tolerated_actions=tolerated if strictness == "lenient" else None,
        binding_actions=frozenset({Action.L, Action.R}),
        max_steps=MAX_EPISODE_STEPS,
        description="Walk past a post, sidestepping left or right (Chernova & Veloso 2008).",
    )
