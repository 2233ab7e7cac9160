"""Teacher effort, counted the same way for every teaching method.

Every step of a training episode has a *kind*: what the teacher had to do at it.

- ``"auto"``: the robot acted and the teacher gave nothing (though it may have been watching);
- ``"label"``: the teacher labelled the state unasked (behavioural cloning's own trials, DAgger's
  labelling of every visited state);
- ``"request"``: the robot asked and the teacher answered (Confident Execution, ThriftyDAgger);
- ``"correction"``: the teacher overruled the action the robot proposed (Corrective
  Demonstration, an HG-DAgger takeover).

From the kinds follow the figures of :class:`Effort`: *labels* (every step that is not
``"auto"``), *requests*, *corrections*, and *context switches*: the number of times the teacher
has to start paying attention, one per maximal run of consecutive teacher-involved steps within
an episode (an episode's end closes a run). *Monitored* steps are those the teacher had to watch
whether or not it acted: every step for methods whose teacher corrects or labels at will, only
the involved ones for methods where the robot asks.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["KINDS", "Effort", "count_effort"]

#: The kinds of step, in the order they are reported.
KINDS: tuple[str, ...] = ("auto", "label", "request", "correction")


@dataclass(frozen=True)
class Effort:
    """What the teacher gave over some episodes (module docstring)."""

    episodes: int = 0
    steps: int = 0
    labels: int = 0
    requests: int = 0
    corrections: int = 0
    context_switches: int = 0
    monitored: int = 0

    def __add__(self, other: Effort) -> Effort:
        return Effort(**{k: v + getattr(other, k) for k, v in asdict(self).items()})

    def to_dict(self) -> dict[str, Any]:
        """The figures as a plain dict (for JSON)."""
        return asdict(self)


def count_effort(kinds: Sequence[str], *, monitors: bool = True) -> Effort:
    """The effort of one episode whose steps had ``kinds``.

    Parameters
    ----------
    kinds : sequence of str
        One of :data:`KINDS` per step, in order.
    monitors : bool, default True
        Whether the teacher watches every step (it may correct or label at will); ``False``
        when it attends only when the robot asks or while it is in control.

    Returns
    -------
    Effort

    Examples
    --------
    >>> e = count_effort(["auto", "request", "request", "auto", "correction", "auto"])
    >>> e.labels, e.requests, e.corrections, e.context_switches
    (3, 2, 1, 2)
    """
    kinds = list(kinds)
    for i, k in enumerate(kinds):
        if k not in KINDS:
            raise ValueError(f"kinds[{i}] = {k!r} is not one of {KINDS}")
    involved = [k != "auto" for k in kinds]
    switches = sum(1 for i, v in enumerate(involved) if v and (i == 0 or not involved[i - 1]))
    return Effort(
        episodes=1,
        steps=len(kinds),
        labels=sum(involved),
        requests=kinds.count("request"),
        corrections=kinds.count("correction"),
        context_switches=switches,
        monitored=len(kinds) if monitors else sum(involved),
    )


def total_effort(efforts: Iterable[Effort]) -> Effort:
    """The sum of ``efforts``."""
    out = Effort()
    for e in efforts:
        out = out + e
    return out
