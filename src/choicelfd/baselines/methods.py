"""Ways to teach a task, in one harness: who acts at each step, and what the teacher gives.

Every method runs through :func:`teach`: the same training episodes (the same starts for the
same seed, drawn as :func:`~choicelfd.tasks.run_cba` draws them), the same teacher, the same
classifier family, and every step logged with its kind (:mod:`choicelfd.baselines.effort`).
At the checkpoints the policy learned so far is judged alone on held-out starts
(:func:`~choicelfd.tasks.run_alone`), which gives the learning curve of success alone against
teacher effort.

The methods (each a :class:`Method`; :data:`METHODS` names them):

- :class:`BehaviouralCloning`: the teacher's own trials, every step labelled;
- :class:`DAgger`: the teacher labels every visited state, a mixture of teacher and robot acts;
- :class:`HGDAgger`: the robot acts, the teacher takes over when it would not accept its action;
- :class:`ThriftyDAgger`: the robot asks when novelty or risk exceeds a quantile threshold;
- :class:`ConformalGate`: the robot asks unless its conformal prediction set holds one action
  (KnowNo);
- :class:`ConfidentExecution`: Confidence-Based Autonomy (the paper's loop,
  :class:`~choicelfd.CBALearner`), with one threshold per decision boundary or a single fixed
  one, with or without option classes.

The first four fit the same classifier as Confident Execution. By default
(``model="classifier"``) they act with its most probable action, as the published methods do;
with ``model="policy"`` they act with Confident Execution's own policy without its gate (a
:class:`~choicelfd.ConfidencePolicy` without option classes, which in a state far from every
label takes the nearest labels' action), so that only the gating and labelling differ.

After teaching, :func:`evaluate_deployed` puts a method's final policy to work with its own gate
(:meth:`Method.deployment`): on held-out starts it acts alone where its gate lets it and the
teacher acts where it asks, and the oracle judges the steps it took alone.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Real
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from sklearn.base import clone

from choicelfd._extras import require
from choicelfd.baselines.effort import Effort, count_effort, total_effort
from choicelfd.baselines.gate import QuantileGate
from choicelfd.baselines.models import (
    ActionClassifier,
    BaggedEnsemble,
    CodeClassifier,
    SingleThresholdPolicy,
)
from choicelfd.data.records import Source
from choicelfd.learner import CBALearner
from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks.base import Task
from choicelfd.tasks.evaluate import run_alone, run_teacher

__all__ = [
    "METHODS",
    "BehaviouralCloning",
    "Checkpoint",
    "ConfidentExecution",
    "ConformalGate",
    "DAgger",
    "Deployment",
    "EpisodeRecord",
    "HGDAgger",
    "Method",
    "TeachingRun",
    "ThriftyDAgger",
    "evaluate_alone",
    "evaluate_deployed",
    "make_method",
    "teach",
]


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


class BehaviouralCloning(_Aggregating):
    """Behavioural cloning from the teacher's own trials (the offline effort floor per trial).

    The teacher performs every training episode and every step is a label; the robot's policy
    is the classifier fitted on all of them (Pomerleau 1989; the supervised baseline of Ross,
    Gordon & Bagnell 2011).
    """

    name = "bc"

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        return a, "label"


def exponential_beta(p: float) -> Callable[[int], float]:
    """DAgger's ``beta_i = p ** i`` for round ``i`` from 0 (Ross, Gordon & Bagnell 2011)."""
    return lambda i: float(p) ** i


def linear_beta(rampdown_rounds: int) -> Callable[[int], float]:
    """The ``imitation`` library's ``LinearBetaSchedule``: 1 falling linearly to 0."""
    return lambda i: min(1.0, max(0.0, (rampdown_rounds - i) / rampdown_rounds))


class DAgger(_Aggregating):
    """DAgger: the teacher labels every state the robot visits (Ross, Gordon & Bagnell 2011).

    In round ``i`` (one round per training episode) the executed action is the teacher's with
    probability ``beta_i`` and the robot's otherwise; the teacher labels every visited state
    whoever acted, and the classifier is refitted on the aggregate after the round. With no
    policy yet (round 0, ``beta_0 = 1``) the teacher acts.

    Parameters
    ----------
    classifier : estimator, optional
    beta : {"exponential", "linear"}, default "exponential"
        ``"exponential"``: ``beta_i = p ** i`` (the paper's suggestion); ``"linear"``: the
        ``imitation`` library's ``LinearBetaSchedule(rampdown_rounds)``.
    p : float, default 0.5
    rampdown_rounds : int, default 15
        The ``imitation`` library's default.
    model : {"classifier", "policy"}, default "classifier"
        The robot's policy (module docstring): the classifier's most probable action, or
        Confident Execution's acting policy without its gate.
    """

    name = "dagger"

    def __init__(
        self,
        classifier: Any = None,
        *,
        beta: str = "exponential",
        p: float = 0.5,
        rampdown_rounds: int = 15,
        model: str = "classifier",
    ) -> None:
        super().__init__(classifier, model=model)
        if beta not in ("exponential", "linear"):
            raise ValueError(f"beta must be 'exponential' or 'linear'; got {beta!r}")
        if not 0.0 <= float(p) <= 1.0:
            raise ValueError(f"p must be in [0, 1]; got {p!r}")
        if isinstance(rampdown_rounds, bool) or int(rampdown_rounds) < 1:
            raise ValueError(f"rampdown_rounds must be an int >= 1; got {rampdown_rounds!r}")
        self.beta = beta
        self.p = p
        self.rampdown_rounds = rampdown_rounds
        self._schedule = (
            exponential_beta(p) if beta == "exponential" else linear_beta(int(rampdown_rounds))
        )

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.rng = np.random.default_rng(robot.spawn(1)[0])
        self.round = 0
        self.teacher_steps = 0

    def start_episode(self, episode: int) -> None:
        super().start_episode(episode)
        self.round = episode
        self.beta_now = self._schedule(episode)

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        if self.model is None or self.rng.random() < self.beta_now:
            self.teacher_steps += 1
            return a, "label"
        return self.propose(x), "label"

    def info(self) -> dict[str, Any]:
        return {"teacher_acted_steps": self.teacher_steps}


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


class HGDAgger(_Warmed):
    """HG-DAgger: the teacher takes over when it sees fit (Kelly et al., ICRA 2019).

    After ``warmup`` trials the teacher performs, the robot acts and the teacher watches. When
    the robot proposes an action the teacher would not accept (its ``correct`` returns another
    action), the teacher takes over: it acts, and every step it is in control is a label. It
    hands control back once the robot's proposal has been acceptable for ``handback``
    consecutive steps. The classifier is refitted after every episode on all labels.

    Parameters
    ----------
    classifier : estimator, optional
    warmup : int, default 1
    handback : int, default 1
        Consecutive acceptable proposals before the teacher hands back (1: at the first).
    """

    name = "hg-dagger"

    def __init__(
        self,
        classifier: Any = None,
        *,
        warmup: int = 1,
        handback: int = 1,
        model: str = "classifier",
    ) -> None:
        super().__init__(classifier, warmup=warmup, model=model)
        if isinstance(handback, bool) or not isinstance(handback, int) or handback < 1:
            raise ValueError(f"handback must be an int >= 1; got {handback!r}")
        self.handback = handback

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.takeovers = 0

    def start_episode(self, episode: int) -> None:
        super().start_episode(episode)
        self.in_control = False
        self.acceptable_run = 0

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        if self.warming:
            return self.demonstrate(x)
        proposal = self.propose(x)
        fix = self.teacher.correct(x, proposal)
        if fix is not None and fix != proposal:
            if not self.in_control:
                self.takeovers += 1
            self.in_control, self.acceptable_run = True, 0
            self.label(x, fix)
            return fix, "correction"
        if self.in_control:
            self.acceptable_run += 1
            if self.acceptable_run < self.handback:
                a = self.teacher.demonstrate(x)
                self.label(x, a)
                return a, "correction"
            self.in_control = False
        return proposal, "auto"

    def info(self) -> dict[str, Any]:
        return {"takeovers": self.takeovers}


class _Safety:
    """ThriftyDAgger's risk estimate without a network: a nearest-neighbour Monte Carlo Q.

    ThriftyDAgger learns ``Q_R(s, a)``, the discounted probability of reaching the goal from
    ``s`` after ``a``, from the transitions of every episode (reward 1 at success). Here the
    estimate at ``(s, a)`` is the mean discounted return ``gamma ** (steps to the end) *
    success`` of the ``k`` nearest states where ``a`` was executed; with no such state, the
    authors' a-priori guess 0.5.
    """

    def __init__(self, n_actions: int, gamma: float, k: int) -> None:
        self.gamma, self.k = float(gamma), int(k)
        self.states: list[list[NDArray[np.float64]]] = [[] for _ in range(n_actions)]
        self.returns: list[list[float]] = [[] for _ in range(n_actions)]
        self.trees: list[tuple[cKDTree, NDArray[np.float64]] | None] = [None] * n_actions
        self.episode: list[tuple[NDArray[np.float64], int]] = []

    def record(self, x: NDArray[np.float64], a: int) -> None:
        self.episode.append((np.array(x, dtype=np.float64), a))

    def end_episode(self, success: bool) -> None:
        n = len(self.episode)
        for t, (x, a) in enumerate(self.episode):
            self.states[a].append(x)
            self.returns[a].append(self.gamma ** (n - 1 - t) * float(success))
        self.episode = []
        self.trees = [
            (cKDTree(np.vstack(s)), np.asarray(r)) if s else None
            for s, r in zip(self.states, self.returns, strict=True)
        ]

    def __call__(self, x: NDArray[np.float64], a: int) -> float:
        tree = self.trees[a]
        if tree is None:
            return 0.5
        k = min(self.k, tree[1].size)
        _, idx = tree[0].query(x, k=k)
        return float(np.mean(tree[1][np.atleast_1d(idx)]))


class ThriftyDAgger(_Warmed):
    """ThriftyDAgger-style gating: the robot asks on novelty or risk (Hoque et al., CoRL 2021).

    After ``warmup`` trials the teacher performs, the robot acts; a bagged ensemble
    (:class:`~choicelfd.baselines.models.BaggedEnsemble`) of the same classifier is fitted
    beside its policy. The robot hands control to the teacher
    when the state is novel (``novelty="ensemble"``: the members' disagreement;
    ``"distance"``: the distance to the nearest labelled state) above a threshold, or, if
    ``risk``, when the estimated probability of success of its action is below one. The
    thresholds are set as the authors' code does: from ``target_rate`` as quantiles of the
    estimates seen so far at robot-controlled states, recalibrated after every episode
    (:class:`~choicelfd.baselines.gate.QuantileGate`); the initial novelty threshold from the
    warm-up data. The teacher labels every state while it is in control and hands back when
    the robot's proposal equals its own action (the discrete form of the authors' "action
    discrepancy below its mean on the data") and, with ``risk``, the proposal's estimated
    success reaches the median estimate (at or above it: these estimates tie often). The
    teacher does not watch the robot otherwise.

    The authors' robot acts with the ensemble's mean; here, by default, it acts with the single
    classifier every other method fits (``act_with="single"``), so that only the gate differs:
    with a few dozen labels, mixtures fitted on bootstrap resamples disagree widely, and their
    mean walked into the post where the single fit did not. ``act_with="ensemble"`` is the
    authors' choice.

    Parameters
    ----------
    classifier : estimator, optional
    target_rate : float, default 0.05
        The target share of robot-controlled states at which the robot asks (per gate).
    novelty : {"ensemble", "distance"}, default "ensemble"
    risk : bool, default True
    n_members : int, default 5
        The authors' default ensemble size.
    gamma : float, default 0.9999
        Discount of the risk estimate (the authors' default).
    neighbours : int, default 5
        Neighbours of the risk estimate.
    act_with : {"single", "ensemble"}, default "single"
    warmup : int, default 1
    """

    name = "thrifty"
    monitors = False

    def __init__(
        self,
        classifier: Any = None,
        *,
        target_rate: float = 0.05,
        novelty: str = "ensemble",
        risk: bool = True,
        n_members: int = 5,
        gamma: float = 0.9999,
        neighbours: int = 5,
        act_with: str = "single",
        warmup: int = 1,
        model: str = "classifier",
    ) -> None:
        super().__init__(classifier, warmup=warmup, model=model)
        if novelty not in ("ensemble", "distance"):
            raise ValueError(f"novelty must be 'ensemble' or 'distance'; got {novelty!r}")
        if act_with not in ("single", "ensemble"):
            raise ValueError(f"act_with must be 'single' or 'ensemble'; got {act_with!r}")
        self.act_with = act_with
        QuantileGate(target_rate)  # validates target_rate
        self.target_rate = target_rate
        self.novelty = novelty
        self.risk = risk
        self.n_members = n_members
        self.gamma = gamma
        self.neighbours = neighbours

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.novelty_gate = QuantileGate(self.target_rate)
        self.risk_gate = QuantileGate(self.target_rate, initial=1.0 - 0.48)
        self.back_threshold = 0.495  # the authors' a-priori switch-back safety
        self.safety = _Safety(len(task.actions), self.gamma, self.neighbours)
        self._index = {a: i for i, a in enumerate(task.actions)}
        self.switches = {"to_teacher_novelty": 0, "to_teacher_risk": 0, "to_robot": 0}
        self._tree: cKDTree | None = None

    def fit(self) -> None:
        if not self.y:
            return
        X = np.vstack(self.X)
        self.ensemble = BaggedEnsemble(
            self.task.actions, self.classifier, self.n_members, self.seed
        ).fit(X, self.y)
        if self.act_with == "ensemble":
            self.model = self.ensemble
        else:
            super().fit()
        self._tree = cKDTree(X)

    def novelty_of(self, x: NDArray[np.float64]) -> float:
        if self.novelty == "ensemble":
            return float(self.ensemble.disagreement(x[None, :])[0])
        assert self._tree is not None
        return float(self._tree.query(x, k=1)[0])

    def start_episode(self, episode: int) -> None:
        super().start_episode(episode)
        self.in_control = False

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        if self.warming:
            a, kind = self.demonstrate(x)
            self.safety.record(x, self._index[a])
            return a, kind
        proposal = self.propose(x)
        if not self.in_control:
            nov = self.novelty_of(x)
            risk = 1.0 - self.safety(x, self._index[proposal]) if self.risk else 0.0
            self.novelty_gate.observe(nov)
            if self.risk:
                self.risk_gate.observe(risk)
            if self.novelty_gate.opens(nov):
                self.switches["to_teacher_novelty"] += 1
                self.in_control = True
            elif self.risk and self.risk_gate.opens(risk):
                self.switches["to_teacher_risk"] += 1
                self.in_control = True
            else:
                self.safety.record(x, self._index[proposal])
                return proposal, "auto"
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        self.safety.record(x, self._index[a])
        safe = not self.risk or self.safety(x, self._index[proposal]) >= self.back_threshold
        if proposal == a and safe:
            self.in_control = False
            self.switches["to_robot"] += 1
        return a, "request"

    def end_episode(self, success: bool) -> None:
        warmed_up = self.model is None
        self.safety.end_episode(success)
        self.fit()
        if warmed_up and self.model is not None:
            # the initial novelty threshold, from the data (the authors use held-out data)
            X = np.vstack(self.X)
            if self.novelty == "ensemble":
                values = self.ensemble.disagreement(X).tolist()
            else:
                assert self._tree is not None
                d, _ = self._tree.query(X, k=2)
                values = d[:, -1].tolist()
            self.novelty_gate.calibrate_on(values)
        self.novelty_gate.recalibrate()
        if self.risk and len(self.risk_gate.values) > self.risk_gate.min_count:
            self.risk_gate.recalibrate()
            safeties = sorted(1.0 - r for r in self.risk_gate.values)
            self.back_threshold = safeties[int(0.5 * len(safeties))]

    def info(self) -> dict[str, Any]:
        return {
            "interventions": self.switches["to_teacher_novelty"] + self.switches["to_teacher_risk"],
            **self.switches,
            "novelty_threshold": self.novelty_gate.threshold,
            "risk_threshold": self.risk_gate.threshold if self.risk else None,
        }

    def deployment(self, rng: np.random.Generator) -> Deployment | None:
        """The final gates at work: their thresholds, risk estimates and hand-back frozen."""
        return None if self.model is None else _ThriftyDeployment(self, rng)


class _ThriftyDeployment(PolicyDeployment):
    """ThriftyDAgger's switching (:meth:`ThriftyDAgger.act`) without learning or recalibrating."""

    def __init__(self, method: ThriftyDAgger, rng: np.random.Generator) -> None:
        super().__init__(method.model, rng)
        self.method = method

    def start(self) -> None:
        super().start()
        self.in_control = False

    def step(self, x: NDArray[np.float64], teacher: Any) -> tuple[Hashable, bool]:
        m = self.method
        proposal, _ = self.propose(x)
        if not self.in_control:
            risk = 1.0 - m.safety(x, m._index[proposal]) if m.risk else 0.0
            if not (m.novelty_gate.opens(m.novelty_of(x)) or (m.risk and m.risk_gate.opens(risk))):
                return proposal, True
            self.in_control = True
        a = teacher.demonstrate(x)
        safe = not m.risk or m.safety(x, m._index[proposal]) >= m.back_threshold
        if proposal == a and safe:
            self.in_control = False
        return a, False


class ConformalGate(_Warmed):
    """A KnowNo-style conformal gate: the robot asks unless its prediction set holds one action.

    KnowNo (Ren et al., CoRL 2023, "Robots that ask for help") builds the conformal prediction
    set of the robot's options at level ``1 - alpha`` and asks for help whenever the set holds
    more than one. Here, after ``warmup`` trials the teacher performs, the robot builds at each
    state the set of actions at level ``1 - alpha`` with MAPIE's ``CrossConformalClassifier``
    over the classifier every other method fits
    (:class:`~choicelfd.baselines.models.CodeClassifier`). It acts with the set's one action;
    it asks when the set holds several actions (it cannot tell which is meant) or none (with
    ``"lac"``: no action is probable enough, the state is unlike the labelled ones). The
    teacher's answer is labelled, and the sets are rebuilt after every episode, as the other
    aggregating methods refit.

    **Calibration while labels arrive only where the robot asks.** Conformal sets need scores of
    labelled states the classifier did not fit. The only labels are the teacher's: the warm-up
    trials and the states where the robot asked (and, with ``correct``, its corrections). The
    gate does not set a share of them aside for calibration: every label costs the teacher
    effort that is being measured, and a held-out label is one the classifier never learns
    from. It scores every label out of fold instead (cross-conformal: ``folds`` folds, the
    classifier refitted without each). The folds are contiguous in the order the labels arrived,
    not shuffled: consecutive states of a trial are near-duplicates, and a label scored by a
    model that saw its neighbours would look easier than a new state is. Sets at a new state
    average the fold models' probabilities (``aggregation="mean"``, MAPIE's default) or follow
    the cross-validation rule of Romano, Sesia & Candès (2020; ``"crossval"``), which covers at
    ``1 - 2 alpha`` for exchangeable data.

    **What this does not guarantee.** After the warm-up the labels are not exchangeable with the
    states where the robot acts: they come from where it asked, where its set was ambiguous or
    empty. Scores there are larger than at the states it acts in, so the quantile and the sets
    are larger than exchangeable data would give, and the gate errs towards asking.
    ConformalDAgger (Zhao et al., ICLR 2025) keeps coverage under intermittent labels by tracking
    the quantile online and weighting each label by the inverse of its chance of being given;
    that needs every state to have a known, non-zero chance of a label, which a gate that never
    asks where it is sure does not give (and corrections arrive only where the robot was wrong,
    the opposite bias). The wrong rate of the autonomous steps, measured on held-out starts by
    :func:`evaluate_deployed`, says how far the stated level holds.

    Until there are enough labels for the level (MAPIE needs at least
    ``max(1 / alpha, 1 / (1 - alpha))`` scores; before that the conformal quantile is
    unbounded), the set is every action and the robot asks.

    Parameters
    ----------
    classifier : estimator, optional
    alpha : float in (0, 1), default 0.1
        The miscoverage level: the set misses the teacher's action with probability at most
        ``alpha`` (MAPIE's ``confidence_level = 1 - alpha``). A larger ``alpha`` gives smaller
        sets, and the robot asks less.
    conformity_score : {"lac", "aps"}, default "lac"
        MAPIE's score: ``"lac"`` keeps every action whose probability is at least ``1 - q`` (a
        set may be empty); ``"aps"`` adds actions by decreasing probability until their total
        reaches ``q`` (never empty). MAPIE defines ``"aps"`` for three actions or more: while
        only two have been demonstrated, the sets are ``"lac"``'s (``info()["lac_fits"]``
        counts those fits).
    folds : int >= 2 or cross-validation splitter, default 5
        Cross-conformal folds, contiguous in the labels' order (fewer while there are fewer
        labels); a scikit-learn splitter (e.g. ``KFold(5, shuffle=True, random_state=0)``) is
        used as given.
    aggregation : {"mean", "crossval"}, default "mean"
        MAPIE's ``agg_scores``.
    correct : bool, default False
        Whether the teacher watches the robot's own actions and corrects them (as Corrective
        Demonstration and HG-DAgger do). By default it attends only when the robot asks, as in
        KnowNo and ThriftyDAgger.
    warmup : int, default 1
    """

    name = "conformal"
    alpha: float
    conformity_score: str
    folds: int | Any
    aggregation: str
    correct: bool

    def __init__(
        self,
        classifier: Any = None,
        *,
        alpha: float = 0.1,
        conformity_score: str = "lac",
        folds: int | Any = 5,
        aggregation: str = "mean",
        correct: bool = False,
        warmup: int = 1,
    ) -> None:
        super().__init__(classifier, warmup=warmup)
        if isinstance(alpha, bool) or not isinstance(alpha, Real) or not 0.0 < float(alpha) < 1.0:
            raise ValueError(f"alpha must be a number in (0, 1); got {alpha!r}")
        if conformity_score not in ("lac", "aps"):
            raise ValueError(f"conformity_score must be 'lac' or 'aps'; got {conformity_score!r}")
        splitter = hasattr(folds, "split") and hasattr(folds, "get_n_splits")
        if not splitter and (isinstance(folds, bool) or not isinstance(folds, int) or folds < 2):
            raise ValueError(
                f"folds must be an int >= 2 or a cross-validation splitter; got {folds!r}"
            )
        if aggregation not in ("mean", "crossval"):
            raise ValueError(f"aggregation must be 'mean' or 'crossval'; got {aggregation!r}")
        if not isinstance(correct, bool):
            raise TypeError(f"correct must be True or False; got {correct!r}")
        require("mapie", "the conformal gate (method 'conformal')")
        self.alpha = float(alpha)
        self.conformity_score = conformity_score
        self.folds = folds
        self.aggregation = aggregation
        self.correct = correct
        self.monitors = correct

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.conformal: Any = None
        self._index = {a: i for i, a in enumerate(task.actions)}
        self._set_codes = np.zeros(0, dtype=np.intp)
        self.asked = {"several": 0, "none": 0, "uncalibrated": 0}
        self.lac_fits = 0

    def fit(self) -> None:
        super().fit()  # the classifier fitted on every label: the policy judged alone
        self.conformal = None
        n = len(self.y)
        if n == 0 or n < max(1.0 / self.alpha, 1.0 / (1.0 - self.alpha)):
            return
        from mapie.classification import CrossConformalClassifier
        from sklearn.model_selection import KFold

        codes = np.array([self._index[a] for a in self.y], dtype=np.intp)
        self._set_codes = np.unique(codes)  # MAPIE's classes: the sets' columns
        score = self.conformity_score if self._set_codes.size > 2 else "lac"
        self.lac_fits += score != self.conformity_score
        self.conformal = CrossConformalClassifier(
            CodeClassifier(self.classifier, self.seed),
            confidence_level=1.0 - self.alpha,
            conformity_score=score,
            cv=KFold(min(self.folds, n)) if isinstance(self.folds, int) else self.folds,
        ).fit_conformalize(np.vstack(self.X), codes)

    def prediction_set(self, x: NDArray[np.float64]) -> frozenset[Hashable]:
        """The actions of the conformal set at ``x`` (every action before calibration)."""
        if self.conformal is None:
            return frozenset(self.task.actions)
        _, sets = self.conformal.predict_set(x[None, :], agg_scores=self.aggregation)
        return frozenset(self.task.actions[c] for c in self._set_codes[sets[0, :, 0]])

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        if self.warming:
            return self.demonstrate(x)
        choices = self.prediction_set(x)
        if len(choices) == 1:
            (a,) = choices
            if self.correct:
                fix = self.teacher.correct(x, a)
                if fix is not None and fix != a:
                    self.label(x, fix)
                    return fix, "correction"
            return a, "auto"
        reason = "uncalibrated" if self.conformal is None else "several" if choices else "none"
        self.asked[reason] += 1
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        return a, "request"

    def deployment(self, rng: np.random.Generator) -> Deployment | None:
        """The final sets at work: the robot acts where its set holds one action."""
        return None if self.model is None else _ConformalDeployment(self)

    def info(self) -> dict[str, Any]:
        return {
            "asked_several": self.asked["several"],
            "asked_none": self.asked["none"],
            "asked_uncalibrated": self.asked["uncalibrated"],
            "calibration_labels": len(self.y) if self.conformal is not None else 0,
            "lac_fits": self.lac_fits,
        }


class _ConformalDeployment(Deployment):
    def __init__(self, method: ConformalGate) -> None:
        self.method = method

    def step(self, x: NDArray[np.float64], teacher: Any) -> tuple[Hashable, bool]:
        choices = self.method.prediction_set(x)
        if len(choices) == 1:
            return next(iter(choices)), True
        return teacher.demonstrate(x), False


class ConfidentExecution(Method):
    """Confidence-Based Autonomy: Confident Execution with Corrective Demonstration.

    The robot asks when its confidence is at or below the threshold of the decision boundary
    it is near, or the state is novel (Confident Execution), and otherwise acts while the
    teacher may correct it (Corrective Demonstration); the policy is retrained at every
    demonstration. This is :func:`~choicelfd.tasks.run_cba`'s loop (the same
    :class:`~choicelfd.CBALearner` steps and seeds, so the same run), with checkpoints.

    Parameters
    ----------
    options : bool, default True
        Learn option classes (CE-Opt, Chernova & Veloso 2008) or not (CE).
    threshold : float or None, default None
        ``None``: one threshold per decision boundary set from the data (Chernova & Veloso,
        HRI 2008; JAIR 2009). A number: that single fixed threshold for every boundary
        (Chernova & Veloso, AAMAS 2007), via
        :class:`~choicelfd.baselines.models.SingleThresholdPolicy`.
    classifier : estimator, optional
    policy : ConfidencePolicy, optional
        Use this policy as given (``options``, ``threshold`` and ``classifier`` ignored).
    policy_params : mapping, optional
        Parameters set on the policy before teaching (its ``set_params``), e.g.
        ``{"distance_multiplier": 0.5}``.

    A policy without ``random_state`` gets the robot's seed: unseeded, its mixtures are fitted
    differently in every run (two identical unseeded 20-episode runs on the obstacle domain
    asked 48 and 62 demonstrations).
    """

    def __init__(
        self,
        *,
        options: bool = True,
        threshold: float | None = None,
        classifier: Any = None,
        policy: ConfidencePolicy | None = None,
        policy_params: Mapping[str, Any] | None = None,
        name: str | None = None,
    ) -> None:
        self.options = options
        self.threshold = threshold
        self.classifier = classifier
        self.given_policy = policy
        self.policy_params = dict(policy_params or {})
        if self.policy_params:  # a bad name or value is refused here, not in a worker
            template = policy if policy is not None else ConfidencePolicy()
            clone(template).set_params(**self.policy_params)._validate_params()
        base = "ce" if threshold is None else "ce-single"
        self.name = name or (base + ("-opt" if options else ""))

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        policy = self.given_policy
        if policy is None:
            kw: dict[str, Any] = {"classifier": self.classifier}
            if not self.options:
                kw["options"] = None
            if self.threshold is None:
                policy = ConfidencePolicy(**kw)
            else:
                policy = SingleThresholdPolicy(threshold=self.threshold, **kw)
            policy.set_params(commitment__actions=task.binding_actions)
        if self.policy_params:
            policy = clone(policy).set_params(**self.policy_params)
        if policy.random_state is None:
            # an unseeded policy fits its mixtures differently every run: seed it by the robot
            policy = clone(policy).set_params(random_state=self.seed)
        self.learner = CBALearner(policy, teacher, actions=task.actions, random_state=self.seed)

    def start_episode(self, episode: int) -> None:
        self.learner.reset()  # resets the teacher too

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        record = self.learner.step(x)
        kind = {Source.CE: "request", Source.CD: "correction", Source.AUTONOMOUS: "auto"}
        return record.action, kind[record.source]

    def policy(self) -> Any:
        return self.learner.policy_

    def deployment(self, rng: np.random.Generator) -> Deployment | None:
        """The final policy at work: it asks where it is not confident or the state is novel."""
        policy = self.learner.policy_
        return None if policy is None else PolicyDeployment(policy, rng, gated=True)


# -- the harness -------------------------------------------------------------------------------


def evaluate_alone(policy: Any, task: Task, seeds: Sequence[int]) -> dict[str, Any]:
    """``policy`` alone, one held-out episode per seed (:func:`~choicelfd.tasks.run_alone`).

    Returns the per-episode successes (paired across policies judged on the same seeds) and
    the step-weighted wrong-action and would-ask shares. Without a policy every episode fails.
    """
    if policy is None:
        return {
            "successes": tuple(False for _ in seeds),
            "wrong_share": float("nan"),
            "wrong_share_tolerated": float("nan"),
            "asked_share": float("nan"),
        }
    succ, steps, wrong, wrong_t, asked = [], 0, 0.0, 0.0, 0.0
    for s in seeds:
        r = run_alone(policy, task, 1, int(s))
        succ.append(r.successes == 1)
        steps += r.steps
        wrong += r.fidelity.wrong_share * r.steps
        wrong_t += r.fidelity.wrong_share_tolerated * r.steps
        asked += r.fidelity.asked_share * r.steps
    return {
        "successes": tuple(succ),
        "wrong_share": wrong / steps if steps else float("nan"),
        "wrong_share_tolerated": wrong_t / steps if steps else float("nan"),
        "asked_share": asked / steps if steps else float("nan"),
    }


def evaluate_deployed(method: Method, task: Task, seed: int, episodes: int) -> dict[str, Any]:
    """``method``'s final policy at work with its own gate, on the held-out starts of ``seed``.

    On each start of :func:`eval_seeds` the robot acts alone where its gate lets it
    (:meth:`Method.deployment`) and the teacher acts where it asks; nothing is learned. The
    oracle judges only the steps the robot took alone.

    Returns
    -------
    dict
        ``steps``; ``autonomous`` (steps the robot took alone) and ``judged`` (those the oracle
        could judge); ``wrong`` and ``wrong_tolerated`` (judged autonomous steps whose action is
        not valid / not tolerated); ``wrong_rate`` (``wrong / judged``, NaN without any);
        ``successes`` (per episode, the teacher's help included).
    """
    env = task.make_env()
    teacher = task.new_teacher(env, np.random.default_rng(np.random.SeedSequence([seed, 9])))
    deployed = method.deployment(np.random.default_rng(np.random.SeedSequence([seed, 10])))
    steps = autonomous = judged = wrong = wrong_t = 0
    successes: list[bool] = []
    for start in eval_seeds(seed, episodes):
        obs, info = env.reset(seed=start)
        reset = getattr(teacher, "reset", None)
        if callable(reset):
            reset()
        if deployed is not None:
            deployed.start()
        terminated = truncated = False
        rewards: list[float] = []
        n = 0
        while not (terminated or truncated) and n < task.max_steps:
            x = task.features(obs)
            valid, tolerated = task.valid(env), task.tolerated(env)
            if deployed is None:
                action, alone = teacher.demonstrate(x), False
            else:
                action, alone = deployed.step(x, teacher)
            if alone:
                autonomous += 1
                if valid is not None and tolerated is not None:
                    judged += 1
                    wrong += action not in valid
                    wrong_t += action not in tolerated
            obs, reward, terminated, truncated, info = env.step(task.to_env(action))
            rewards.append(float(reward))
            if deployed is not None:
                deployed.executed(action)
            n += 1
        steps += n
        successes.append(bool(task.succeeded(obs, rewards, terminated, truncated, info)))
    env.close()
    return {
        "steps": steps,
        "autonomous": autonomous,
        "judged": judged,
        "wrong": wrong,
        "wrong_tolerated": wrong_t,
        "wrong_rate": wrong / judged if judged else float("nan"),
        "successes": successes,
    }


def teacher_reference(task: Task, seeds: Sequence[int]) -> tuple[bool, ...]:
    """The teacher's own outcome on each held-out start: the success to reach."""
    return tuple(run_teacher(task, 1, int(s)).successes == 1 for s in seeds)


def eval_seeds(seed: int, n: int) -> list[int]:
    """The held-out starts for ``seed``: the same for every method."""
    return [int(v) for v in np.random.SeedSequence([int(seed), 7]).generate_state(n)]


def teach(
    task: Task,
    method: Method,
    *,
    episodes: int = 20,
    seed: int = 0,
    checkpoints: Sequence[int] | None = None,
    eval_episodes: int = 20,
) -> TeachingRun:
    """Teach ``task`` by ``method`` for ``episodes`` training episodes.

    The training episodes' starts, the teacher's generator and the robot's seed come from
    ``SeedSequence(seed)`` exactly as in :func:`~choicelfd.tasks.run_cba`, so every method meets
    the same starts. After each episode listed in ``checkpoints`` (default: the last only) the
    policy so far is judged alone on ``eval_episodes`` held-out starts (:func:`eval_seeds`).

    Returns
    -------
    TeachingRun
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(f"episodes must be a positive int; got {episodes!r}")
    if not isinstance(method, Method):
        raise TypeError(f"method must be a Method; got {type(method).__name__}")
    marks = sorted({int(episodes)} if checkpoints is None else {int(c) for c in checkpoints})
    if not marks or marks[0] < 1 or marks[-1] > episodes:
        raise ValueError(f"checkpoints must lie in 1..{episodes}; got {checkpoints!r}")
    held_out = eval_seeds(seed, eval_episodes)
    ss = np.random.SeedSequence(seed)
    env_ss, teacher_ss, robot_ss = ss.spawn(3)
    env = task.make_env()
    teacher = task.new_teacher(env, np.random.default_rng(teacher_ss))
    method.begin(task, teacher, robot_ss)
    run = TeachingRun(method.name, int(seed))
    for i, child in enumerate(env_ss.spawn(int(episodes))):
        obs, info = env.reset(seed=int(child.generate_state(1)[0]))
        method.start_episode(i)
        kinds: list[str] = []
        terminated = truncated = False
        rewards: list[float] = []
        while not (terminated or truncated) and len(kinds) < task.max_steps:
            action, kind = method.act(task.features(obs))
            method.executed(action)
            kinds.append(kind)
            obs, reward, terminated, truncated, info = env.step(task.to_env(action))
            rewards.append(float(reward))
        success = task.succeeded(obs, rewards, terminated, truncated, info)
        method.end_episode(success)
        run.episodes.append(
            EpisodeRecord(tuple(kinds), success, count_effort(kinds, monitors=method.monitors))
        )
        if i + 1 in marks:
            judged = evaluate_alone(method.policy(), task, held_out)
            run.checkpoints.append(Checkpoint(episode=i + 1, effort=run.effort, **judged))
    env.close()
    run.extra = method.info()
    run.policy = method.policy()
    return run


# -- the registry ------------------------------------------------------------------------------

#: Method name -> factory ``f(classifier, **options)``. Extend with one line.
METHODS: dict[str, Callable[..., Method]] = {
    "bc": lambda classifier=None, **kw: BehaviouralCloning(classifier, **kw),
    "dagger": lambda classifier=None, **kw: DAgger(classifier, **kw),
    "hg-dagger": lambda classifier=None, **kw: HGDAgger(classifier, **kw),
    "thrifty": lambda classifier=None, **kw: ThriftyDAgger(classifier, **kw),
    "conformal": lambda classifier=None, **kw: ConformalGate(classifier, **kw),
    "ce-single": lambda classifier=None, threshold=0.9, **kw: ConfidentExecution(
        options=False, threshold=threshold, classifier=classifier, **kw
    ),
    "ce-single-opt": lambda classifier=None, threshold=0.9, **kw: ConfidentExecution(
        options=True, threshold=threshold, classifier=classifier, **kw
    ),
    "ce": lambda classifier=None, **kw: ConfidentExecution(
        options=False, classifier=classifier, **kw
    ),
    "ce-opt": lambda classifier=None, **kw: ConfidentExecution(
        options=True, classifier=classifier, **kw
    ),
}


def make_method(name: str, classifier: Any = None, **options: Any) -> Method:
    """The method registered as ``name`` in :data:`METHODS`."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; choose from {sorted(METHODS)}")
    return METHODS[name](classifier, **options)
