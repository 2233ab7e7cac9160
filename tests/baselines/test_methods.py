"""Each baseline's defining behaviour, on short runs of the obstacle domain."""

from __future__ import annotations

import dataclasses
from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest

from choicelfd import ConfidencePolicy
from choicelfd.baselines import (
    ConfidentExecution,
    DAgger,
    HGDAgger,
    ThriftyDAgger,
    make_method,
    teach,
)
from choicelfd.baselines.methods import exponential_beta, linear_beta
from choicelfd.tasks import Task, obstacle_task, run_cba


class Spy:
    """A teacher that records what it was asked and what it answered."""

    def __init__(self, teacher: Any) -> None:
        self.teacher = teacher
        self.calls: list[tuple[str, Hashable, Hashable | None]] = []

    def demonstrate(self, state: np.ndarray) -> Hashable:
        a = self.teacher.demonstrate(state)
        self.calls.append(("demonstrate", a, None))
        return a

    def correct(self, state: np.ndarray, action: Hashable) -> Hashable | None:
        c = self.teacher.correct(state, action)
        self.calls.append(("correct", action, c))
        return c

    def reset(self) -> None:
        self.calls.append(("reset", None, None))
        self.teacher.reset()


def _spied() -> tuple[Task, list[Spy]]:
    task = obstacle_task()
    spies: list[Spy] = []

    def make_teacher(env: Any, rng: np.random.Generator) -> Spy:
        spies.append(Spy(task.make_teacher(env, rng)))
        return spies[-1]

    return dataclasses.replace(task, make_teacher=make_teacher), spies


def test_dagger_labels_every_visited_state() -> None:
    task, spies = _spied()
    method = DAgger()
    run = teach(task, method, episodes=3, seed=1)
    steps = sum(len(e.kinds) for e in run.episodes)
    assert all(k == "label" for e in run.episodes for k in e.kinds)
    assert run.effort.labels == len(method.y) == steps
    assert sum(c[0] == "demonstrate" for c in spies[0].calls) == steps
    assert run.effort.context_switches == 3  # one per episode: the teacher never looks away
    assert method.teacher_steps >= len(run.episodes[0].kinds)  # round 0: beta = 1


def test_dagger_beta_schedules() -> None:
    assert [exponential_beta(0.5)(i) for i in range(3)] == [1.0, 0.5, 0.25]
    assert [linear_beta(4)(i) for i in (0, 2, 4, 6)] == [1.0, 0.5, 0.0, 0.0]
    with pytest.raises(ValueError, match="beta"):
        DAgger(beta="cosine")


def test_hg_dagger_labels_only_takeover_steps() -> None:
    task, spies = _spied()
    method = HGDAgger(warmup=1)
    run = teach(task, method, episodes=6, seed=2)
    warm = len(run.episodes[0].kinds)
    assert set(run.episodes[0].kinds) == {"label"}
    later = [k for e in run.episodes[1:] for k in e.kinds]
    calls = [c for c in spies[0].calls if c[0] == "correct"]
    # after the warm-up the teacher only judges: one correct() per step, and it labels exactly
    # the steps where it would not accept the robot's action
    assert len(calls) == len(later)
    refused = [c for c in calls if c[2] is not None and c[2] != c[1]]
    assert later.count("correction") == len(refused) > 0
    assert set(later) <= {"auto", "correction"}
    assert len(method.y) == warm + len(refused) == run.effort.labels
    assert method.y[warm:] == [c[2] for c in refused]


def test_thrifty_asks_and_the_teacher_attends_only_then() -> None:
    task = obstacle_task()
    run = teach(task, ThriftyDAgger(target_rate=0.1), episodes=6, seed=0)
    later = [k for e in run.episodes[1:] for k in e.kinds]
    assert set(later) <= {"auto", "request"}
    assert run.effort.monitored == run.effort.labels  # the teacher watches only when asked
    runs = sum(e.effort.context_switches for e in run.episodes[1:])
    # every run of requests starts with a switch to the teacher; a hand-back followed at once by
    # a new request is a second intervention in the same run
    assert run.extra["interventions"] >= runs > 0
    assert run.extra["to_robot"] <= run.extra["interventions"]


def test_confident_execution_is_run_cba() -> None:
    task = obstacle_task()
    policy = ConfidencePolicy(random_state=4)
    policy.set_params(commitment__actions=task.binding_actions)
    run = teach(task, ConfidentExecution(policy=policy), episodes=4, seed=5)
    ref = run_cba(task, policy, episodes=4, seed=5)
    assert [e.effort.requests for e in run.episodes] == [e.ce for e in ref.episodes]
    assert [e.effort.corrections for e in run.episodes] == [e.cd for e in ref.episodes]
    assert [e.success for e in run.episodes] == [e.success for e in ref.episodes]


def test_checkpoints_do_not_change_the_run() -> None:
    task = obstacle_task()
    a = teach(task, make_method("ce-single"), episodes=3, seed=3, checkpoints=[1, 2, 3])
    b = teach(task, make_method("ce-single"), episodes=3, seed=3, eval_episodes=2)
    assert [e.kinds for e in a.episodes] == [e.kinds for e in b.episodes]
    assert [c.episode for c in a.checkpoints] == [1, 2, 3] and len(b.checkpoints) == 1
    assert a.checkpoints[-1].effort == a.effort


def test_bad_arguments_are_refused() -> None:
    task = obstacle_task()
    with pytest.raises(ValueError, match="checkpoints"):
        teach(task, make_method("bc"), episodes=2, checkpoints=[3])
    with pytest.raises(ValueError, match="unknown method"):
        make_method("dagger2")
    with pytest.raises(TypeError, match="Method"):
        teach(task, "bc")  # type: ignore[arg-type]


def test_baselines_can_act_with_confident_executions_policy() -> None:
    task = obstacle_task()
    run = teach(task, make_method("hg-dagger", model="policy"), episodes=2, seed=0)
    assert isinstance(run.policy, ConfidencePolicy) and run.policy.options is None
    with pytest.raises(ValueError, match="model"):
        make_method("bc", model="forest")
