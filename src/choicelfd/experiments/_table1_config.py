"""What defines a Table I run: its arms and columns, the paper's table, and the configuration.

:class:`Table1Config` runs the protocol over a :class:`~choicelfd.tasks.Task` with an oracle:
the paper's obstacle domain by default (``task=None``), or any other task. See
:mod:`choicelfd.experiments.table1` for the protocol.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, clone

from choicelfd.data.library import TrialLibrary
from choicelfd.data.task_library import TaskLibrary
from choicelfd.envs import Action
from choicelfd.experiments.closed_loop import run_closed_loop
from choicelfd.policy import ConfidencePolicy
from choicelfd.presets import paper_policy
from choicelfd.tasks import Task, obstacle_task, run_alone
from choicelfd.teachers.recording import record_library, record_task_library

__all__ = ["ARMS", "COUNTS", "FIDELITY", "PAPER", "Table1Config", "TaskTable1Config"]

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
    "alone_wrong_share",
    "alone_wrong_share_tolerated",
    "asked_share",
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

_STRICTNESS = ("lenient", "strict")


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}; got {value!r}")
    return int(value)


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


def _jsonable(value: Any) -> Any:
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_jsonable(v) for v in value]
    return str(value)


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
