"""A threshold set from a target rate of requests, recalibrated on the values seen so far.

ThriftyDAgger (Hoque et al., CoRL 2021) does not ask the user for a novelty or risk threshold:
it asks for the share of robot-controlled states at which the robot should hand over
(``target_rate``), and after every episode sets each threshold to the ``1 - target_rate``
quantile of the estimates seen so far (``sorted(estimates)[int((1 - target_rate) * n)]`` in
the authors' ``thriftydagger.py``), once more than 25 estimates are in.
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = ["QuantileGate"]


class QuantileGate:
    """Open (ask) when a value exceeds the ``1 - target_rate`` quantile of the values seen.

    Parameters
    ----------
    target_rate : float in (0, 1)
        The share of values that should open the gate.
    initial : float, default inf
        The threshold until the first recalibration (``inf``: never open).
    min_count : int, default 25
        Recalibrate only once more than this many values have been observed.

    Attributes
    ----------
    threshold : float
        The current threshold; a value strictly above it opens the gate.
    values : list of float
        Every value observed.

    Examples
    --------
    >>> gate = QuantileGate(0.1, min_count=5)
    >>> for v in range(100):
    ...     gate.observe(v)
    >>> gate.recalibrate()
    90.0
    >>> gate.opens(95.0), gate.opens(50.0)
    (True, False)
    """

    target_rate: float
    min_count: int
    threshold: float
    values: list[float]

    def __init__(
        self, target_rate: float, *, initial: float = math.inf, min_count: int = 25
    ) -> None:
        if isinstance(target_rate, bool) or not isinstance(target_rate, Real):
            raise TypeError(f"target_rate must be a number in (0, 1); got {target_rate!r}")
        if not 0.0 < float(target_rate) < 1.0:
            raise ValueError(f"target_rate must be in (0, 1); got {target_rate!r}")
        if isinstance(min_count, bool) or not isinstance(min_count, int) or min_count < 0:
            raise ValueError(f"min_count must be an int >= 0; got {min_count!r}")
        self.target_rate = float(target_rate)
        self.min_count = min_count
        self.threshold = float(initial)
        self.values: list[float] = []

    def observe(self, value: float) -> None:
        """Record one estimate (at a state where the robot was in control)."""
        v = float(value)
        if math.isnan(v):
            raise ValueError("a gate's value must not be NaN")
        self.values.append(v)

    def opens(self, value: float) -> bool:
        """Whether ``value`` is above the current threshold (the robot should ask)."""
        return float(value) > self.threshold

    def recalibrate(self) -> float:
        """Set the threshold from the values seen so far (if more than ``min_count``)."""
        n = len(self.values)
        if n > self.min_count:
            self.threshold = sorted(self.values)[min(int((1.0 - self.target_rate) * n), n - 1)]
        return self.threshold

    def calibrate_on(self, values: list[float]) -> float:
        """Set the threshold from ``values`` without recording them (an initial estimate)."""
        if values:
            vs = sorted(float(v) for v in values)
            self.threshold = vs[min(int((1.0 - self.target_rate) * len(vs)), len(vs) - 1)]
        return self.threshold
