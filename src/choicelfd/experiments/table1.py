"""The paper's Table I: Confident Execution with and without option classes, on a replayed library.

The protocol is ALGORITHM.md section 6 (paper, section VI). A library of demonstration trials is
recorded once. Each *evaluation* presents all its trials to a fresh learner in a random order; the
two arms, CE (no option classes, ``options=None``) and CE-Opt (:func:`~choicelfd.paper_policy`, or
the policy ``policy_params`` make of it), see the same orders (a paired design). Replaying a trial,
the learner decides at each recorded state:

* a request for help is answered with the recorded action (**CE**);
* an autonomous action the teacher rejects is corrected with the recorded action (**CD**). The
  lenient teacher rejects an action outside the step's tolerated set (the oracle's verdict,
  recorded with the trial); the strict one rejects any action but the recorded one
  (ALGORITHM.md section 7);
* **OR** counts the demonstrations given where more than one action is valid (the regions of
  equivalent choice the paper circles in Fig. 5).

At the end of the sequence the policy is *complete* (strict) when every confidence threshold is 0,
the paper's definition. It is *behaviourally complete* when one more pass over all the trials,
without learning, never asks for help (the paper: "repeatedly able to perform the correct behavior
without requesting additional demonstrations"); that pass also gives the share of autonomous steps
and the share of the autonomous actions the teacher would have rejected. Finally each policy walks
the simulator alone (:mod:`choicelfd.experiments.closed_loop`).

:class:`Table1Config` runs the protocol over a :class:`~choicelfd.tasks.Task` with an oracle:
the paper's obstacle domain by default, with the paper's method, recording, closed-loop check
and published table, or any other task (``Table1Config(task)``), whose library its own teacher
records (:func:`~choicelfd.teachers.record_task_library`), whose arms are the library's default
:class:`~choicelfd.ConfidencePolicy` bound to its binding actions, and whose final policies run
alone in its environment (:func:`~choicelfd.tasks.run_alone`), which also counts their wrong
actions there.

This module holds no algorithm: it wires :class:`~choicelfd.CBALearner` and a teacher answering
from the recorded trials together and does the statistics.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, clone

from choicelfd.commitment import Episode
from choicelfd.data.library import Step, TrialLibrary
from choicelfd.data.task_library import TaskLibrary
from choicelfd.envs import Action, tolerated_actions
from choicelfd.experiments.closed_loop import run_closed_loop
from choicelfd.experiments.runner import run_tasks
from choicelfd.learner import CBALearner
from choicelfd.policy import ConfidencePolicy
from choicelfd.presets import paper_policy
from choicelfd.tasks import Task, obstacle_task, run_alone, run_on_teacher
from choicelfd.teachers.recording import record_library, record_task_library

__all__ = [
    "ARMS",
    "COUNTS",
    "PAPER",
    "Evaluation",
    "Table1Config",
    "Table1Result",
    "TaskTable1Config",
    "evaluate_order",
    "paired_tests",
    "run_table1",
    "summarize",
]

logger = logging.getLogger(__name__)

#: The two arms of the experiment, in the paper's order.
ARMS: tuple[str, ...] = ("CE", "CE-Opt")

#: The demonstration counts of Table I.
COUNTS: tuple[str, ...] = ("total", "ce", "cd", "or")

#: The choice-set fidelity figures of every final policy (:class:`~choicelfd.tasks.ChoiceFidelity`).
FIDELITY: tuple[str, ...] = (
    "precision",
    "precision_tolerated",
    "recall",
    "invalid_offer_share",
    "wrong_share",
    "wrong_share_tolerated",
)

#: Table I of the paper (mean and standard deviation over 20 evaluations).
PAPER: dict[str, dict[str, Any]] = {
    "CE": {
        "complete_rate": 0.20,
        "total": {"mean": 100.0, "std": 41.0},
        "ce": {"mean": 96.0, "std": 42.0},
        "cd": {"mean": 4.0, "std": 3.0},
        "or": {"mean": 43.0, "std": 19.0},
    },
    "CE-Opt": {
        "complete_rate": 0.90,
        "total": {"mean": 67.0, "std": 12.0},
        "ce": {"mean": 56.0, "std": 10.6},
        "cd": {"mean": 11.0, "std": 5.0},
        "or": {"mean": 15.0, "std": 6.0},
    },
}

# Entropy mixed into the root seed of the evaluations, so that they never share a stream with
# the library's trials (which use ``SeedSequence(seed, spawn_key=(i,))``).
_EVAL_ENTROPY = 0x7AB1E1
# The held-out trials' seed stream, apart from the library's and the evaluations'.
_HELDOUT_ENTROPY = 0x4E1D0

_MEASURES = ("final_autonomy", "final_wrong", "closed_loop_success")


def _measures(evaluations: Sequence[Evaluation]) -> tuple[str, ...]:
    """The measures of ``evaluations``: the closed loop's wrong actions where a task has them."""
    if any(e.closed_loop_wrong is not None for e in evaluations):
        return (*_MEASURES, "closed_loop_wrong")
    return _MEASURES


_STRICTNESS = ("lenient", "strict")


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}; got {value!r}")
    return int(value)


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


#: The parameters that only the paper's obstacle domain (``task=None``) has, with their defaults.
_PAPER_ONLY: dict[str, Any] = {
    "distance_multiplier": 1.0,
    "option_scale": 1.5,
    "sensor_noise": None,
    "inconsistency": 1.0,
}


@dataclass(frozen=True)
class Table1Config:
    """Everything that defines a run of the Table I experiment, over a task.

    The protocol is the same on every :class:`~choicelfd.tasks.Task` with an oracle: the
    library is recorded by the task's teacher, both arms replay it, and the final policies are
    judged alone and on held-out teacher trials. ``task=None`` is the paper's obstacle domain
    (:func:`~choicelfd.tasks.obstacle_task`) with the paper's specifics: both arms are
    :func:`~choicelfd.paper_policy` (``distance_multiplier``, ``option_scale``), the library is
    :func:`~choicelfd.teachers.record_library` (``sensor_noise``, ``inconsistency``), the
    closed-loop check succeeds past the post without collision or oscillation
    (:func:`~choicelfd.experiments.run_closed_loop`), and the paper's Table I is printed beside
    ours. On any other task both arms are the library's default
    :class:`~choicelfd.ConfidencePolicy`, the library is
    :func:`~choicelfd.teachers.record_task_library`, and the final policies run alone in the
    task's environment (:func:`~choicelfd.tasks.run_alone`), which also counts their wrong
    actions there.

    Parameters
    ----------
    task : Task or None, default None
        The domain: its environment, teacher and oracle (``valid_actions`` is required).
        ``None``: the paper's obstacle domain, built from ``strictness``, ``sensor_noise`` and
        ``inconsistency``.
    seed : int, default 0
        Root seed: the library is recorded with it (trial ``i`` from
        ``SeedSequence(seed, spawn_key=(i,))``) and evaluation ``e`` draws its order and its
        policies' seeds from ``SeedSequence([seed, ...], spawn_key=(e,))``.
    evaluations : int, default 20
        Random trial orders per arm (the paper: 20).
    trials : int, default 50
        Trials in the library (the paper: 50).
    strictness : {"lenient", "strict"}, default "lenient"
        What the replaying teacher corrects (ALGORITHM.md section 7): an autonomous action
        outside the step's tolerated set (the valid set unless the task tolerates more), or any
        action but the recorded one.
    closed_loop_episodes : int, default 20
        Episodes each final policy runs alone; 0 skips the closed-loop check.
    heldout_episodes : int, default 20
        Held-out teacher trials (recorded live, with a seed of their own, never trained on) on
        which every final policy's offered choices are judged against the oracle's valid
        actions (:func:`~choicelfd.tasks.run_on_teacher`); 0 skips it.
    policy_params : tuple of (str, value) pairs, default ()
        :meth:`~choicelfd.ConfidencePolicy.set_params` arguments applied to both arms' policy
        (for instance ``(("options__members", "conflict"),)``,
        ``(("options", InseparableOptions()),)`` or a ``classifier=``).
    distance_multiplier : float or None, default 1.0
        The paper's domain only: the policy's novelty test (ALGORITHM.md section 3); ``None``
        switches it off.
    option_scale : float, default 1.5
        The paper's domain only: the option finder's linking radius in mean nearest-neighbour
        distances (whichever finder ``policy_params`` choose).
    sensor_noise : float or None, default None
        The paper's domain only: the environment's vision noise per unit distance; ``None``
        keeps the domain's default.
    inconsistency : float, default 1.0
        The paper's domain only: how arbitrary the recording teacher's choices are (1: the
        paper's teacher).
    """

    task: Task | None = None
    seed: int = 0
    evaluations: int = 20
    trials: int = 50
    strictness: str = "lenient"
    closed_loop_episodes: int = 20
    heldout_episodes: int = 20
    policy_params: tuple[tuple[str, Any], ...] = ()
    distance_multiplier: float | None = 1.0
    option_scale: float = 1.5
    sensor_noise: float | None = None
    inconsistency: float = 1.0

    def __post_init__(self) -> None:
        if self.task is not None:
            _check_task(self)
        _check_int(self.seed, "seed", 0)
        _check_int(self.evaluations, "evaluations", 1)
        _check_int(self.trials, "trials", 1)
        _check_int(self.closed_loop_episodes, "closed_loop_episodes", 0)
        _check_int(self.heldout_episodes, "heldout_episodes", 0)
        scale = self.option_scale
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
            raise ValueError(f"option_scale must be a positive number; got {scale!r}")
        if self.strictness not in _STRICTNESS:
            raise ValueError(f"strictness must be one of {_STRICTNESS}; got {self.strictness!r}")
        object.__setattr__(self, "policy_params", tuple(tuple(p) for p in self.policy_params))
        for pair in self.policy_params:
            if len(pair) != 2 or not isinstance(pair[0], str):
                raise ValueError(f"policy_params must be (name, value) pairs; got {pair!r}")
        # The CE-Opt policy built once: a parameter the policy refuses fails here, not in a worker.
        self.policy("CE-Opt", 0)._validate_params()

    @property
    def is_paper(self) -> bool:
        """Whether this is the paper's obstacle domain (``task=None``)."""
        return self.task is None

    @property
    def domain(self) -> Task:
        """The task the protocol runs over: ``task``, or the paper's obstacle domain."""
        if self.task is not None:
            return self.task
        return obstacle_task(
            env_kwargs=_env_kwargs(self.sensor_noise),
            strictness=self.strictness,
            inconsistency=self.inconsistency,
        )

    @property
    def actions(self) -> tuple[Hashable, ...]:
        """The task's actions (the obstacle domain's F, L, R)."""
        return tuple(Action) if self.task is None else tuple(self.task.actions)

    @property
    def paper(self) -> dict[str, dict[str, Any]] | None:
        """The paper's Table I, printed beside ours (``None`` on another task)."""
        return PAPER if self.task is None else None

    def policy(self, arm: str, random_state: int) -> ConfidencePolicy:
        """The unfitted policy of ``arm`` ("CE" or "CE-Opt"), bound to the task's binding actions.

        The paper's :func:`~choicelfd.paper_policy` in its domain, the library's default
        :class:`~choicelfd.ConfidencePolicy` on another task; ``policy_params`` on top.
        """
        if arm not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}; got {arm!r}")
        if self.task is None:
            policy = paper_policy(distance_multiplier=self.distance_multiplier)
        else:
            policy = ConfidencePolicy()
        if self.policy_params:
            # Parts are cloned: one configuration's object is never mutated by another's run.
            params = {
                k: clone(v) if isinstance(v, BaseEstimator) else v for k, v in self.policy_params
            }
            policy.set_params(**params)
        if self.task is None and policy.options is not None:
            policy.set_params(options__scale=self.option_scale)
        # Only the binding actions commit (the obstacle domain's sidesteps; ALGORITHM.md 4).
        policy = self.domain.with_commitment(policy)
        if arm == "CE":
            policy.set_params(options=None)
        return policy.set_params(random_state=random_state)

    def record(self) -> TrialLibrary | TaskLibrary:
        """Record the library this configuration replays, with the task's teacher."""
        if self.task is not None:
            return record_task_library(self.task, self.trials, self.seed)
        return record_library(
            self.trials,
            self.seed,
            sensor_noise=self.sensor_noise,
            strictness=self.strictness,  # type: ignore[arg-type]
            inconsistency=self.inconsistency,
        )

    def trial_view(self, library: TrialLibrary | TaskLibrary, i: int) -> _TrialView:
        """Trial ``i`` of ``library`` with a teacher answering from it."""
        trial = _trials(library)[i]
        steps = trial.steps
        tolerated = tuple(_tolerated(s, self.task is None) for s in steps)
        actions = tuple(s.action for s in steps)
        states = trial.states
        teacher = _StepTeacher(trial.index, states, actions, tolerated, self.strictness)
        return _TrialView(states, actions, tuple(s.n_valid for s in steps), teacher)

    def closed_loop(
        self, policy: ConfidencePolicy, library: TrialLibrary | TaskLibrary, seed: int
    ) -> tuple[float, dict[str, int], float | None]:
        """The policy alone: its success rate, the counts, and its wrong-action share.

        In the paper's domain an episode succeeds past the post without collision or
        oscillation (no wrong share: collisions and oscillations are counted instead); on
        another task by the task's ``success``, with the share of steps the oracle rejects.
        """
        if self.task is None:
            env_kwargs = dict(_trials(library).config.get("env_kwargs", {}))
            res = run_closed_loop(policy, self.closed_loop_episodes, seed, env_kwargs=env_kwargs)
            counts = {
                "episodes": res.episodes,
                "successes": res.successes,
                "collisions": res.collisions,
                "oscillations": res.oscillations,
                "timeouts": res.timeouts,
                "unconfident_steps": res.unconfident_steps,
                "steps": res.steps,
            }
            return res.success_rate, counts, None
        alone = run_alone(policy, self.task, self.closed_loop_episodes, seed)
        fid = alone.fidelity
        counts = {
            "episodes": alone.episodes,
            "successes": alone.successes,
            "steps": alone.steps,
            "unconfident_steps": round(fid.asked_share * fid.steps),
            "wrong_steps": round(fid.wrong_share * fid.steps),
        }
        return alone.success_rate, counts, fid.wrong_share

    def heldout_task(self, library: TrialLibrary | TaskLibrary) -> Task:
        """The task whose live teacher gives the held-out trials (the library's environment)."""
        if self.task is not None:
            return self.task
        return obstacle_task(
            env_kwargs=dict(_trials(library).config.get("env_kwargs", {})),
            strictness=self.strictness,
            inconsistency=self.inconsistency,
        )

    def heldout_seed(self) -> int:
        """The held-out trials' seed: the same for every evaluation and both arms (paired)."""
        return int(np.random.SeedSequence([self.seed, _HELDOUT_ENTROPY]).generate_state(1)[0])

    def describe(self) -> str:
        """The configuration's knobs, for the printed report."""
        if self.task is None:
            return (
                f"seed={self.seed}, teacher={self.strictness}, "
                f"distance_multiplier={self.distance_multiplier}, option_scale={self.option_scale}"
            )
        return (
            f"task={self.task.name}, seed={self.seed}, teacher={self.strictness}, policy: the "
            "library's default ConfidencePolicy"
            + (f" with {dict(self.policy_params)}" if self.policy_params else "")
        )

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain JSON-ready data."""
        common = {
            "seed": self.seed,
            "evaluations": self.evaluations,
            "trials": self.trials,
        }
        params = {k: _jsonable(v) for k, v in self.policy_params}
        if self.task is None:
            return {
                **common,
                "distance_multiplier": self.distance_multiplier,
                "option_scale": self.option_scale,
                "strictness": self.strictness,
                "sensor_noise": self.sensor_noise,
                "inconsistency": self.inconsistency,
                "closed_loop_episodes": self.closed_loop_episodes,
                "heldout_episodes": self.heldout_episodes,
                "policy_params": params,
            }
        return {
            "task": self.task.name,
            "description": self.task.description,
            "actions": [self.task.name_of(a) for a in self.task.actions],
            **common,
            "strictness": self.strictness,
            "closed_loop_episodes": self.closed_loop_episodes,
            "heldout_episodes": self.heldout_episodes,
            "policy_params": params,
        }


#: The name :class:`Table1Config` had for a task other than the paper's domain
#: (``TaskTable1Config(task, ...)`` is ``Table1Config(task, ...)``).
TaskTable1Config = Table1Config


def _check_task(config: Table1Config) -> None:
    task = config.task
    if not isinstance(task, Task):
        raise TypeError(f"task must be a choicelfd.tasks.Task; got {type(task).__name__}")
    if task.valid_actions is None:
        raise ValueError(
            f"task {task.name!r} has no oracle (valid_actions): the Table I protocol "
            "corrects and judges against the valid actions of every recorded step"
        )
    changed = [k for k, v in _PAPER_ONLY.items() if getattr(config, k) != v]
    if changed:
        raise ValueError(
            f"{', '.join(changed)} apply to the paper's obstacle domain (task=None) only; on "
            f"task {task.name!r} give the policy's parameters as policy_params"
        )


def _env_kwargs(sensor_noise: float | None) -> dict[str, float]:
    return {} if sensor_noise is None else {"sensor_noise": float(sensor_noise)}


def _trials(library: TrialLibrary | TaskLibrary) -> TrialLibrary:
    """The one library behind ``library`` (a :class:`~choicelfd.data.TaskLibrary` is a view)."""
    return library.library if isinstance(library, TaskLibrary) else library


def _tolerated(step: Step, paper: bool) -> frozenset[Hashable]:
    """What a lenient teacher lets pass at ``step``: recorded, or the obstacle oracle's."""
    if step.tolerated_actions is not None:
        return step.tolerated_actions
    if paper:
        return tolerated_actions(step.true_state, step.valid_actions)
    return step.valid_actions


def _jsonable(value: Any) -> Any:
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_jsonable(v) for v in value]
    return str(value)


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
    learner = CBALearner(
        config.policy(arm, policy_seed), actions=config.actions, random_state=policy_seed
    )
    n_or = 0
    demos_per_trial: list[int] = []
    autonomy_per_trial: list[float] = []
    views = {i: config.trial_view(library, i) for i in dict.fromkeys(order)}
    for i in order:
        view = views[i]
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
    policy = learner.policy_
    assert policy is not None  # the first step of the first trial always asks

    # The final pass: every trial again, no learning. Whether the robot acts alone depends on
    # the state only, so one batch classification answers it; only in an option class does the
    # action depend on the previous one (commitment), and there ``decide`` is asked.
    rng = np.random.default_rng(np.random.SeedSequence(policy_seed, spawn_key=(1,)))
    steps = [(views[i], k) for i in order for k in range(len(views[i].actions))]
    states = np.concatenate([views[i].states for i in order])
    starts = np.cumsum([0] + [len(views[i].actions) for i in order])[:-1]
    first = np.zeros(len(steps), dtype=bool)
    first[starts] = True
    batch = policy.classify(states)
    n_steps, requests, wrong = len(steps), 0, 0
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
    n_autonomous = n_steps - requests

    closed: dict[str, int] = {}
    success: float | None = None
    closed_wrong: float | None = None
    if config.closed_loop_episodes:
        success, closed, closed_wrong = config.closed_loop(policy, library, closed_loop_seed)
    members = {a: a for a in config.actions}
    fidelity: dict[str, float | None] = {}
    if config.heldout_episodes:
        _, judged = run_on_teacher(
            policy, config.heldout_task(library), config.heldout_episodes, config.heldout_seed()
        )
        assert judged is not None
        # None where undefined (no choice offered: precision has no denominator)
        fidelity = {
            k: None if math.isnan(v) else v for k, v in ((k, judged.to_dict()[k]) for k in FIDELITY)
        }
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
        or_=int(n_or),
        final_autonomy=n_autonomous / n_steps,
        final_wrong=wrong / n_autonomous if n_autonomous else 0.0,
        final_requests=requests,
        final_corrections=wrong,
        closed_loop_success=success,
        closed_loop=closed,
        demos_per_trial=tuple(demos_per_trial),
        autonomy_per_trial=tuple(autonomy_per_trial),
        option_classes=tuple(o.name for o in policy.option_classes_),
        misclassified=int(policy.misclassified_.sum()),
        fidelity=fidelity,
        closed_loop_wrong=closed_wrong,
        policy=policy,
        states=learner.X_,
        # The task's own action values (Action members here), whatever the learner stored.
        actions=tuple(members.get(a, a) for a in learner.y_),
    )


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


def _mean_std(values: Sequence[float]) -> dict[str, float]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        return {"mean": math.nan, "std": math.nan}
    std = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std}


def summarize(evaluations: Sequence[Evaluation]) -> dict[str, dict[str, Any]]:
    """Per arm: the completeness rates and the mean and sample standard deviation of each count."""
    arms: dict[str, dict[str, Any]] = {}
    for arm in ARMS:
        rows = [e for e in evaluations if e.arm == arm]
        if not rows:
            continue
        out: dict[str, Any] = {
            "n": len(rows),
            "complete_rate": float(np.mean([e.complete for e in rows])),
            "behavioural_complete_rate": float(np.mean([e.behavioural_complete for e in rows])),
        }
        for name in COUNTS:
            out[name] = _mean_std([getattr(e, "or_" if name == "or" else name) for e in rows])
        for name in _measures(rows):
            vals = [getattr(e, name) for e in rows if getattr(e, name) is not None]
            out[name] = _mean_std(vals)
        out["option_class_rate"] = float(np.mean([bool(e.option_classes) for e in rows]))
        if all(e.fidelity for e in rows):
            # None where a policy offered no choice at all (precision undefined): left out
            out["fidelity"] = {
                k: _mean_std([v for e in rows if (v := e.fidelity[k]) is not None])
                for k in FIDELITY
            }
        arms[arm] = out
    return arms


def _pairs(evaluations: Sequence[Evaluation]) -> list[tuple[Evaluation, Evaluation]]:
    by = {(e.arm, e.evaluation): e for e in evaluations}
    idx = sorted({e.evaluation for e in evaluations})
    return [(by["CE", i], by["CE-Opt", i]) for i in idx if ("CE", i) in by and ("CE-Opt", i) in by]


def _mcnemar(a: Sequence[bool], b: Sequence[bool]) -> dict[str, Any]:
    from scipy.stats import binomtest

    only_a = int(sum(x and not y for x, y in zip(a, b, strict=True)))
    only_b = int(sum(y and not x for x, y in zip(a, b, strict=True)))
    n = only_a + only_b
    p = 1.0 if n == 0 else float(binomtest(only_a, n, 0.5).pvalue)
    return {
        "test": "McNemar exact (two-sided binomial on the discordant pairs)",
        "ce_only": only_a,
        "ce_opt_only": only_b,
        "p_value": p,
    }


def _wilcoxon(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    from scipy.stats import wilcoxon

    diff = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    out: dict[str, Any] = {
        "test": "Wilcoxon signed-rank (two-sided, CE-Opt - CE)",
        "median_difference": float(np.median(diff)) if diff.size else math.nan,
    }
    if diff.size == 0 or np.all(diff == 0):
        out.update(statistic=None, p_value=1.0)
        return out
    res = wilcoxon(a, b)
    out.update(statistic=float(res.statistic), p_value=float(res.pvalue))
    return out


def paired_tests(evaluations: Sequence[Evaluation]) -> dict[str, dict[str, Any]]:
    """Paired tests of CE against CE-Opt on the same orders, one per column of the table."""
    pairs = _pairs(evaluations)
    ce = [p[0] for p in pairs]
    opt = [p[1] for p in pairs]
    tests: dict[str, dict[str, Any]] = {
        "complete": _mcnemar([e.complete for e in ce], [e.complete for e in opt]),
        "behavioural_complete": _mcnemar(
            [e.behavioural_complete for e in ce], [e.behavioural_complete for e in opt]
        ),
    }
    for name in (*COUNTS, *_measures(evaluations)):
        attr = "or_" if name == "or" else name
        pa = [(getattr(x, attr), getattr(y, attr)) for x, y in pairs]
        pa = [(x, y) for x, y in pa if x is not None and y is not None]
        tests[name] = _wilcoxon([x for x, _ in pa], [y for _, y in pa])
    for t in tests.values():
        t["n_pairs"] = len(pairs)
    return tests


@dataclass(frozen=True)
class Table1Result:
    """The outcome of :func:`run_table1`.

    Attributes
    ----------
    config : Table1Config
    library : TrialLibrary or TaskLibrary
    evaluations : tuple of Evaluation
        Both arms, evaluation by evaluation (CE then CE-Opt).
    seconds : float
        Wall-clock time of the evaluations.
    """

    config: Table1Config
    library: TrialLibrary | TaskLibrary
    evaluations: tuple[Evaluation, ...]
    seconds: float = 0.0

    @property
    def arms(self) -> dict[str, dict[str, Any]]:
        """:func:`summarize` of the evaluations."""
        return summarize(self.evaluations)

    @property
    def tests(self) -> dict[str, dict[str, Any]]:
        """:func:`paired_tests` of the evaluations."""
        return paired_tests(self.evaluations)

    def arm(self, name: str) -> list[Evaluation]:
        """The evaluations of one arm, in order."""
        return [e for e in self.evaluations if e.arm == name]

    def to_json(self) -> dict[str, Any]:
        """The ``table1.json`` document: config, paper, arms, evaluations, tests."""
        lib = self.library
        config = self.config.to_dict()
        config["library"] = {
            "n_trials": len(lib),
            "n_steps": lib.n_steps,
            "multi_valid_fraction": lib.multi_valid_fraction,
            "recording": dict(lib.config),
        }
        if isinstance(lib, TaskLibrary):
            config["library"]["teacher_success"] = lib.success_rate
        config["seconds"] = self.seconds
        doc: dict[str, Any] = {"config": config}
        if self.config.paper is not None:
            doc["paper"] = self.config.paper
        doc.update(
            arms=self.arms, evaluations=[e.row() for e in self.evaluations], tests=self.tests
        )
        return doc

    def to_markdown(self) -> str:
        """Table I, ours beside the paper's (if any), with the paired p-values, in Markdown."""
        arms, tests, paper_table = self.arms, self.tests, self.config.paper
        head = (
            "| arm | source | complete (strict) | complete (behavioural) | total | CE | CD | OR "
            "| final autonomy | final wrong | closed-loop success |"
        )
        lines = [head, "|" + "---|" * 11]

        def ms(d: Mapping[str, float], digits: int = 1, pct: bool = False) -> str:
            if pct:
                return f"{100 * d['mean']:.0f}% ± {100 * d['std']:.0f}"
            return f"{d['mean']:.{digits}f} ± {d['std']:.{digits}f}"

        for arm in ARMS:
            if paper_table is not None:
                paper = paper_table[arm]
                lines.append(
                    f"| {arm} | paper | {paper['complete_rate']:.0%} | – | "
                    + " | ".join(ms(paper[c], 0 if c != "ce" or arm == "CE" else 1) for c in COUNTS)
                    + " | – | – | – |"
                )
            if arm not in arms:
                continue
            a = arms[arm]
            lines.append(
                f"| {arm} | ours | {a['complete_rate']:.0%} | "
                f"{a['behavioural_complete_rate']:.0%} | "
                + " | ".join(ms(a[c]) for c in COUNTS)
                + f" | {ms(a['final_autonomy'], pct=True)} | {ms(a['final_wrong'], pct=True)} | "
                + (
                    f"{ms(a['closed_loop_success'], pct=True)} |"
                    if not math.isnan(a["closed_loop_success"]["mean"])
                    else "– |"
                )
            )
        cols = ("complete", "behavioural_complete", *COUNTS, *_MEASURES)
        lines.append(
            "| paired test | p-value | " + " | ".join(_p(tests[c]["p_value"]) for c in cols) + " |"
        )
        return "\n".join(lines)

    def alone_markdown(self) -> str:
        """Success and wrong actions of the final policies alone on a task ("" otherwise)."""
        arms = self.arms
        if not arms or not all("closed_loop_wrong" in a for a in arms.values()):
            return ""
        lines = [
            "| arm | success alone | wrong actions alone (share of steps) | steps it would have "
            "asked |",
            "|---|---|---|---|",
        ]
        for arm in ARMS:
            rows = [e for e in self.arm(arm) if e.closed_loop]
            if not rows:
                continue
            a = arms[arm]
            steps = sum(e.closed_loop["steps"] for e in rows)
            asked = sum(e.closed_loop["unconfident_steps"] for e in rows)
            lines.append(
                f"| {arm} | {100 * a['closed_loop_success']['mean']:.0f}% ± "
                f"{100 * a['closed_loop_success']['std']:.0f} | "
                f"{100 * a['closed_loop_wrong']['mean']:.1f}% ± "
                f"{100 * a['closed_loop_wrong']['std']:.1f} | "
                f"{100 * asked / steps if steps else 0:.1f}% |"
            )
        return "\n".join(lines)

    def fidelity_markdown(self) -> str:
        """Choice-set fidelity of the final policies on the held-out trials ("" if skipped)."""
        arms = self.arms
        if not all("fidelity" in a for a in arms.values()):
            return ""
        lines = [
            "| arm | precision vs valid | precision vs tolerated | recall | steps offering an "
            "invalid action | held-out wrong, strict / lenient |",
            "|" + "---|" * 6,
        ]

        def m(f: Mapping[str, Mapping[str, float]], k: str, pct: bool = False) -> str:
            v = f[k]["mean"]
            return "–" if math.isnan(v) else (f"{100 * v:.1f}%" if pct else f"{v:.2f}")

        for arm, a in arms.items():
            f = a["fidelity"]

            lines.append(
                f"| {arm} | {m(f, 'precision')} | {m(f, 'precision_tolerated')} | "
                f"{m(f, 'recall')} | {m(f, 'invalid_offer_share', True)} | "
                f"{m(f, 'wrong_share', True)} / {m(f, 'wrong_share_tolerated', True)} |"
            )
        return "\n".join(lines)

    def format_table(self) -> str:
        """A plain-text report for the terminal: the table and how it was made."""
        cfg, lib = self.config, self.library
        n = len(self.arm("CE"))
        lines = [
            f"Table I: {n} evaluations per arm, each presenting {len(lib)} trials "
            f"({lib.n_steps} steps, {lib.multi_valid_fraction:.0%} with several valid actions) "
            f"in a random order, the same orders for both arms. {cfg.describe()}.",
            "",
            self.to_markdown(),
            "",
            "complete (strict): every threshold 0 at the end; (behavioural): a final pass without "
            "learning asked for nothing. final wrong: share of that pass's autonomous actions the "
            "teacher rejects. p-values: McNemar exact for completeness, Wilcoxon signed-rank for "
            "the rest, paired by order.",
        ]
        alone = self.alone_markdown()
        if alone:
            lines += [
                "",
                f"Alone in the task's environment, {cfg.closed_loop_episodes} episodes per final "
                f"policy (the teacher succeeded in {getattr(lib, 'success_rate', math.nan):.0%} "
                "of the recorded trials; wrong: actions outside the oracle's valid set):",
                "",
                alone,
            ]
        fidelity = self.fidelity_markdown()
        if fidelity:
            lines += [
                "",
                f"Choice-set fidelity on {cfg.heldout_episodes} held-out teacher trials (a seed of "
                "their own, never trained on): at every step the final policy's offered choices "
                + (
                    "at the noisy state against the oracle's valid actions at the true state "
                    if cfg.paper is not None
                    else "at the state the robot sees against the oracle's valid actions "
                )
                + "(means over evaluations).",
                "",
                fidelity,
            ]
        return "\n".join(lines)


def _p(p: float) -> str:
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _check_library(config: Table1Config, library: Any) -> None:
    """Refuse a library that was not recorded on ``config``'s task."""
    task = config.task
    if task is None:
        if not isinstance(library, TrialLibrary):
            raise TypeError(
                "library must be a TrialLibrary of the obstacle domain for the paper's "
                f"Table1Config; got {type(library).__name__}"
            )
        return
    if not isinstance(library, TrialLibrary | TaskLibrary):
        raise TypeError(
            f"library must be a TrialLibrary or a TaskLibrary; got {type(library).__name__}"
        )
    lib = _trials(library)
    if lib.config.get("task", task.name) != task.name or tuple(lib.action_values) != tuple(
        task.actions
    ):
        names = [task.name_of(a) for a in task.actions]
        raise ValueError(
            f"library was recorded on task {lib.config.get('task')!r} with actions "
            f"{lib.config.get('action_names')}, not on {task.name!r} with {names}"
        )


def run_table1(
    config: Table1Config | None = None,
    *,
    library: TrialLibrary | TaskLibrary | None = None,
    jobs: int | None = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: bool | None = None,
    arms: Sequence[str] = ARMS,
) -> Table1Result:
    """Run the Table I experiment.

    Parameters
    ----------
    config : Table1Config, optional
        Defaults to ``Table1Config()`` (the paper's 20 evaluations of 50 trials in the obstacle
        domain); ``Table1Config(task)`` runs the protocol on ``task``.
    library : TrialLibrary or TaskLibrary, optional
        The library to replay, recorded on the configuration's task (the obstacle domain's
        :class:`~choicelfd.data.TrialLibrary` for the paper's); recorded from ``config`` when
        omitted.
    jobs, backend, scheduler, progress
        See :func:`~choicelfd.experiments.runner.run_tasks`. The result does not depend on them.
    arms : sequence of str, default ("CE", "CE-Opt")

    Returns
    -------
    Table1Result

    Examples
    --------
    >>> from choicelfd.experiments import Table1Config, run_table1
    >>> res = run_table1(Table1Config(evaluations=1, trials=2, closed_loop_episodes=1))
    >>> sorted(res.arms)
    ['CE', 'CE-Opt']
    """
    config = Table1Config() if config is None else config
    if not isinstance(config, Table1Config):
        raise TypeError(f"config must be a Table1Config; got {type(config).__name__}")
    if library is not None:
        _check_library(config, library)
    for arm in arms:
        if arm not in ARMS:
            raise ValueError(f"arms must be among {ARMS}; got {arm!r}")
    library = config.record() if library is None else library
    tasks = [_Task(library, config, arm, e) for e in range(config.evaluations) for arm in arms]
    start = time.perf_counter()
    evaluations = run_tasks(
        _run_task,
        tasks,
        jobs=jobs,
        backend=backend,
        scheduler=scheduler,
        progress=progress,
        desc="Table I",
    )
    seconds = time.perf_counter() - start
    logger.info("%d evaluations in %.1f s", len(evaluations), seconds)
    return Table1Result(config, library, tuple(evaluations), seconds)
