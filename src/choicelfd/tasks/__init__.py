"""Tasks to teach: an environment, a teacher, and the oracle that judges what was learned.

:class:`Task` is the interface every domain implements. :func:`run_cba` teaches a task by
Confidence-Based Autonomy; :func:`run_alone` and :func:`run_on_teacher` evaluate a policy on
any task, with choice-set fidelity against the oracle's valid actions.
"""

from __future__ import annotations

from choicelfd.tasks.base import Task, flatten_observation
from choicelfd.tasks.evaluate import (
    ChoiceFidelity,
    EpisodeResult,
    run_alone,
    run_on_teacher,
    run_teacher,
)
from choicelfd.tasks.loop import CBARun, EpisodeLog, run_cba
from choicelfd.tasks.obstacle import obstacle_task

__all__ = [
    "CBARun",
    "ChoiceFidelity",
    "EpisodeLog",
    "EpisodeResult",
    "Task",
    "flatten_observation",
    "obstacle_task",
    "run_alone",
    "run_cba",
    "run_on_teacher",
    "run_teacher",
]
