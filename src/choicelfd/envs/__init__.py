"""The obstacle-avoidance domain (paper, section III): its Gymnasium env, its oracle of actions.

Importing this package registers ``choicelfd/ObstacleAvoidance-v0`` with Gymnasium (once), so
``gymnasium.make("choicelfd/ObstacleAvoidance-v0")`` works after ``import choicelfd.envs``. The
entry point is a string, so a dataset can recreate the environment from its id alone.
"""

from __future__ import annotations

import gymnasium as gym

from choicelfd.envs.domain import Action
from choicelfd.envs.obstacle import ObstacleAvoidanceEnv
from choicelfd.envs.oracle import collides, committed_side, tolerated_actions, valid_actions

__all__ = [
    "ENV_ID",
    "MAX_EPISODE_STEPS",
    "Action",
    "ObstacleAvoidanceEnv",
    "collides",
    "committed_side",
    "tolerated_actions",
    "valid_actions",
]

#: The registered id of :class:`ObstacleAvoidanceEnv`.
ENV_ID = "choicelfd/ObstacleAvoidance-v0"

#: Steps before truncation: three times a teacher's 17-22 steps, room for a learner's detours.
MAX_EPISODE_STEPS = 60

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="choicelfd.envs.obstacle:ObstacleAvoidanceEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        reward_threshold=1.0,
    )
