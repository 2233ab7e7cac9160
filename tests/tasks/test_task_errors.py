"""Common mistakes in a Task are refused when it is made, naming the argument and the fix."""

from __future__ import annotations

import gymnasium as gym
import pytest

from choicelfd.tasks import Task, run_cba


class Teacher:
    def __init__(self, env, rng):
        self.env = env

    def reset(self):
        pass

    def demonstrate(self, state):
        return 1

    def correct(self, state, action):
        return None


class _Answers:
    """A teacher's demonstrate and correct, without reset."""

    def demonstrate(self, state):
        return 0

    def correct(self, state, action):
        return None


def _task(**kwargs) -> Task:
    args = {
        "name": "cartpole",
        "make_env": lambda: gym.make("CartPole-v1"),
        "make_teacher": Teacher,
        "actions": (0, 1),
    }
    return Task(**{**args, **kwargs})


def test_named_actions_without_to_env_are_refused():
    with pytest.raises(TypeError) as err:
        _task(actions=("LEFT", "RIGHT"))
    message = str(err.value)
    assert "('LEFT', 'RIGHT')" in message and "to_env" in message and "int(action)" in message
    assert "action_names=" in message
    task = _task(actions=("LEFT", "RIGHT"), to_env={"LEFT": 0, "RIGHT": 1}.__getitem__)
    assert task.to_env("RIGHT") == 1


def test_a_one_argument_make_teacher_is_told_the_second_is_rng():
    class OneArgument(_Answers):
        def __init__(self, env):
            pass

        def reset(self):
            pass

    with pytest.raises(TypeError) as err:
        _task(make_teacher=OneArgument)
    message = str(err.value)
    assert "make_teacher(env, rng)" in message and "numpy.random.Generator" in message
    assert "OneArgument(env)" in message
    with pytest.raises(TypeError, match=r"make_teacher\(env, rng\).*got .*\(env\)"):
        _task(make_teacher=lambda env: Teacher(env, None))


def test_a_teacher_class_without_reset_is_refused_when_the_task_is_made():
    class NoReset(_Answers):
        def __init__(self, env, rng):
            pass

    with pytest.raises(TypeError) as err:
        _task(make_teacher=NoReset)
    assert "reset()" in str(err.value) and "NoReset has no reset()" in str(err.value)


def test_a_factory_whose_teacher_lacks_reset_is_refused_before_the_first_step():
    class NoReset(_Answers):
        pass

    task = _task(make_teacher=lambda env, rng: NoReset())
    with pytest.raises(TypeError, match=r"the teacher make_teacher returned \(NoReset\) has no"):
        run_cba(task, episodes=1)
