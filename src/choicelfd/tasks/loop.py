"""Confidence-Based Autonomy on any task: the robot drives, asks, and is corrected.

:func:`run_cba` runs whole episodes of a :class:`~choicelfd.tasks.Task` through a
:class:`~choicelfd.CBALearner`: at every step the robot decides; when it is not confident, or the
state is novel, it asks the teacher (Confident Execution); otherwise it acts and the teacher may
correct it (Corrective Demonstration). The action executed is the teacher's where the teacher
gave one. The result holds the learner (its ``policy_`` is the learned policy) and a log per
episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from sklearn.base import clone

from choicelfd.data.records import Source
from choicelfd.learner import CBALearner
from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks.base import Task

__all__ = ["CBARun", "EpisodeLog", "run_cba"]


@dataclass(frozen=True)
class EpisodeLog:
    """One training episode: its steps by source and whether it succeeded."""

    steps: int
    ce: int
    cd: int
    autonomous: int
    success: bool

    @property
    def demonstrations(self) -> int:
        """Requests answered plus corrections given."""
        return self.ce + self.cd


@dataclass
class CBARun:
    """What :func:`run_cba` returns.

    Attributes
    ----------
    learner : CBALearner
        The learner after the last episode; ``learner.policy_`` is the learned policy.
    episodes : list of EpisodeLog
    """

    learner: CBALearner
    episodes: list[EpisodeLog] = field(default_factory=list)

    @property
    def policy(self) -> ConfidencePolicy | None:
        """The learned policy (``None`` if no demonstration was ever given)."""
        return self.learner.policy_

    @property
    def demonstrations(self) -> int:
        """Demonstrations over all episodes."""
        return sum(e.demonstrations for e in self.episodes)


def run_cba(
    task: Task,
    policy: ConfidencePolicy | None = None,
    *,
    episodes: int = 20,
    seed: int = 0,
    learner: CBALearner | None = None,
) -> CBARun:
    """Teach ``task``'s teacher's policy to a robot by Confidence-Based Autonomy.

    Parameters
    ----------
    task : Task
    policy : ConfidencePolicy, optional
        The policy to train (cloned by the learner). Default: ``ConfidencePolicy`` seeded by
        ``seed``. A commitment rule that names no binding actions (``actions=None``) is given
        the task's (:meth:`Task.with_commitment`).
    episodes : int, default 20
    seed : int, default 0
        Seeds the episodes' starts, the teacher's choices and the robot's choices among an
        option's actions.
    learner : CBALearner, optional
        Continue teaching this learner (its teacher is replaced by the task's).

    Returns
    -------
    CBARun
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(f"episodes must be a positive int; got {episodes!r}")
    if policy is not None and learner is not None:
        raise ValueError("pass policy= or learner=, not both")
    ss = np.random.SeedSequence(seed)
    env_ss, teacher_ss, robot_ss = ss.spawn(3)
    env = task.make_env()
    teacher = task.new_teacher(env, np.random.default_rng(teacher_ss))
    if learner is None:
        robot_seed = int(robot_ss.generate_state(1)[0])
        if policy is None:
            policy = ConfidencePolicy(random_state=robot_seed)
        rule = getattr(policy, "commitment", None)
        if rule is not None and rule.actions is None:
            policy = task.with_commitment(clone(policy))
        learner = CBALearner(
            policy,
            teacher,
            actions=task.actions,
            random_state=robot_seed,
            action_names=task.named_actions,
        )
    else:
        learner.teacher = teacher
    run = CBARun(learner)
    for child in env_ss.spawn(int(episodes)):
        obs, info = env.reset(seed=int(child.generate_state(1)[0]))
        learner.reset()
        counts = {Source.CE: 0, Source.CD: 0, Source.AUTONOMOUS: 0}
        terminated = truncated = False
        rewards: list[float] = []
        while not (terminated or truncated) and len(rewards) < task.max_steps:
            record = learner.step(task.features(obs))
            counts[record.source] += 1
            obs, reward, terminated, truncated, info = env.step(task.to_env(record.action))
            rewards.append(float(reward))
        run.episodes.append(
            EpisodeLog(
                steps=len(rewards),
                ce=counts[Source.CE],
                cd=counts[Source.CD],
                autonomous=counts[Source.AUTONOMOUS],
                success=task.succeeded(obs, rewards, terminated, truncated, info),
            )
        )
    env.close()
    return run
