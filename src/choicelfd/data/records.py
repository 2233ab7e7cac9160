"""Records of the learning loop: one :class:`StepRecord` per step the robot takes."""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field
from enum import StrEnum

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


@dataclass(frozen=True)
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

    @property
    def demonstrated(self) -> bool:
        """Whether this step added a demonstration (CE or CD)."""
        return self.source is not Source.AUTONOMOUS
