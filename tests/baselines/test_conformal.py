"""The conformal gate: it asks exactly where its prediction set does not hold one action."""

from __future__ import annotations

from collections.abc import Hashable
from itertools import pairwise
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from choicelfd.baselines import ConformalGate, evaluate_deployed, make_method, teach
from choicelfd.tasks import obstacle_task

pytest.importorskip("mapie")


class Teacher:
    """Left of 1.5 "A", right of it "B"; counts the demonstrations it gave."""

    def __init__(self) -> None:
        self.asked = 0

    def demonstrate(self, state: np.ndarray) -> Hashable:
        self.asked += 1
        return "A" if state[0] < 1.5 else "B"

    def correct(self, state: np.ndarray, action: Hashable) -> Hashable | None:
        return self.demonstrate(state)


def _gate(**kw: Any) -> tuple[ConformalGate, Teacher]:
    """A gate calibrated on a line: "A" below 1, "B" from 2 to 3, "C" beyond, and between 1
    and 2 "A" or "B" at random (a quarter of the points: wider than alpha's share)."""
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 4, 400)
    y = np.where(x < 1.5, "A", np.where(x < 3, "B", "C")).astype(object)
    band = (x >= 1) & (x < 2)
    y[band] = rng.choice(["A", "B"], band.sum())
    teacher = Teacher()
    gate = ConformalGate(**kw)
    task = SimpleNamespace(actions=("A", "B", "C"))
    gate.begin(task, teacher, np.random.SeedSequence(0))  # type: ignore[arg-type]
    for xi, yi in zip(x, y, strict=True):
        gate.label(np.array([xi]), yi)
    gate.fit()
    gate.start_episode(1)  # after the warm-up
    return gate, teacher


GRID = [np.array([v]) for v in np.linspace(0, 4, 41)]


def test_the_sets_are_the_ones_the_data_imply() -> None:
    gate, _ = _gate(alpha=0.1)
    assert gate.prediction_set(np.array([0.5])) == {"A"}
    assert gate.prediction_set(np.array([1.5])) == {"A", "B"}
    assert gate.prediction_set(np.array([2.5])) == {"B"}
    assert gate.prediction_set(np.array([3.5])) == {"C"}


@pytest.mark.parametrize("kw", [{"alpha": 0.1}, {"alpha": 0.3}, {"conformity_score": "aps"}])
def test_the_gate_asks_exactly_when_the_set_is_not_one_action(kw: dict[str, Any]) -> None:
    gate, teacher = _gate(**kw)
    sizes = []
    for x in GRID:
        choices = gate.prediction_set(x)
        before = teacher.asked
        action, kind = gate.act(x)
        sizes.append(len(choices))
        if len(choices) == 1:
            assert (kind, action, teacher.asked) == ("auto", next(iter(choices)), before)
        else:
            assert (kind, teacher.asked) == ("request", before + 1)
            assert gate.y[-1] == action == teacher.demonstrate(x)
    assert 1 in sizes and any(s != 1 for s in sizes)
    if kw.get("alpha") == 0.3:  # lac at a large alpha: no action is probable enough in the band
        assert 0 in sizes and gate.info()["asked_none"] == sizes.count(0)


def test_a_larger_alpha_asks_less() -> None:
    def asking(**kw: Any) -> tuple[float, float]:
        gate, _ = _gate(**kw)
        sizes = [len(gate.prediction_set(x)) for x in GRID]
        return np.mean([s > 1 for s in sizes]), np.mean([s != 1 for s in sizes])

    alphas = (0.02, 0.05, 0.1, 0.2, 0.3)
    lac = [asking(alpha=a) for a in alphas]
    aps = [asking(alpha=a, conformity_score="aps") for a in alphas]
    # the sets shrink as alpha grows: fewer hold several actions; with aps (never empty) the
    # robot asks less; lac's sets may instead become empty where no action is probable enough
    for shares in ([s for s, _ in lac], [s for s, _ in aps], [a for _, a in aps]):
        assert all(b <= a for a, b in pairwise(shares))
        assert shares[-1] < shares[0]
    # taught on the obstacle domain (lac), the robot asks for fewer labels at a larger alpha
    task = obstacle_task()
    requests = [
        teach(task, ConformalGate(alpha=a), episodes=6, seed=0).effort.requests for a in (0.05, 0.3)
    ]
    assert requests[1] < requests[0]


def test_too_few_labels_for_the_level_means_asking_everywhere() -> None:
    task = obstacle_task()
    method = ConformalGate(alpha=0.001)  # needs 1000 labels before it may act
    run = teach(task, method, episodes=2, seed=1)
    assert set(run.episodes[1].kinds) == {"request"}
    assert run.extra["asked_uncalibrated"] == len(run.episodes[1].kinds)
    d = evaluate_deployed(method, task, 1, 2)
    assert d["autonomous"] == 0 and np.isnan(d["wrong_rate"]) and d["steps"] > 0


def test_corrections_are_labelled_when_the_teacher_watches() -> None:
    gate, _ = _gate(alpha=0.1, correct=True)
    assert gate.monitors and not ConformalGate().monitors
    assert gate.act(np.array([0.5])) == ("A", "auto")  # set {"A"}, and the teacher agrees

    class Disagrees(Teacher):
        def demonstrate(self, state: np.ndarray) -> Hashable:
            return "C"

    gate.teacher = Disagrees()
    assert gate.act(np.array([0.5])) == ("C", "correction")
    assert gate.y[-1] == "C"


def test_bad_arguments_are_refused() -> None:
    for kw, msg in [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.5}, "alpha"),
        ({"conformity_score": "raps"}, "conformity_score"),
        ({"folds": 1}, "folds"),
        ({"aggregation": "median"}, "aggregation"),
    ]:
        with pytest.raises(ValueError, match=msg):
            make_method("conformal", **kw)
    with pytest.raises(TypeError, match="correct"):
        ConformalGate(correct="yes")  # type: ignore[arg-type]
