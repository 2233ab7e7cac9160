"""Whether an episode succeeded: the task's rule on its final step, or the library's default.

On Gymnasium's own environments (no extra needed): FrozenLake's holes are failures and its goal
a success; CartPole succeeds by holding the pole up to the time limit and fails when it falls;
where the default cannot tell (MountainCar's constant cost per step) it says so, once.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest

from choicelfd.tasks import Task, run_alone, run_cba, run_teacher
from choicelfd.tasks.base import SuccessRuleWarning, default_success

# FrozenLake 4x4 (not slippery): S F F F / F H F H / F F F H / H F F G; 0 L, 1 D, 2 R, 3 U.
TO_GOAL = {0: 2, 1: 2, 2: 1, 6: 1, 10: 1, 14: 2}  # right, right, down, down, down, right
INTO_A_HOLE = {0: 1, 4: 2}  # down, then right into the hole at row 1, column 1


class Scripted:
    """Answers by a table of the observed state."""

    def __init__(self, env: gym.Env, rng: object, table: dict[int, int]) -> None:
        self.table = table

    def reset(self) -> None:
        pass

    def demonstrate(self, state):
        return self.table.get(int(state[0]), 0)

    def correct(self, state, action):
        right = self.demonstrate(state)
        return None if action == right else right


def lake(table: dict[int, int], **kwargs) -> Task:
    return Task(
        name="lake",
        make_env=lambda: gym.make("FrozenLake-v1", is_slippery=False),
        make_teacher=lambda env, rng: Scripted(env, rng, table),
        actions=(0, 1, 2, 3),
        action_names=("LEFT", "DOWN", "RIGHT", "UP"),
        max_steps=20,
        **kwargs,
    )


class Balance:
    """CartPole's pole held up by pushing under it (or, ``left``, always pushed left)."""

    def __init__(self, env: gym.Env, rng: object, left: bool = False) -> None:
        self.left = left

    def reset(self) -> None:
        pass

    def demonstrate(self, state):
        return 0 if self.left else int(3 * state[2] + state[3] > 0)

    def correct(self, state, action):
        right = self.demonstrate(state)
        return None if action == right else right


def cartpole(left: bool = False, max_steps: int = 500) -> Task:
    return Task(
        name="cartpole",
        make_env=lambda: gym.make("CartPole-v1"),
        make_teacher=lambda env, rng: Balance(env, rng, left),
        actions=(0, 1),
        max_steps=max_steps,
    )


def test_a_frozen_lake_hole_is_a_failure_and_its_goal_a_success():
    assert run_teacher(lake(INTO_A_HOLE), episodes=3).success_rate == 0.0
    assert run_teacher(lake(TO_GOAL), episodes=3).success_rate == 1.0


def test_wandering_on_the_lake_until_the_time_limit_is_a_failure():
    assert run_teacher(lake({}), episodes=2).success_rate == 0.0  # always left: stays put


def test_cartpole_succeeds_at_the_time_limit_and_fails_when_the_pole_falls():
    assert run_teacher(cartpole(), episodes=2).success_rate == 1.0  # env's TimeLimit, 500
    assert run_teacher(cartpole(max_steps=60), episodes=2).success_rate == 1.0  # max_steps
    assert run_teacher(cartpole(left=True), episodes=3).success_rate == 0.0


def test_a_learned_policy_is_judged_by_the_same_rule():
    run = run_cba(lake(TO_GOAL), episodes=3, seed=0)
    assert [e.success for e in run.episodes][-1] is True
    assert run_alone(run.policy, lake(TO_GOAL), episodes=2).success_rate == 1.0


def test_success_sees_the_final_steps_observation_and_reward():
    seen = []

    def success(observation, reward, terminated, truncated, info):
        seen.append((observation, reward, terminated, truncated))
        return observation == 15

    assert run_teacher(lake(TO_GOAL, success=success), episodes=1).success_rate == 1.0
    assert run_teacher(lake({}, success=success), episodes=1).success_rate == 0.0
    # the goal (state 15, reward 1, terminated); then cut off by max_steps: truncated
    assert seen == [(15, 1.0, True, False), (0, 0.0, False, True)]


def test_the_old_three_argument_success_is_refused_naming_the_new_signature():
    with pytest.raises(TypeError) as err:
        lake(TO_GOAL, success=lambda info, terminated, truncated: terminated)
    message = str(err.value)
    assert "success(observation, reward, terminated, truncated, info)" in message
    assert "(info, terminated, truncated)" in message and "the old" in message


def test_where_the_default_cannot_tell_it_warns_once_naming_the_parameter():
    class Push:  # MountainCar: push the way the car moves, which reaches the flag
        def __init__(self, env, rng):
            pass

        def reset(self):
            pass

        def demonstrate(self, state):
            return 2 if state[1] >= 0 else 0

        def correct(self, state, action):
            return None

    task = Task(
        name="mountain-car",
        make_env=lambda: gym.make("MountainCar-v0"),
        make_teacher=Push,
        actions=(0, 1, 2),
        max_steps=200,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = run_teacher(task, episodes=3)
    told = [w for w in caught if issubclass(w.category, SuccessRuleWarning)]
    assert len(told) == 1
    assert "Task(success=...)" in str(told[0].message) and "mountain-car" in str(told[0].message)
    assert result.success_rate == 0.0  # counted as failures, as the warning says
    said = Task(
        name="mountain-car",
        make_env=task.make_env,
        make_teacher=Push,
        actions=(0, 1, 2),
        max_steps=200,
        success=lambda observation, reward, terminated, truncated, info: terminated,
    )
    assert run_teacher(said, episodes=2).success_rate == 1.0


@pytest.mark.parametrize(
    ("rewards", "terminated", "info", "expected"),
    [
        ([0, 0, 1], True, {}, True),  # a goal
        ([0, 0, 0], True, {}, False),  # a hole
        ([1, 1, 1], True, {}, False),  # a pole that fell
        ([1, 1, 1], False, {}, True),  # a pole held to the time limit
        ([0.5, 0.4, -1], True, {}, False),  # a crash penalty
        ([-1, -1, -1], True, {}, None),  # a cost per step: goal or failure?
        ([-1, -1, 0], True, {}, True),  # the cost stops at the goal (Acrobot)
        ([0, 0, 1], True, {"is_success": False}, False),  # the environment's word first
    ],
)
def test_default_success(rewards, terminated, info, expected):
    assert default_success(rewards, terminated, not terminated, info) is expected
