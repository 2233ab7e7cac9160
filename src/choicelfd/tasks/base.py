"""A task: a Gymnasium environment, a teacher for it, and the oracle that judges a policy.

Confidence-Based Autonomy needs three things from a domain: states the robot sees (a feature
vector per observation), a teacher who answers requests and corrects mistakes, and, to evaluate
what was learned, the actions that are really right at each true state. :class:`Task` bundles
them so that the learning loop, the Table I protocol and the baselines run unchanged on the
obstacle domain, on highway driving or on a grid world.

The oracle (``valid_actions``, ``tolerated_actions``) is for evaluation only: no policy and no
learner reads it.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SUCCESS_SIGNATURE",
    "SuccessRuleWarning",
    "Task",
    "default_success",
    "flatten_observation",
]


def flatten_observation(observation: Any) -> NDArray[np.float64]:
    """The default feature function: an observation as a flat vector of floats.

    ``Box`` observations of any shape are flattened, ``Discrete`` ones (a Python or numpy int)
    become a one-coordinate vector; ``Dict`` and ``Tuple`` observations need a feature function
    of the task's own.
    """
    if isinstance(observation, dict | tuple):
        raise TypeError(
            f"a {type(observation).__name__} observation needs a feature function "
            "(Task(features=...)) that turns it into a vector of numbers"
        )
    arr = np.asarray(observation, dtype=np.float64).reshape(-1)
    if arr.size == 0:
        raise ValueError("the observation is empty: a state needs at least one coordinate")
    return arr


def default_success(
    rewards: Sequence[float], terminated: bool, truncated: bool, info: Mapping[str, Any]
) -> bool | None:
    """The library's success rule for an ended episode; ``None`` where it cannot tell.

    In order:

    1. ``info["is_success"]``, where the environment reports it;
    2. an episode cut off by a time limit (``truncated``: the environment's, or the task's
       ``max_steps``) succeeded when every step was rewarded above 0, a reward for staying up
       (CartPole's pole held until the time limit), and failed otherwise (the goal not reached
       in time: FrozenLake, MiniGrid);
    3. an episode that terminated succeeded when its final reward is above every earlier one,
       a reward for reaching the goal (FrozenLake's and MiniGrid's goal, after rewards of 0);
       in a one-step episode, when that reward is above 0;
    4. it failed when the final reward is the same positive reward as every step before (the
       end of a reward for staying up: CartPole's pole fell), below every earlier one (a
       penalty), or when no step was rewarded at all (a FrozenLake hole, MiniGrid's lava);
    5. otherwise it cannot tell (``None``), for instance a constant cost per step up to
       termination, which may end at a goal (MountainCar) or a failure.

    Parameters
    ----------
    rewards : sequence of float
        The rewards of the episode's steps, in order (the last is the final step's).
    terminated, truncated : bool
        How the episode ended, as ``env.step`` said on its final step.
    info : mapping
        The final step's ``info``.
    """
    if "is_success" in info:
        return bool(info["is_success"])
    r = [float(x) for x in rewards]
    if not r:
        return False
    last, earlier = r[-1], r[:-1]
    if not terminated:
        return all(x > 0 for x in r)
    if not earlier:
        return True if last > 0 else (False if last == 0 else None)
    if last > max(earlier):
        return True
    if all(x > 0 for x in r) or last < min(earlier) or all(x == 0 for x in r):
        return False
    return None


class SuccessRuleWarning(UserWarning):
    """The default success rule could not tell whether an episode succeeded (``Task(success=)``)."""


#: What ``Task(success=...)`` is called with, in ``env.step``'s order.
SUCCESS_SIGNATURE = "success(observation, reward, terminated, truncated, info)"


def _takes(fn: Callable[..., Any], n: int) -> tuple[bool, str]:
    """Whether ``fn`` can be called with ``n`` positional arguments, and its signature as text.

    A callable whose signature cannot be read (some built-ins) is taken on trust.
    """
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return True, "(...)"
    try:
        sig.bind(*range(n))
    except TypeError:
        return False, str(sig)
    return True, str(sig)


def _callable_name(fn: Any) -> str:
    return str(getattr(fn, "__qualname__", None) or type(fn).__name__)


_TEACHER_METHODS = ("demonstrate", "correct", "reset")


def _check_teacher(teacher: Any, what: str) -> None:
    """Refuse a teacher (or teacher class) without the three methods a task's teacher needs."""
    missing = [m for m in _TEACHER_METHODS if not callable(getattr(teacher, m, None))]
    if missing:
        raise TypeError(
            "make_teacher must make a teacher with demonstrate(state), correct(state, action) "
            f"and reset() (reset starts each episode); {what} has no "
            + " and no ".join(f"{m}()" for m in missing)
        )


@dataclass(frozen=True)
class Task:
    """One domain to teach: its environment, features, teacher and oracle.

    Parameters
    ----------
    name : str
        Short name (``"obstacle"``, ``"highway"``, ``"minigrid"``), used in file names.
    make_env : callable
        ``make_env()`` returns a new environment; episodes are started with
        ``env.reset(seed=...)``.
    make_teacher : callable
        ``make_teacher(env, rng)`` returns a teacher watching ``env`` (it reads the true state
        from it): an object with ``demonstrate(state)``, ``correct(state, action)`` and
        ``reset()`` (the :class:`~choicelfd.Teacher` protocol). ``rng`` is a
        ``numpy.random.Generator`` for the teacher's own choices. A class is checked for the
        three methods when the task is made; what a factory returns, when it is called
        (:meth:`new_teacher`).
    actions : sequence of hashable
        The actions, in the environment's order; each is sent as ``env.step(to_env(action))``.
        Policies learn these values as labels.
    valid_actions : callable, optional
        ``valid_actions(env)``: the actions that are right at the environment's current true
        state (the oracle; evaluation only). Without it a policy is judged by success alone
        (choice-set fidelity and wrong actions are not defined).
    success : callable, optional
        ``success(observation, reward, terminated, truncated, info)``: whether an ended
        episode succeeded, given its final step as ``env.step`` returned it. An episode cut
        off by ``max_steps`` is given ``truncated=True``. Default (``None``):
        :func:`default_success` on the episode's rewards: ``info["is_success"]`` where the
        environment reports it; a termination rewarded above every earlier step (a goal, as
        FrozenLake's and MiniGrid's); reaching the time limit rewarded at every step (CartPole
        held up). Where that rule cannot tell, the episode counts as a failure and a
        :class:`SuccessRuleWarning` says so, once per task.
    action_names : sequence of str, optional
        Readable names of ``actions`` (default: ``str`` of each).
    features : callable, optional
        Observation to state vector; default :func:`flatten_observation`.
    tolerated_actions : callable, optional
        ``tolerated_actions(env)``: the actions a lenient teacher lets pass (a superset of
        ``valid_actions``); default the valid ones.
    binding_actions : frozenset, optional
        The actions that commit the robot for the rest of an episode (sidesteps, lane
        changes); ``None`` when no action binds.
    max_steps : int, default 100
        Steps after which an episode is cut off (counted as a failure unless ``success`` says
        otherwise).
    to_env : callable, optional
        Action value to what ``env.step`` takes; default ``int``, so actions that are not
        integers (``"LEFT"``) need one of their own, such as
        ``{"LEFT": 0, "RIGHT": 1}.__getitem__``.
    description : str, optional
    """

    name: str
    make_env: Callable[[], gym.Env]
    make_teacher: Callable[[gym.Env, np.random.Generator], Any]
    actions: Sequence[Hashable]
    valid_actions: Callable[[gym.Env], frozenset[Hashable]] | None = None
    success: Callable[[Any, float, bool, bool, dict[str, Any]], bool] | None = None
    action_names: Sequence[str] | None = None
    features: Callable[[Any], NDArray[np.float64]] = flatten_observation
    tolerated_actions: Callable[[gym.Env], frozenset[Hashable]] | None = None
    binding_actions: frozenset[Hashable] | None = None
    max_steps: int = 100
    to_env: Callable[[Any], Any] = int
    description: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string; got {self.name!r}")
        for attr in ("make_env", "make_teacher", "valid_actions", "success", "features"):
            if attr in ("valid_actions", "success") and getattr(self, attr) is None:
                continue
            if not callable(getattr(self, attr)):
                raise TypeError(f"{attr} must be callable; got {getattr(self, attr)!r}")
        fits, sig = _takes(self.make_teacher, 2)
        if not fits:
            raise TypeError(
                "make_teacher must be called as make_teacher(env, rng): the environment the "
                "teacher watches and a numpy.random.Generator for its own choices; got "
                f"{_callable_name(self.make_teacher)}{sig}"
            )
        if isinstance(self.make_teacher, type):
            _check_teacher(self.make_teacher, self.make_teacher.__name__)
        if self.to_env is int:
            for a in self.actions:
                try:
                    int(a)  # type: ignore[call-overload]
                except (TypeError, ValueError):
                    raise TypeError(
                        f"actions {tuple(self.actions)!r} are sent to env.step as "
                        f"to_env(action), by default int(action), and {a!r} is not an integer: "
                        "pass to_env= (for instance {'LEFT': 0, 'RIGHT': 1}.__getitem__), or "
                        "give the environment's integer actions with action_names="
                    ) from None
        if self.success is not None:
            fits, sig = _takes(self.success, 5)
            if not fits:
                old = (
                    " (the old success(info, terminated, truncated): put observation and reward "
                    "first and info last)"
                    if _takes(self.success, 3)[0]
                    else ""
                )
                raise TypeError(
                    f"success must be called as {SUCCESS_SIGNATURE}, the final step as env.step "
                    f"returns it; got {_callable_name(self.success)}{sig}{old}"
                )
        object.__setattr__(self, "_warned_success", [])
        if len(self.actions) < 1 or len(set(self.actions)) != len(self.actions):
            raise ValueError(f"actions must be distinct and non-empty; got {self.actions!r}")
        if self.action_names is not None and len(self.action_names) != len(self.actions):
            raise ValueError(
                f"action_names has {len(self.action_names)} names for {len(self.actions)} actions"
            )
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int):
            raise TypeError(f"max_steps must be an int; got {self.max_steps!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1; got {self.max_steps}")

    @property
    def commit_actions(self) -> frozenset[Hashable]:
        """``binding_actions`` as a commitment rule's ``actions`` (an empty set when none bind).

        A commitment rule with ``actions=None`` makes *every* action bind; a task without
        binding actions needs the empty set instead.
        """
        return frozenset() if self.binding_actions is None else frozenset(self.binding_actions)

    def with_commitment(self, policy: Any) -> Any:
        """``policy`` with its commitment rule binding this task's binding actions; returned.

        Examples
        --------
        >>> from choicelfd import ConfidencePolicy
        >>> from choicelfd.tasks import obstacle_task
        >>> policy = obstacle_task().with_commitment(ConfidencePolicy())
        >>> sorted(a.name for a in policy.commitment.actions)
        ['L', 'R']
        """
        if getattr(policy, "commitment", None) is not None:
            policy.set_params(commitment__actions=self.commit_actions)
        return policy

    def new_teacher(self, env: gym.Env, rng: np.random.Generator) -> Any:
        """``make_teacher(env, rng)``, refused unless it has the three teacher methods."""
        teacher = self.make_teacher(env, rng)
        _check_teacher(teacher, f"the teacher make_teacher returned ({type(teacher).__name__})")
        return teacher

    @property
    def named_actions(self) -> dict[Hashable, str] | None:
        """``{action: name}`` from ``action_names`` (``None`` when the task gives none)."""
        if self.action_names is None:
            return None
        return dict(zip(self.actions, map(str, self.action_names), strict=True))

    def name_of(self, action: Hashable) -> str:
        """The readable name of ``action``."""
        if self.action_names is None:
            return str(getattr(action, "name", action))
        return str(self.action_names[list(self.actions).index(action)])

    def valid(self, env: gym.Env) -> frozenset[Hashable] | None:
        """The oracle's valid actions at ``env``'s true state (``None`` without an oracle)."""
        return None if self.valid_actions is None else self.valid_actions(env)

    def tolerated(self, env: gym.Env) -> frozenset[Hashable] | None:
        """The actions a lenient teacher accepts at ``env``'s true state (``None``: no oracle)."""
        if self.tolerated_actions is None:
            return self.valid(env)
        return self.tolerated_actions(env)

    def succeeded(
        self,
        observation: Any,
        rewards: Sequence[float],
        terminated: bool,
        truncated: bool,
        info: dict[str, Any],
    ) -> bool:
        """Whether an ended episode succeeded: ``success``, or :func:`default_success`.

        Parameters
        ----------
        observation : object
            The final observation.
        rewards : sequence of float
            The reward of every step of the episode, in order.
        terminated, truncated : bool
            As the final ``env.step`` returned them; an episode that ended without terminating
            was cut off by a time limit (the environment's or ``max_steps``), and is passed on
            as truncated.
        info : dict
            The final step's ``info``.
        """
        terminated = bool(terminated)
        truncated = bool(truncated) or not terminated
        if self.success is not None:
            reward = float(rewards[-1]) if len(rewards) else 0.0
            return bool(self.success(observation, reward, terminated, truncated, info))
        verdict = default_success(rewards, terminated, truncated, info)
        if verdict is None:
            warned: list[bool] = self._warned_success  # type: ignore[attr-defined]
            if not warned:
                warned.append(True)
                warnings.warn(
                    f"task {self.name!r}: the default success rule cannot tell whether an "
                    f"episode that terminated with reward {float(rewards[-1]):g} after "
                    f"{len(rewards)} steps succeeded, and counts it as a failure; pass "
                    f"Task(success=...), called as {SUCCESS_SIGNATURE}",
                    SuccessRuleWarning,
                    stacklevel=2,
                )
            return False
        return verdict
