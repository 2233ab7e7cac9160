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
- :class:`ConfidentExecution`: Confidence-Based Autonomy (the paper's loop,
  :class:`~choicelfd.CBALearner`), with one threshold per decision boundary or a single fixed
  one, with or without option classes.

The first four fit the same classifier as Confident Execution. By default
(``model="classifier"``) they act with its most probable action, as the published methods do;
with ``model="policy"`` they act with Confident Execution's own policy without its gate (a
:class:`~choicelfd.ConfidencePolicy` without option classes, which in a state far from every
label takes the nearest labels' action), so that only the gating and labelling differ.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from sklearn.base import clone

from choicelfd.baselines.effort import Effort, count_effort, total_effort
from choicelfd.baselines.gate import QuantileGate
from choicelfd.baselines.models import ActionClassifier, BaggedEnsemble, SingleThresholdPolicy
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
    "DAgger",
    "EpisodeRecord",
    "HGDAgger",
    "Method",
    "TeachingRun",
    "ThriftyDAgger",
    "evaluate_alone",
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

    def label(self, x: NDArray[np.float64], action: Hashable) -> None:
        self.X.append(np.array(x, dtype=np.float64))
        self.y.append(action)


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
        name: str | None = None,
    ) -> None:
        self.options = options
        self.threshold = threshold
        self.classifier = classifier
        self.given_policy = policy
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
