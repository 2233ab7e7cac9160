"""The MiniGrid task: breadth-first teacher, oracle of optimal actions, a short CBA run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("minigrid")

from choicelfd import ConfidencePolicy
from choicelfd.tasks import run_alone, run_cba, run_teacher
from choicelfd.tasks.minigrid import GridAction, GridTeacher, cost_to_go, minigrid_task


@pytest.mark.parametrize("layout", ["wall", "empty"])
def test_teacher_always_optimal_and_within_the_oracle(layout):
    task = minigrid_task(layout)
    result = run_teacher(task, episodes=20, seed=0)
    assert result.success_rate == 1.0
    # every teacher action is in the oracle's valid set
    assert result.fidelity.wrong_share == 0.0
    assert result.fidelity.several_valid_steps > 0


def test_teacher_takes_the_shortest_path():
    task = minigrid_task()
    env = task.make_env()
    teacher = task.make_teacher(env, np.random.default_rng(0))
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        base = env.unwrapped
        optimal = cost_to_go(base)[(*base.agent_pos, base.agent_dir)]
        steps, done = 0, False
        while not done:
            obs, _, terminated, truncated, info = env.step(int(teacher.demonstrate(obs)))
            steps, done = steps + 1, terminated or truncated
        assert info["success"]
        assert steps == optimal


def test_the_wall_is_passed_on_both_sides():
    task = minigrid_task()
    env = task.make_env()
    teacher = task.make_teacher(env, np.random.default_rng(1))
    sides = set()
    for _ in range(20):
        obs, _ = env.reset(seed=0)
        base = env.unwrapped
        base.agent_pos, base.agent_dir = (base.width // 2, base.height - 2), 3  # centre, north
        assert task.valid_actions(env) == frozenset(GridAction)  # all three are optimal here
        xs, done = [], False
        while not done:
            obs, _, terminated, truncated, _ = env.step(int(teacher.demonstrate(obs)))
            xs.append(obs[0])
            done = terminated or truncated
        sides.add("left" if min(xs) < base.width // 2 - 1 else "right")
    assert sides == {"left", "right"}


def test_features_are_raw_position_and_heading():
    task = minigrid_task()
    env = task.make_env()
    obs, _ = env.reset(seed=3)
    x = task.features(obs)
    base = env.unwrapped
    assert x.tolist() == [*base.agent_pos, base.agent_dir]


def test_a_short_cba_run_learns():
    # Grid states are integers, so near-ties between the classes' confidences are common and the
    # last bits of the floating point (which differ between CPUs) can change one run's course: the
    # claim is made over three runs with margin, never on the luck of one.
    task = minigrid_task()
    rates = []
    for seed in range(3):
        run = run_cba(task, ConfidencePolicy(options=None), episodes=16, seed=seed)
        demos = [e.demonstrations for e in run.episodes]
        assert demos[0] > np.mean(demos[1:])
        rates.append(run_alone(run.policy, task, episodes=10, seed=seed + 1).success_rate)
    assert np.mean(rates) >= 0.5, rates


class _RuleTeacher(GridTeacher):
    """A teacher with no choices: always the first of the optimal actions."""

    def demonstrate(self, state):
        return self._best()[0]

    def correct(self, state, action):
        rule = self._best()[0]
        return None if action == rule else rule


def test_a_teacher_with_no_choices_gets_no_option_classes():
    task = dataclasses.replace(minigrid_task(), make_teacher=_RuleTeacher)
    run = run_cba(task, task.with_commitment(ConfidencePolicy()), episodes=30, seed=0)
    policy = run.policy
    in_options = sum(len(o.indices) for o in policy.option_classes_)
    assert in_options <= 0.05 * len(policy.train_labels_), policy.option_classes_


def test_bad_arguments():
    with pytest.raises(ValueError, match="layout"):
        minigrid_task("maze")
    with pytest.raises(ValueError, match="odd"):
        minigrid_task(size=8)
