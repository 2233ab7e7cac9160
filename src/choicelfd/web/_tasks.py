"""The tasks the console knows by name, and the policy it teaches on a task.

``choicelfd teach --domain NAME`` and a session file of domain ``NAME`` both find their task
here: the obstacle domain (:func:`~choicelfd.tasks.obstacle_task`), highway driving and the
MiniGrid rooms (they need the ``domains`` extra), the latter made to render ``"rgb_array"``
frames for the page. A task of your own is passed in instead.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from typing import Any

from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks.base import Task
from choicelfd.tasks.obstacle import obstacle_task

__all__ = ["DOMAINS", "committed", "domain_task", "make_policy"]

#: The domains ``choicelfd teach --domain`` knows.
DOMAINS = ("obstacle", "highway", "minigrid", "minigrid-empty")


def _highway() -> Task:
    from choicelfd.tasks.highway import highway_task

    return highway_task(render_mode="rgb_array")


def _minigrid(room: str) -> Task:
    from choicelfd.tasks.minigrid import minigrid_task

    return minigrid_task(room, render_mode="rgb_array")


def domain_task(domain: str, env_kwargs: Mapping[str, Any] | None = None) -> Task:
    """The task of ``domain`` (one of :data:`DOMAINS`), as the console teaches it.

    ``env_kwargs`` are the obstacle environment's keyword arguments (a session's own).

    Raises
    ------
    ValueError
        For an unknown domain.
    choicelfd._extras.MissingExtraError
        When the domain's simulator is not installed (the ``domains`` extra).
    """
    if domain == "obstacle":
        return obstacle_task(env_kwargs=dict(env_kwargs or {}))
    makers = {
        "highway": _highway,
        "minigrid": lambda: _minigrid("wall"),
        "minigrid-empty": lambda: _minigrid("empty"),
    }
    if domain not in makers:
        raise ValueError(
            f"unknown domain {domain!r}; expected one of {', '.join(repr(d) for d in DOMAINS)}"
        )
    return makers[domain]()


def make_policy(task: Task, options: bool, seed: int) -> ConfidencePolicy:
    """The console's policy for ``task``: the library's defaults, the task's commitment.

    In the obstacle domain only L and R bind a commitment inside an option class: committing
    to Forward in front of the post walks the robot into it (ALGORITHM.md, section 4).
    """
    policy = task.with_commitment(ConfidencePolicy(random_state=seed))
    return policy if options else policy.set_params(options=None)


def committed(task: Task | None, actions: Iterable[Hashable]) -> Hashable | None:
    """The first of ``actions`` that binds in ``task`` (the side a trial committed to)."""
    binding = frozenset() if task is None else task.commit_actions
    return next((a for a in actions if a in binding), None)
