"""The teacher protocol: who answers the robot's requests and corrects its mistakes."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Teacher"]


@runtime_checkable
class Teacher(Protocol):
    """A source of demonstrations for :class:`~choicelfd.CBALearner`.

    Confident Execution asks the teacher for the right action when the robot is unsure
    (``demonstrate``); Corrective Demonstration lets the teacher overrule an action the robot
    chose on its own (``correct``). Paper, section IV.

    A teacher may keep state across the steps of one trial (a human remembers which side they
    chose); ``reset`` is called by the learner when a new trial starts, if the teacher has it.
    """

    def demonstrate(self, state: NDArray[np.floating]) -> Hashable:
        """Return the action the robot should take in ``state``."""
        ...

    def correct(self, state: NDArray[np.floating], action: Hashable) -> Hashable | None:
        """Return the action that should replace ``action`` in ``state``, or ``None`` if right."""
        ...
