"""Teacher effort is counted from the kinds of the steps."""

from __future__ import annotations

import pytest

from choicelfd.baselines.effort import Effort, count_effort, total_effort


def test_context_switches_count_each_run_of_involved_steps_once() -> None:
    kinds = [
        "label", "label", "auto", "request", "auto", "auto",
        "correction", "correction", "request", "auto",
    ]  # fmt: skip
    e = count_effort(kinds)
    assert (e.steps, e.labels, e.requests, e.corrections) == (10, 6, 2, 2)
    assert e.context_switches == 3  # [label label] [request] [correction correction request]
    assert e.monitored == 10
    assert count_effort(kinds, monitors=False).monitored == 6


def test_an_episode_boundary_closes_a_run() -> None:
    one = count_effort(["auto", "request"])
    two = count_effort(["request", "auto"])
    assert one.context_switches == two.context_switches == 1
    assert (one + two).context_switches == 2
    assert total_effort([one, two]) == one + two
    assert total_effort([]) == Effort()


def test_no_involvement_no_switch() -> None:
    e = count_effort(["auto"] * 5)
    assert (e.labels, e.context_switches) == (0, 0)
    assert count_effort([]).steps == 0


def test_unknown_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="kinds\\[1\\]"):
        count_effort(["auto", "asked"])
