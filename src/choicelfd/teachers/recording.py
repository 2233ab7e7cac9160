"""Recording a trial library: the simulated teacher demonstrating in the obstacle domain.

The paper's experiment (section VI) replays "50 complete demonstration trials" in random orders.
:func:`record_library` records such a library; :class:`~choicelfd.teachers.ReplayTeacher` answers
a learner from it, and :class:`~choicelfd.data.TrialLibrary` stores it. :func:`record_task_library`
records the same kind of library with the teacher of any :class:`~choicelfd.tasks.Task`
(a :class:`~choicelfd.data.task_library.TaskLibrary`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Hashable, Sequence
from typing import Any, Literal, Protocol

import numpy as np

from choicelfd.data.library import Step, Trial, TrialLibrary
from choicelfd.data.task_library import TaskLibrary
from choicelfd.envs import ENV_ID, MAX_EPISODE_STEPS, ObstacleAvoidanceEnv
from choicelfd.envs.domain import Action
from choicelfd.teachers.simulated import SimulatedTeacher

__all__ = ["record_library", "record_task_library"]

logger = logging.getLogger(__name__)


class RecordedTask(Protocol):
    """What :func:`record_task_library` needs of a task: a :class:`~choicelfd.tasks.Task` has it.

    Declared here so that the teachers, below the tasks, need not import them.
    """

    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def actions(self) -> Sequence[Hashable]: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def valid_actions(self) -> Any: ...
    def make_env(self) -> Any: ...
    def new_teacher(self, env: Any, rng: np.random.Generator) -> Any: ...
    def features(self, observation: Any) -> Any: ...
    def valid(self, env: Any) -> frozenset[Hashable] | None: ...
    def tolerated(self, env: Any) -> frozenset[Hashable] | None: ...
    def to_env(self, action: Any) -> Any: ...
    @property
    def succeeded(self) -> Callable[..., bool]: ...
    def name_of(self, action: Hashable) -> str: ...


def _xy(obs: Any) -> tuple[float, float]:
    return float(obs[0]), float(obs[1])


def _check_count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r} ({type(value).__name__})")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def record_library(
    n_trials: int = 50,
    seed: int = 0,
    *,
    sensor_noise: float | None = None,
    actuation_noise: float | None = None,
    strictness: Literal["lenient", "strict"] = "lenient",
    inconsistency: float = 1.0,
    teacher_noise: float = 0.0,
) -> TrialLibrary:
    """Record ``n_trials`` demonstration trials of the simulated teacher in the obstacle domain.

    Trial ``i`` draws its randomness from ``SeedSequence(seed, spawn_key=(i,))`` whatever
    ``n_trials`` is, so the first 50 trials of a 200-trial library are the 50-trial library.

    Parameters
    ----------
    n_trials : int, default 50
        The paper's library has 50 (section VI).
    seed : int, default 0
        Root seed (>= 0).
    sensor_noise, actuation_noise : float or None
        The environment's knobs (:class:`~choicelfd.envs.ObstacleAvoidanceEnv`); ``None`` keeps its
        defaults.
    strictness, inconsistency : see :class:`~choicelfd.teachers.SimulatedTeacher`
        ``strictness`` does not change the demonstrations, only what the teacher would correct; it
        is recorded in the config for the replay.
    teacher_noise : float, default 0.0
        The teacher's own perception noise, mm (``SimulatedTeacher(sensor_noise=...)``).

    Returns
    -------
    TrialLibrary

    Examples
    --------
    >>> from choicelfd.teachers import record_library
    >>> lib = record_library(n_trials=3, seed=0)
    >>> len(lib), lib.states.shape[1]
    (3, 2)
    """
    n_trials = _check_count(n_trials, "n_trials", 1)
    seed = _check_count(seed, "seed", 0)
    env_kwargs: dict[str, Any] = {}
    if sensor_noise is not None:
        env_kwargs["sensor_noise"] = sensor_noise
    if actuation_noise is not None:
        env_kwargs["actuation_noise"] = actuation_noise
    env = ObstacleAvoidanceEnv(**env_kwargs)
    teacher = SimulatedTeacher(
        env,
        strictness=strictness,
        inconsistency=inconsistency,
        sensor_noise=teacher_noise,
    )
    trials = []
    for i in range(n_trials):
        env_ss, teacher_ss = np.random.SeedSequence(seed, spawn_key=(i,)).spawn(2)
        env_seed = int(env_ss.generate_state(1)[0])
        teacher.reset(seed=int(teacher_ss.generate_state(1)[0]))
        obs, info = env.reset(seed=env_seed)
        steps = []
        terminated = truncated = False
        while not (terminated or truncated):
            action = Action(teacher.demonstrate(obs))  # type: ignore[arg-type]
            steps.append(Step(_xy(obs), info["true_state"], action, info["valid_actions"]))
            obs, _, terminated, _, info = env.step(action)
            truncated = len(steps) >= MAX_EPISODE_STEPS and not terminated
        side = env.committed_side
        trials.append(
            Trial(
                steps=tuple(steps),
                side=side,
                collided=info["collided"],
                passed=info["passed"],
                truncated=truncated,
                index=i,
                seed=env_seed,
                avoid_distance=teacher.avoid_distance,
                final_state=_xy(obs),
                final_true_state=info["true_state"],
            )
        )
        if info["collided"]:
            logger.warning("trial %d: the teacher collided with the post", i)
    config = {
        "env_id": ENV_ID,
        "n_trials": n_trials,
        "seed": seed,
        "env_kwargs": {k: float(v) for k, v in env_kwargs.items()},
        "strictness": strictness,
        "inconsistency": float(inconsistency),
        "teacher_noise": float(teacher_noise),
    }
    return TrialLibrary(tuple(trials), config)


def record_task_library(task: RecordedTask, n_trials: int = 50, seed: int = 0) -> TaskLibrary:
    """Record ``n_trials`` trials of ``task``'s own teacher driving its environment.

    At each step the teacher demonstrates at the state the robot sees (``task.features`` of the
    observation) and the oracle's valid and tolerated actions at the true state are recorded
    with it. Trial ``i`` draws its environment seed and its teacher's choices from
    ``SeedSequence(seed, spawn_key=(i,))`` whatever ``n_trials`` is, so the first trials of a
    longer library are the shorter library.

    Parameters
    ----------
    task : Task
        A task with an oracle (``valid_actions``).
    n_trials : int, default 50
    seed : int, default 0
        Root seed (>= 0).

    Returns
    -------
    TaskLibrary
    """
    n_trials = _check_count(n_trials, "n_trials", 1)
    seed = _check_count(seed, "seed", 0)
    if task.valid_actions is None:
        raise ValueError(
            f"task {task.name!r} has no oracle (valid_actions): a recorded library needs the "
            "valid actions of every step to replay and judge against"
        )
    env = task.make_env()
    trials = []
    try:
        for i in range(n_trials):
            env_ss, teacher_ss = np.random.SeedSequence(seed, spawn_key=(i,)).spawn(2)
            env_seed = int(env_ss.generate_state(1)[0])
            teacher = task.new_teacher(env, np.random.default_rng(teacher_ss))
            teacher.reset()
            obs, info = env.reset(seed=env_seed)
            states: list[np.ndarray] = []
            actions: list[Any] = []
            valid: list[frozenset[Any] | None] = []
            tolerated: list[frozenset[Any] | None] = []
            terminated = truncated = False
            rewards: list[float] = []
            while not (terminated or truncated) and len(actions) < task.max_steps:
                x = task.features(obs)
                valid.append(task.valid(env))
                tolerated.append(task.tolerated(env))
                action = teacher.demonstrate(x)
                states.append(np.asarray(x, dtype=np.float64))
                actions.append(action)
                obs, reward, terminated, truncated, info = env.step(task.to_env(action))
                rewards.append(float(reward))
            success = task.succeeded(obs, rewards, terminated, truncated, info)
            trials.append(
                {
                    "states": np.array(states),
                    "actions": actions,
                    "valid": valid,
                    "tolerated": tolerated,
                    "seed": env_seed,
                    "success": success,
                    "truncated": not terminated,
                }
            )
            if not success:
                logger.warning("trial %d: the teacher did not succeed on %s", i, task.name)
    finally:
        env.close()
    config = {
        "task": task.name,
        "description": task.description,
        "n_trials": n_trials,
        "seed": seed,
        "max_steps": task.max_steps,
        "action_names": [task.name_of(a) for a in task.actions],
    }
    return TaskLibrary(task.actions, trials, config)
