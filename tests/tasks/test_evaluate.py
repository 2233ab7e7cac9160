"""The task interface and the evaluation of a policy against the oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from choicelfd import ConfidencePolicy
from choicelfd.envs import Action
from choicelfd.tasks import (
    Task,
    flatten_observation,
    obstacle_task,
    run_alone,
    run_cba,
    run_on_teacher,
)
from choicelfd.tasks.evaluate import ChoiceFidelity, _Tally


def test_flatten_observation_shapes():
    assert flatten_observation(3).tolist() == [3.0]
    assert flatten_observation(np.ones((2, 3))).shape == (6,)
    with pytest.raises(TypeError, match="feature function"):
        flatten_observation({"a": 1})


def test_tally_definitions():
    t = _Tally()
    F, L, R = Action.F, Action.L, Action.R
    # a choice within the valid set, where two are valid: precise and recalled
    t.add(F, frozenset({F, L}), frozenset({F, L}), frozenset({F, L}), False)
    # a choice holding an invalid action, tolerated by a lenient teacher
    t.add(L, frozenset({F, L}), frozenset({F}), frozenset({F, L}), False)
    # a single action where two are valid: not recalled; asked
    t.add(F, frozenset({F}), frozenset({F, R}), frozenset({F, R}), True)
    fid = ChoiceFidelity._from(t)
    assert fid.precision == 0.5
    assert fid.precision_tolerated == 1.0
    assert fid.recall == 0.5
    assert math.isclose(fid.invalid_offer_share, 1 / 3)
    assert math.isclose(fid.wrong_share, 1 / 3)
    assert fid.wrong_share_tolerated == 0.0
    assert math.isclose(fid.asked_share, 1 / 3)


def test_teacher_succeeds_and_never_errs():
    task = obstacle_task()
    result, none = run_on_teacher(None, task, episodes=5, seed=0)
    assert none is None
    assert result.success_rate == 1.0
    assert result.fidelity.wrong_share == 0.0
    assert result.fidelity.several_valid_steps > 0


def test_run_alone_same_seed_same_result():
    rng = np.random.default_rng(0)
    X = rng.uniform([-100, -300], [1500, 300], size=(200, 2))
    y = [
        Action.F if abs(x[1]) > 200 or x[0] > 900 else (Action.L if x[1] > 0 else Action.R)
        for x in X
    ]
    policy = ConfidencePolicy(random_state=0)
    policy.set_params(commitment__actions={Action.L, Action.R}).fit(X, y)
    task = obstacle_task()
    a = run_alone(policy, task, episodes=4, seed=3)
    b = run_alone(policy, task, episodes=4, seed=3)
    assert a == b
    assert a.steps > 0


@pytest.mark.parametrize(
    ("bad", "match"),
    [({"actions": (0, 0)}, "actions"), ({"max_steps": 0}, "max_steps"), ({"name": ""}, "name")],
)
def test_task_checks_its_arguments(bad, match):
    good = obstacle_task()
    args = {"name": "x", "make_env": good.make_env, "make_teacher": good.make_teacher}
    with pytest.raises(ValueError, match=match):
        Task(**{**args, "actions": (0, 1), **bad})


def test_a_task_without_an_oracle_is_judged_by_success_alone():
    good = obstacle_task()
    task = Task(
        name="x",
        make_env=good.make_env,
        make_teacher=good.make_teacher,
        actions=good.actions,
        success=good.success,
        binding_actions=good.binding_actions,
    )
    result, _ = run_on_teacher(None, task, episodes=2, seed=0)
    assert result.success_rate == 1.0
    assert math.isnan(result.fidelity.wrong_share) and math.isnan(result.fidelity.recall)


def test_run_cba_learns_the_obstacle_domain():
    task = obstacle_task()
    run = run_cba(task, episodes=8, seed=0)
    again = run_cba(task, episodes=8, seed=0)
    assert [e.demonstrations for e in run.episodes] == [e.demonstrations for e in again.episodes]
    counts = run.learner.counts()
    assert counts["total"] == run.demonstrations > 0
    # teaching gets cheaper: the last episodes ask for less than the first
    assert run.episodes[-1].demonstrations < run.episodes[0].demonstrations
    alone = run_alone(run.policy, task, episodes=5, seed=1)
    assert alone.success_rate > 0
