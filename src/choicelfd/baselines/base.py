"""What every teaching method is: its record of a run, its interface, and its deployment.

A :class:`Method` decides who acts at each step of a training episode and what the teacher
gives; :func:`~choicelfd.baselines.teach` runs it and returns a :class:`TeachingRun`. After
teaching, a method's :class:`Deployment` acts with its own gate. The aggregating methods
(behavioural cloning and the DAgger family) share one base that refits a classifier on every
label so far.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from choicelfd.baselines.effort import Effort, total_effort
from choicelfd.baselines.models import (
    ActionClassifier,
)
from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks.base import Task

__all__ = ["Checkpoint", "Deployment", "EpisodeRecord", "Method", "PolicyDeployment", "TeachingRun"]


# -- the record of a run ---------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeRecord:
    """One training episode: the kind of each step and whether it succeeded."""

    kinds: tuple[str, ...]
    success: bool
    effort: Effort


@dataclass(frozen=True)
class Checkpoint:
    """The policy after ``episode`` training episodes, judged alone on held-out starts.

    ``effort`` is the teacher's cumulative effort up to then; ``successes`` the outcome of each
    held-out episode (the same starts for every method with the same seed).
    """

    episode: int
    effort: Effort
    successes: tuple[bool, ...]
    wrong_share: float
    wrong_share_tolerated: float
    asked_share: float

    @property
    def success_rate(self) -> float:
        return sum(self.successes) / len(self.successes) if self.successes else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {
            "episode": self.episode,
            **self.effort.to_dict(),
            "success_rate": self.success_rate,
            "successes": [bool(s) for s in self.successes],
            "wrong_share": self.wrong_share,
            "wrong_share_tolerated": self.wrong_share_tolerated,
            "asked_share": self.asked_share,
        }


@dataclass
class TeachingRun:
    """What :func:`teach` returns: the episodes, the checkpoints and the method's own figures."""

    method: str
    seed: int
    episodes: list[EpisodeRecord] = field(default_factory=list)
    checkpoints: list[Checkpoint] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    policy: Any = None

    @property
    def effort(self) -> Effort:
        """The teacher's effort over all training episodes."""
        return total_effort(e.effort for e in self.episodes)

    @property
    def rohe(self) -> float:
        """Fleet-DAgger's return on human effort, for one robot and one teacher.

        Hoque et al. (CoRL 2022) define ROHE as the fleet's cumulative reward over ``1 +`` the
        cumulative human effort; with one robot, one teacher and the task's success as the
        reward it is the training episodes' successes over ``1 +`` the teacher-involved steps.
        """
        return sum(e.success for e in self.episodes) / (1 + self.effort.labels)


# -- the methods -------------------------------------------------------------------------------


class Method:
    """A way of teaching: who acts at each step, what the teacher gives, when the robot learns.

    Subclasses implement :meth:`begin`, :meth:`act` and :meth:`policy`, and may implement
    :meth:`start_episode` and :meth:`end_episode`. ``monitors`` says whether the teacher must
    watch every step (it may label or correct at will) or only when the robot asks.
    """

    name: str = "method"
    monitors: bool = True

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        """Set up for ``task`` with ``teacher``; ``robot`` seeds the robot's own randomness."""
        self.task = task
        self.teacher = teacher
        self.seed = int(robot.generate_state(1)[0])
        self.X: list[NDArray[np.float64]] = []
        self.y: list[Hashable] = []

    def start_episode(self, episode: int) -> None:
        """A new training episode (the ``episode``-th, from 0) begins: reset the teacher."""
        reset = getattr(self.teacher, "reset", None)
        if callable(reset):
            reset()

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        """The action executed at state ``x`` and the kind of the step."""
        raise NotImplementedError

    def executed(self, action: Hashable) -> None:
        """``action`` was executed (after :meth:`act`)."""

    def end_episode(self, success: bool) -> None:
        """The episode ended (``success`` as the task judges it)."""

    def policy(self) -> Any:
        """The policy learned so far (``None`` before any data)."""
        raise NotImplementedError

    def info(self) -> dict[str, Any]:
        """The method's own figures (JSON-able)."""
        return {}

    def deployment(self, rng: np.random.Generator) -> Deployment | None:
        """The policy learned so far at work with the method's own gate (``None``: no policy).

        By default the robot acts alone at every step (a method without a gate); ``rng`` draws
        among an option class's actions.
        """
        policy = self.policy()
        return None if policy is None else PolicyDeployment(policy, rng)

    def label(self, x: NDArray[np.float64], action: Hashable) -> None:
        self.X.append(np.array(x, dtype=np.float64))
        self.y.append(action)


class Deployment:
    """A learned policy at work and no longer learning: at each step it acts alone or asks.

    :meth:`step` returns the action executed at a state and whether the robot chose it alone;
    where it asks, the teacher's demonstration is executed, and nothing is learned from it.
    """

    def start(self) -> None:
        """A new episode begins."""

    def step(self, x: NDArray[np.float64], teacher: Any) -> tuple[Hashable, bool]:
        """The action executed at ``x`` and whether the robot took it alone."""
        raise NotImplementedError

    def executed(self, action: Hashable) -> None:
        """``action`` was executed (after :meth:`step`)."""


class PolicyDeployment(Deployment):
    """A fitted policy at work: a :class:`~choicelfd.ConfidencePolicy` or any ``predict``.

    A :class:`~choicelfd.ConfidencePolicy` keeps its commitment through an episode; with
    ``gated`` the robot asks where its decision is not autonomous (Confident Execution's gate),
    otherwise it takes the policy's action everywhere, as a classifier does.
    """

    def __init__(self, policy: Any, rng: np.random.Generator, *, gated: bool = False) -> None:
        self.policy = policy
        self.gated = gated
        self._episode = policy.episode(rng) if isinstance(policy, ConfidencePolicy) else None

    def start(self) -> None:
        if self._episode is not None:
            self._episode.reset()

    def propose(self, x: NDArray[np.float64]) -> tuple[Hashable, bool]:
        """The policy's action at ``x`` and whether its own gate lets it act alone there."""
        if self._episode is not None:
            d = self._episode.decide(x)
            return d.action, d.autonomous
        a = self.policy.predict(x[None, :])[0]
        return (a.item() if isinstance(a, np.generic) else a), True

    def step(self, x: NDArray[np.float64], teacher: Any) -> tuple[Hashable, bool]:
        action, alone = self.propose(x)
        if self.gated and not alone:
            return teacher.demonstrate(x), False
        return action, True

    def executed(self, action: Hashable) -> None:
        if self._episode is not None:
            self._episode.executed(action)


class _Aggregating(Method):
    """A method that aggregates labelled states and refits its policy after every episode.

    ``model="classifier"``: the policy is the classifier's most probable action
    (:class:`~choicelfd.baselines.models.ActionClassifier`), as the published methods act.
    ``model="policy"``: it is Confident Execution's own acting policy without its gate, a
    :class:`~choicelfd.ConfidencePolicy` without option classes fitted on the same labels,
    whose action in a state far from every label is that of the nearest labels
    (``novel_action="neighbours"``); the comparison with Confident Execution is then of the
    gating and labelling alone.
    """

    def __init__(self, classifier: Any = None, *, model: str = "classifier") -> None:
        if model not in ("classifier", "policy"):
            raise ValueError(f"model must be 'classifier' or 'policy'; got {model!r}")
        self.classifier = classifier
        self.model_kind = model

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.model: Any = None
        self.commitment: Hashable | None = None
        self.choice_rng = np.random.default_rng(np.random.SeedSequence([self.seed, 1]))

    def fit(self) -> None:
        if not self.y:
            return
        X = np.vstack(self.X)
        if self.model_kind == "policy":
            self.model = ConfidencePolicy(
                options=None, classifier=self.classifier, random_state=self.seed
            )
            self.model.set_params(commitment__actions=self.task.binding_actions)
            self.model.fit(X, self.y)
        else:
            self.model = ActionClassifier(self.task.actions, self.classifier, seed=self.seed)
            self.model.fit(X, self.y)

    def start_episode(self, episode: int) -> None:
        super().start_episode(episode)
        self.commitment = None

    def executed(self, action: Hashable) -> None:
        if isinstance(self.model, ConfidencePolicy):
            self.commitment = self.model.next_commitment(self.commitment, action)

    def end_episode(self, success: bool) -> None:
        self.fit()

    def propose(self, x: NDArray[np.float64]) -> Hashable:
        if isinstance(self.model, ConfidencePolicy):
            return self.model.decide(x, commitment=self.commitment, rng=self.choice_rng).action
        a = self.model.predict(x[None, :])[0]
        return a.item() if isinstance(a, np.generic) else a

    def policy(self) -> Any:
        return self.model


class _Warmed(_Aggregating):
    """An aggregating method that starts from ``warmup`` trials the teacher performs (as BC)."""

    def __init__(
        self, classifier: Any = None, *, warmup: int = 1, model: str = "classifier"
    ) -> None:
        super().__init__(classifier, model=model)
        if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
            raise ValueError(f"warmup must be an int >= 0; got {warmup!r}")
        self.warmup = warmup

    def start_episode(self, episode: int) -> None:
        super().start_episode(episode)
        self.warming = episode < self.warmup or self.model is None

    def demonstrate(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        return a, "label"
