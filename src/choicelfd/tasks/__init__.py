"""Tasks to teach: an environment, a teacher, and the oracle that judges what was learned.

:class:`Task` is the interface every domain implements. :func:`run_cba` teaches a task by
Confidence-Based Autonomy; :func:`run_alone` and :func:`run_on_teacher` evaluate a policy on
any task, with choice-set fidelity against the oracle's valid actions.

The repository's own tasks are here too: :func:`obstacle_task` (the paper's domain),
:func:`highway_task` (highway-env) and :func:`minigrid_task` (MiniGrid). The last two import
their simulator only when called, so this package imports without the ``domains`` extra; called
without it, they raise :class:`~choicelfd._extras.MissingExtraError` naming the extra.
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
from choicelfd.tasks.highway import DriveAction, highway_task
from choicelfd.tasks.loop import CBARun, EpisodeLog, run_cba
from choicelfd.tasks.minigrid import GridAction, minigrid_task
from choicelfd.tasks.obstacle import obstacle_task

__all__ = [
    "CBARun",
    "ChoiceFidelity",
    "DriveAction",
    "EpisodeLog",
    "EpisodeResult",
    "GridAction",
    "Task",
    "flatten_observation",
    "highway_task",
    "minigrid_task",
    "obstacle_task",
    "run_alone",
    "run_cba",
    "run_on_teacher",
    "run_teacher",
]
