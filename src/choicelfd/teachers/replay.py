"""A teacher that answers from a recorded trial (the paper's experiment, section VI)."""

from __future__ import annotations

from collections.abc import Hashable
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from choicelfd.envs.domain import Action
from choicelfd.envs.oracle import tolerated_actions

if TYPE_CHECKING:
    from choicelfd.data.library import Trial

__all__ = ["ReplayTeacher"]


class ReplayTeacher:
    """Answer a learner replaying a recorded :class:`~choicelfd.data.Trial`, step by step.

    The paper evaluated its learners on "a consistent library of training points": every recorded
    state is presented to the learner in order, and a request for help is answered with the action
    the teacher demonstrated there. An autonomous action is corrected with the recorded action
    when it is wrong (ALGORITHM.md section 6).

    The teacher finds the step by the state it is asked about (the recorded noisy state, compared
    exactly), searching forward from the last step it answered, so it works whatever mix of
    ``demonstrate`` and ``correct`` calls the learner makes; :attr:`cursor` is that step's index.

    Parameters
    ----------
    trial : Trial
        The recorded trial.
    strictness : {"lenient", "strict"}, default "lenient"
        ``"lenient"`` corrects an action not in the step's recorded ``valid_actions`` (the oracle's
        verdict), except a harmless extra sidestep away from the post once clear
        (:func:`~choicelfd.envs.tolerated_actions`); ``"strict"`` corrects any action other than
        the recorded one. The same switch as :class:`~choicelfd.teachers.SimulatedTeacher`'s.
    """

    def __init__(
        self, trial: Trial, *, strictness: Literal["lenient", "strict"] = "lenient"
    ) -> None:
        steps = getattr(trial, "steps", None)
        if steps is None:
            raise TypeError(f"trial must be a choicelfd.data.Trial, got {type(trial).__name__}")
        if strictness not in ("lenient", "strict"):
            raise ValueError(f"strictness must be 'lenient' or 'strict', got {strictness!r}")
        self.trial = trial
        self.strictness = strictness
        self._states = [tuple(s.state) for s in steps]
        self.cursor = 0

    def reset(self) -> None:
        """Go back to the trial's first step."""
        self.cursor = 0

    def _find(self, state: NDArray[np.floating]) -> int:
        key = tuple(float(v) for v in np.asarray(state, dtype=float).ravel())
        for i in (*range(self.cursor, len(self._states)), *range(self.cursor)):
            if self._states[i] == key:
                self.cursor = i
                return i
        raise ValueError(
            f"state {key!r} is not one of the {len(self._states)} recorded states of trial "
            f"{getattr(self.trial, 'index', '?')}; a ReplayTeacher answers only about its trial"
        )

    def demonstrate(self, state: NDArray[np.floating]) -> Hashable:
        """Return the action recorded at ``state``."""
        return self.trial.steps[self._find(state)].action

    def correct(self, state: NDArray[np.floating], action: Hashable) -> Hashable | None:
        """Return the recorded action if ``action`` is wrong at ``state``, else ``None``."""
        step = self.trial.steps[self._find(state)]
        try:
            proposed = Action(action)  # type: ignore[arg-type]
        except (ValueError, TypeError):
            raise ValueError(f"action must be an Action or 0-2, got {action!r}") from None
        if self.strictness == "lenient":
            wrong = proposed not in tolerated_actions(step.true_state, step.valid_actions)
        else:
            wrong = proposed is not step.action
        return step.action if wrong else None

    def __repr__(self) -> str:
        return (
            f"ReplayTeacher(trial={getattr(self.trial, 'index', '?')}, "
            f"strictness={self.strictness!r}, cursor={self.cursor})"
        )
