"""One arm of the Table I protocol over one order of the recorded trials (ALGORITHM.md section 6).

A fresh learner is taught trial after trial by a teacher answering from the recording
(:func:`evaluate_order`); a final pass over every trial, without learning, says whether it still
asks and how often its own actions would be corrected; then the final policy runs alone and on
held-out teacher trials.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from choicelfd.commitment import Episode
from choicelfd.data.library import Step, TrialLibrary
from choicelfd.data.task_library import TaskLibrary
from choicelfd.envs import tolerated_actions
from choicelfd.experiments._table1_config import _EVAL_ENTROPY, FIDELITY, Table1Config, _trials
from choicelfd.learner import CBALearner
from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks import run_on_teacher

__all__ = ["Evaluation", "evaluate_order"]


@dataclass(frozen=True)
class _TrialView:
    """One recorded trial as the protocol replays it, whatever the task.

    ``teacher`` answers the learner at the trial's states (``seek(k)`` tells it the step about
    to be replayed), ``rejects(k, action)`` is whether it corrects ``action`` at step ``k``.
    """

    states: np.ndarray
    actions: tuple[Hashable, ...]
    n_valid: tuple[int, ...]
    teacher: _StepTeacher

    def seek(self, k: int) -> None:
        """Tell the teacher that step ``k`` is replayed next."""
        self.teacher.k = k

    def rejects(self, k: int, action: Hashable) -> bool:
        """Whether the replaying teacher corrects ``action`` at step ``k``."""
        return self.teacher.rejects(k, action)


class _StepTeacher:
    """Answers a learner replaying a recorded trial, at the step it is told (``seek``).

    States can repeat within a trial (a grid world's), so the step is told rather than searched
    for; the state asked about is checked against the recorded one. The lenient teacher
    corrects an action outside the step's tolerated set, the strict one any action but the
    recorded one (ALGORITHM.md section 7).
    """

    def __init__(
        self,
        index: int,
        states: np.ndarray,
        actions: tuple[Hashable, ...],
        tolerated: tuple[frozenset[Hashable], ...],
        strictness: str,
    ) -> None:
        self.index = index
        self.states = states
        self.actions = actions
        self.tolerated = tolerated
        self.strictness = strictness
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def _check(self, state: Any) -> None:
        if not np.array_equal(np.asarray(state, dtype=np.float64), self.states[self.k]):
            raise ValueError(f"asked about a state that is not step {self.k} of trial {self.index}")

    def rejects(self, k: int, action: Hashable) -> bool:
        if self.strictness == "lenient":
            return action not in self.tolerated[k]
        return bool(action != self.actions[k])

    def demonstrate(self, state: Any) -> Hashable:
        self._check(state)
        return self.actions[self.k]

    def correct(self, state: Any, action: Hashable) -> Hashable | None:
        self._check(state)
        return self.actions[self.k] if self.rejects(self.k, action) else None


def _tolerated(step: Step, paper: bool) -> frozenset[Hashable]:
    """What a lenient teacher lets pass at ``step``: recorded, or the obstacle oracle's."""
    if step.tolerated_actions is not None:
        return step.tolerated_actions
    if paper:
        return tolerated_actions(step.true_state, step.valid_actions)
    return step.valid_actions


def trial_view(config: Table1Config, library: TrialLibrary | TaskLibrary, i: int) -> _TrialView:
    """Trial ``i`` of ``library`` with a teacher answering from it as ``config`` says."""
    trial = _trials(library)[i]
    steps = trial.steps
    tolerated = tuple(_tolerated(s, config.task is None) for s in steps)
    actions = tuple(s.action for s in steps)
    states = trial.states
    teacher = _StepTeacher(trial.index, states, actions, tolerated, config.strictness)
    return _TrialView(states, actions, tuple(s.n_valid for s in steps), teacher)


@dataclass(frozen=True)
class Evaluation:
    """One arm's run over one trial order.

    Attributes
    ----------
    arm : str
    evaluation : int
        Index of the trial order, from 0.
    order_seed : int
        The seed of the order's permutation (``numpy.random.default_rng(order_seed)``).
    order : tuple of int
        The library indices of the trials, in the order presented.
    complete : bool
        Every threshold of the final policy is 0 (the paper's definition).
    behavioural_complete : bool
        The final pass asked for no demonstration.
    total, ce, cd, or_ : int
        Demonstrations: all, requested (CE), corrective (CD), inside regions of equivalent choice.
    final_autonomy : float
        Share of the final pass's steps taken autonomously.
    final_wrong : float
        Share of the final pass's autonomous actions the teacher would have rejected.
    final_requests, final_corrections : int
        The final pass's requests, and the corrections its wrong actions would have drawn.
    closed_loop_success : float or None
        Share of the closed-loop episodes that succeeded (``None`` when skipped).
    closed_loop : dict
        The closed-loop counts (episodes, collisions, oscillations, timeouts...).
    closed_loop_wrong : float or None
        On a task: the share of the steps alone whose action the oracle rejects (``None`` in
        the obstacle domain, whose closed loop counts collisions and oscillations instead).
    demos_per_trial, autonomy_per_trial : tuple
        For the learning curves: demonstrations in each presented trial, and its share of
        autonomous steps.
    option_classes : tuple of str
        Names of the final policy's option classes.
    misclassified : int
        Training points the final policy misclassifies.
    fidelity : dict
        Choice-set fidelity of the final policy on the held-out trials
        (:class:`~choicelfd.tasks.ChoiceFidelity`, ``None`` where undefined); empty when
        skipped.
    policy : ConfidencePolicy
        The final policy (not part of the JSON rows).
    states, actions : ndarray, tuple
        The demonstrations the final policy was fitted on (not part of the JSON rows).
    """

    arm: str
    evaluation: int
    order_seed: int
    order: tuple[int, ...]
    complete: bool
    behavioural_complete: bool
    total: int
    ce: int
    cd: int
    or_: int
    final_autonomy: float
    final_wrong: float
    final_requests: int
    final_corrections: int
    closed_loop_success: float | None
    closed_loop: Mapping[str, int]
    demos_per_trial: tuple[int, ...]
    autonomy_per_trial: tuple[float, ...]
    option_classes: tuple[str, ...]
    misclassified: int
    fidelity: Mapping[str, float | None] = field(default_factory=dict)
    closed_loop_wrong: float | None = None
    policy: ConfidencePolicy = field(repr=False, compare=False, default=None)  # type: ignore[assignment]
    states: np.ndarray = field(repr=False, compare=False, default_factory=lambda: np.empty((0, 2)))
    actions: tuple[Hashable, ...] = field(repr=False, compare=False, default=())

    def row(self) -> dict[str, Any]:
        """The evaluation as a JSON-ready row (the ``evaluations`` list of ``table1.json``)."""
        row = {
            "arm": self.arm,
            "evaluation": self.evaluation,
            "order_seed": self.order_seed,
            "order": list(self.order),
            "complete": self.complete,
            "behavioural_complete": self.behavioural_complete,
            "total": self.total,
            "ce": self.ce,
            "cd": self.cd,
            "or": self.or_,
            "final_autonomy": self.final_autonomy,
            "final_wrong": self.final_wrong,
            "final_requests": self.final_requests,
            "final_corrections": self.final_corrections,
            "closed_loop_success": self.closed_loop_success,
            "closed_loop": dict(self.closed_loop),
            "option_classes": list(self.option_classes),
            "misclassified": self.misclassified,
            "fidelity": dict(self.fidelity),
            "demos_per_trial": list(self.demos_per_trial),
            "autonomy_per_trial": list(self.autonomy_per_trial),
        }
        if self.closed_loop_wrong is not None:
            row["closed_loop_wrong"] = self.closed_loop_wrong
        return row


def evaluate_order(
    library: TrialLibrary | TaskLibrary,
    order: Sequence[int],
    arm: str,
    config: Table1Config,
    *,
    evaluation: int = 0,
    order_seed: int = 0,
    policy_seed: int = 0,
    closed_loop_seed: int = 0,
) -> Evaluation:
    """Run one arm of the experiment over the trials of ``library`` in ``order``.

    Parameters
    ----------
    library : TrialLibrary or TaskLibrary
        A library recorded on ``config``'s task.
    order : sequence of int
        Library indices of the trials to present, in order.
    arm : {"CE", "CE-Opt"}
    config : Table1Config
    evaluation, order_seed : int
        Recorded in the result.
    policy_seed : int
        Seeds the policy's fits and the learner's choices among an option's actions.
    closed_loop_seed : int
        Seeds the closed-loop episodes (:func:`~choicelfd.experiments.run_closed_loop`, or
        :func:`~choicelfd.tasks.run_alone` on a task).

    Returns
    -------
    Evaluation
    """
    order = [int(i) for i in order]
    if not order or min(order) < 0 or max(order) >= len(library):
        raise ValueError(f"order must hold library indices in 0..{len(library) - 1}; got {order}")
    views = {i: trial_view(config, library, i) for i in dict.fromkeys(order)}
    replayed = [views[i] for i in order]
    learner = CBALearner(
        config.policy(arm, policy_seed), actions=config.actions, random_state=policy_seed
    )
    taught = _teach(learner, replayed)
    policy = learner.policy_
    assert policy is not None  # the first step of the first trial always asks
    rng = np.random.default_rng(np.random.SeedSequence(policy_seed, spawn_key=(1,)))
    requests, wrong, n_steps = _final_pass(policy, replayed, rng)
    n_autonomous = n_steps - requests
    success: float | None = None
    closed: dict[str, int] = {}
    closed_wrong: float | None = None
    if config.closed_loop_episodes:
        success, closed, closed_wrong = config.closed_loop(policy, library, closed_loop_seed)
    members = {a: a for a in config.actions}
    return Evaluation(
        arm=arm,
        evaluation=evaluation,
        order_seed=order_seed,
        order=tuple(order),
        complete=bool(policy.is_complete_),
        behavioural_complete=requests == 0,
        total=learner.n_ce_ + learner.n_cd_,
        ce=learner.n_ce_,
        cd=learner.n_cd_,
        or_=taught.n_or,
        final_autonomy=n_autonomous / n_steps,
        final_wrong=wrong / n_autonomous if n_autonomous else 0.0,
        final_requests=requests,
        final_corrections=wrong,
        closed_loop_success=success,
        closed_loop=closed,
        demos_per_trial=taught.demos_per_trial,
        autonomy_per_trial=taught.autonomy_per_trial,
        option_classes=tuple(o.name for o in policy.option_classes_),
        misclassified=int(policy.misclassified_.sum()),
        fidelity=_heldout_fidelity(policy, library, config),
        closed_loop_wrong=closed_wrong,
        policy=policy,
        states=learner.X_,
        # The task's own action values (Action members here), whatever the learner stored.
        actions=tuple(members.get(a, a) for a in learner.y_),
    )


@dataclass(frozen=True)
class _Taught:
    """What teaching over one order counted."""

    n_or: int
    demos_per_trial: tuple[int, ...]
    autonomy_per_trial: tuple[float, ...]


def _teach(learner: CBALearner, replayed: Sequence[_TrialView]) -> _Taught:
    """Present the trials to ``learner`` in order; count demonstrations, OR and autonomy."""
    n_or = 0
    demos_per_trial: list[int] = []
    autonomy_per_trial: list[float] = []
    for view in replayed:
        learner.teacher = view.teacher
        learner.reset()
        demos = autonomous = 0
        for k, action in enumerate(view.actions):
            view.seek(k)
            # The replayed states follow the recorded actions, whatever the learner chose: the
            # robot is committed to the side the recording took.
            record = learner.step(view.states[k], executed=action)
            if record.demonstrated:
                demos += 1
                n_or += view.n_valid[k] > 1
            else:
                autonomous += 1
        demos_per_trial.append(demos)
        autonomy_per_trial.append(autonomous / len(view.actions) if view.actions else 1.0)
    return _Taught(int(n_or), tuple(demos_per_trial), tuple(autonomy_per_trial))


def _final_pass(
    policy: ConfidencePolicy, replayed: Sequence[_TrialView], rng: np.random.Generator
) -> tuple[int, int, int]:
    """Every trial again, no learning: ``(requests, rejected actions, steps)``.

    Whether the robot acts alone depends on the state only, so one batch classification
    answers it; only in an option class does the action depend on the previous one
    (commitment), and there ``decide`` is asked.
    """
    steps = [(view, k) for view in replayed for k in range(len(view.actions))]
    states = np.concatenate([view.states for view in replayed])
    starts = np.cumsum([0] + [len(view.actions) for view in replayed])[:-1]
    first = np.zeros(len(steps), dtype=bool)
    first[starts] = True
    batch = policy.classify(states)
    requests = wrong = 0
    episode = Episode(policy, rng)
    for j, (view, k) in enumerate(steps):
        if first[j]:
            episode.reset()
        labels = policy.labels_[int(batch.label[j])]
        if not batch.autonomous[j]:
            requests += 1
        else:
            action = episode.decide(states[j]).action if len(labels) > 1 else next(iter(labels))
            wrong += view.rejects(k, action)
        # The replayed states follow the recorded actions: so does the commitment.
        episode.executed(view.actions[k])
    return requests, wrong, len(steps)


def _heldout_fidelity(
    policy: ConfidencePolicy, library: TrialLibrary | TaskLibrary, config: Table1Config
) -> dict[str, float | None]:
    """The final policy's choice-set fidelity on the held-out trials ({} when skipped)."""
    if not config.heldout_episodes:
        return {}
    _, judged = run_on_teacher(
        policy, config.heldout_task(library), config.heldout_episodes, config.heldout_seed()
    )
    assert judged is not None
    figures = judged.to_dict()
    # None where undefined (no choice offered: precision has no denominator)
    return {k: None if math.isnan(v := figures[k]) else v for k in FIDELITY}


@dataclass(frozen=True)
class _Task:
    library: TrialLibrary | TaskLibrary
    config: Table1Config
    arm: str
    evaluation: int


def _evaluation_seeds(seed: int, evaluation: int, n_trials: int) -> dict[str, Any]:
    """The order and the seeds of evaluation ``evaluation``: the same for both arms."""
    ss = np.random.SeedSequence([seed, _EVAL_ENTROPY], spawn_key=(evaluation,))
    order_seed, policy_seed, closed_seed = (int(v) for v in ss.generate_state(3))
    order = np.random.default_rng(order_seed).permutation(n_trials)
    return {
        "order": tuple(int(i) for i in order),
        "order_seed": order_seed,
        "policy_seed": policy_seed,
        "closed_loop_seed": closed_seed,
    }


def _run_task(task: _Task) -> Evaluation:
    seeds = _evaluation_seeds(task.config.seed, task.evaluation, len(task.library))
    return evaluate_order(
        task.library,
        seeds.pop("order"),
        task.arm,
        task.config,
        evaluation=task.evaluation,
        **seeds,
    )
