"""Records of the learning loop: one :class:`StepRecord` per step the robot takes."""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Source", "StepRecord"]


class Source(StrEnum):
    """Where the action of a step came from (paper, section IV, Fig. 2)."""

    AUTONOMOUS = "autonomous"
    """The policy was confident and the teacher let its action stand."""
    CE = "ce"
    """Confident Execution: the robot was unsure and asked; the teacher demonstrated."""
    CD = "cd"
    """Corrective Demonstration: the robot acted alone and the teacher corrected it."""


@dataclass(frozen=True, eq=False)
class StepRecord:
    """One step of the Confident Execution / Corrective Demonstration loop.

    Attributes
    ----------
    index : int
        Step number over the learner's life, from 0.
    trial : int
        Trial (episode) number, from 0; advanced by :meth:`CBALearner.reset`.
    state : ndarray
        The decision-time state (read-only copy).
    action : hashable
        The action executed: the demonstration, the correction, or the policy's own.
    source : Source
    policy_action : hashable or None
        What the policy proposed (``None`` when it had no data yet).
    confidence, threshold : float
        The policy's confidence and its boundary's threshold (0 with no data).
    choices : frozenset
        The actions the policy offered (empty with no data).
    label : str
        The policy's predicted label (``""`` with no data).
    reason : str
        Why the robot acted alone or asked: ``"confident"``, ``"low_confidence"``, ``"novel"``,
        ``"no_data"``.
    policy_version : int
        The version of the policy that decided (the number of retrains before this step).

    Notes
    -----
    Records compare equal field by field (``state`` by value), and survive ``pickle``,
    ``copy.deepcopy`` and ``joblib`` with ``state`` still read-only.
    """

    index: int
    trial: int
    state: NDArray[np.float64] = field(repr=False)
    action: Hashable
    source: Source
    policy_action: Hashable | None
    confidence: float
    threshold: float
    choices: frozenset[Hashable]
    label: str
    reason: str
    policy_version: int

    __hash__ = None  # type: ignore[assignment]  # state is an array

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StepRecord):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            if f.name == "state"
            else getattr(self, f.name) == getattr(other, f.name)
            for f in fields(self)
        )

    def __setstate__(self, state: dict[str, Any]) -> None:
        # pickle and deepcopy rebuild arrays writeable: keep the record's state read-only
        self.__dict__.update(state)
        arr = self.__dict__.get("state")
        if isinstance(arr, np.ndarray):
            arr.setflags(write=False)

    @property
    def demonstrated(self) -> bool:
        """Whether this step added a demonstration (CE or CD)."""
        return self.source is not Source.AUTONOMOUS
