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
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import clone

from choicelfd.baselines.base import (
    Checkpoint,
    Deployment,
    EpisodeRecord,
    Method,
    PolicyDeployment,
    TeachingRun,
    _Aggregating,
    _Warmed,
)
from choicelfd.baselines.conformal import ConformalGate
from choicelfd.baselines.effort import count_effort
from choicelfd.baselines.models import SingleThresholdPolicy
from choicelfd.baselines.thrifty import ThriftyDAgger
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
