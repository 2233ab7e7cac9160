"""The Thrifty-style gate asks at its target rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from choicelfd.baselines.gate import QuantileGate


@pytest.mark.parametrize("target", [0.02, 0.1, 0.25])
def test_gate_meets_its_target_rate_on_a_fixed_stream(target: float) -> None:
    stream = np.random.default_rng(0).lognormal(size=6000)
    gate = QuantileGate(target)
    gate.calibrate_on(stream[:100].tolist())  # the warm-up data
    opened = 0
    for start in range(100, stream.size, 50):  # one "episode" of 50 robot-controlled states
        for v in stream[start : start + 50]:
            opened += gate.opens(v)
            gate.observe(v)
        gate.recalibrate()
    rate = opened / (stream.size - 100)
    assert abs(rate - target) < max(0.2 * target, 0.01)


def test_gate_is_closed_until_calibrated_and_ignores_few_values() -> None:
    gate = QuantileGate(0.1)
    assert gate.threshold == math.inf and not gate.opens(1e9)
    for v in range(10):
        gate.observe(v)
    assert gate.recalibrate() == math.inf  # not more than min_count=25 values yet


@pytest.mark.parametrize("bad", [0, 1, 1.5, -0.1, True, "0.1"])
def test_gate_refuses_a_bad_target(bad: object) -> None:
    with pytest.raises((ValueError, TypeError), match="target_rate"):
        QuantileGate(bad)  # type: ignore[arg-type]


def test_gate_refuses_nan() -> None:
    with pytest.raises(ValueError, match="NaN"):
        QuantileGate(0.1).observe(float("nan"))
