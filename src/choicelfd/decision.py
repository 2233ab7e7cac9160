"""What the policy says: about one state (:class:`Decision`), many (:class:`Classification`)."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Classification", "Decision"]


@dataclass(frozen=True)
class Decision:
    """What the policy says about one state.

    Attributes
    ----------
    action : hashable
        The action to take (for an option class, the one chosen among ``choices``).
    confidence : float
        Confidence of the predicted label, in [0, 1].
    boundary : int
        The decision boundary (Gaussian component, or class) that carried the prediction.
    threshold : float
        That boundary's confidence threshold.
    autonomous : bool
        Whether the robot may act without asking: confident (``confidence > threshold``) and,
        when the distance test is on, not novel.
    choices : frozenset
        The actions the robot may take here: one action, or an option class's actions less
        those its commitment rules out (committed left, a no-reverse robot offers Forward or
        Left, never Right; ``label`` still names the whole option class).
    reason : str
        ``"confident"``, ``"low_confidence"`` or ``"novel"`` (far from every demonstration).
    label : str
        Name of the predicted label: an action, or an option class such as ``"O-LR"``.
    distance : float
        Distance to the nearest demonstrated state (``inf`` when the distance test is off).
    """

    action: Hashable
    confidence: float
    boundary: int
    threshold: float
    autonomous: bool
    choices: frozenset[Hashable]
    reason: str
    label: str
    distance: float


@dataclass(frozen=True, eq=False)
class Classification:
    """The policy's view of many states at once (for maps, sweeps and replays).

    Every attribute is an array with one entry per state. ``label`` indexes
    :attr:`ConfidencePolicy.labels_`. ``distance`` is the distance to the nearest
    demonstration where the state is not novel, and ``inf`` where it is (beyond the threshold
    the exact value is not computed; ``policy.novelty_.distance(X)`` gives it).
    """

    label: NDArray[np.intp]
    confidence: NDArray[np.float64]
    boundary: NDArray[np.intp]
    threshold: NDArray[np.float64]
    confident: NDArray[np.bool_]
    distance: NDArray[np.float64]
    novel: NDArray[np.bool_]

    @property
    def autonomous(self) -> NDArray[np.bool_]:
        """Confident and not novel: the states where the robot would act on its own."""
        return self.confident & ~self.novel

    @classmethod
    def by_blocks(
        cls, classify: Callable[[NDArray[np.float64]], Classification], X: NDArray[Any], rows: int
    ) -> Classification:
        """``classify(X)`` block by block of ``rows`` states, into outputs allocated once: what
        ``classify`` holds beyond them is one block's."""
        n = X.shape[0]
        if n <= rows:
            return classify(X)
        first = classify(X[:rows])
        out = {f: np.empty(n, dtype=getattr(first, f).dtype) for f in cls.__dataclass_fields__}
        for i in range(0, n, rows):
            part = first if i == 0 else classify(X[i : i + rows])
            for name, column in out.items():
                column[i : i + rows] = getattr(part, name)
        return cls(**out)
