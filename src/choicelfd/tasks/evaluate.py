"""Judge a learned policy on a task: alone in the environment, and against the oracle.

Two ways to look at a final policy, both with the task's oracle of valid actions (which the
policy never reads):

- :func:`run_alone`: the policy drives for whole episodes with nobody to ask (where it would have
  asked, it takes its own best action). Success alone, wrong actions, and how often it would have
  asked.
- :func:`run_on_teacher`: the teacher drives (held-out trials) and the policy is asked at every
  state the teacher visits. At each step the policy's offered ``choices`` are compared with the
  oracle's valid actions: *choice-set fidelity*.

Choice-set fidelity, per step with offered set ``C`` and valid set ``V`` (and tolerated set ``T``):

- ``precision``: among steps offering a choice (``|C| > 1``), the share with ``C`` within ``V``;
  ``precision_tolerated`` the same against ``T``;
- ``recall``: among steps where several actions are valid (``|V| > 1``), the share where the
  policy offers at least two of them;
- ``invalid_offer_share``: the share of all steps whose offered set holds an invalid action;
- ``wrong_share`` / ``wrong_share_tolerated``: the share of steps whose action is not valid
  (not tolerated);
- ``alone_wrong_share`` / ``alone_wrong_share_tolerated``: the same among the steps where the
  policy would have acted alone (it would not have asked): what a policy's ``risk`` is about.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from sklearn.utils.validation import check_is_fitted

from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks.base import Task

__all__ = ["ChoiceFidelity", "EpisodeResult", "run_alone", "run_on_teacher", "run_teacher"]


@dataclass
class _Tally:
    steps: int = 0
    judged: int = 0
    offered: int = 0
    offered_within_valid: int = 0
    offered_within_tolerated: int = 0
    several_valid: int = 0
    several_valid_offered: int = 0
    invalid_offers: int = 0
    wrong: int = 0
    wrong_tolerated: int = 0
    asked: int = 0
    alone: int = 0
    alone_wrong: int = 0
    alone_wrong_tolerated: int = 0

    def add(
        self,
        action: Hashable,
        choices: frozenset[Hashable],
        valid: frozenset[Hashable] | None,
        tolerated: frozenset[Hashable] | None,
        asked: bool,
    ) -> None:
        self.steps += 1
        self.asked += bool(asked)
        if valid is None or tolerated is None:  # no oracle: nothing to judge against
            return
        self.judged += 1
        if len(choices) > 1:
            self.offered += 1
            self.offered_within_valid += choices <= valid
            self.offered_within_tolerated += choices <= tolerated
        if len(valid) > 1:
            self.several_valid += 1
            self.several_valid_offered += len(choices & valid) > 1
        self.invalid_offers += not choices <= valid
        self.wrong += action not in valid
        self.wrong_tolerated += action not in tolerated
        if not asked:
            self.alone += 1
            self.alone_wrong += action not in valid
            self.alone_wrong_tolerated += action not in tolerated


def _share(num: int, den: int) -> float:
    return num / den if den else float("nan")


@dataclass(frozen=True)
class ChoiceFidelity:
    """How well a policy's offered choices match the task's valid actions (module docstring)."""

    steps: int
    precision: float
    precision_tolerated: float
    recall: float
    invalid_offer_share: float
    wrong_share: float
    wrong_share_tolerated: float
    asked_share: float
    choice_steps: int
    several_valid_steps: int
    alone_steps: int = 0
    alone_wrong_share: float = float("nan")
    alone_wrong_share_tolerated: float = float("nan")

    @classmethod
    def _from(cls, t: _Tally) -> ChoiceFidelity:
        return cls(
            steps=t.steps,
            precision=_share(t.offered_within_valid, t.offered),
            precision_tolerated=_share(t.offered_within_tolerated, t.offered),
            recall=_share(t.several_valid_offered, t.several_valid),
            invalid_offer_share=_share(t.invalid_offers, t.judged),
            wrong_share=_share(t.wrong, t.judged),
            wrong_share_tolerated=_share(t.wrong_tolerated, t.judged),
            asked_share=_share(t.asked, t.steps),
            choice_steps=t.offered,
            several_valid_steps=t.several_valid,
            alone_steps=t.alone,
            alone_wrong_share=_share(t.alone_wrong, t.alone),
            alone_wrong_share_tolerated=_share(t.alone_wrong_tolerated, t.alone),
        )

    def to_dict(self) -> dict[str, Any]:
        """The figures as a plain dict (for JSON)."""
        return asdict(self)


@dataclass(frozen=True)
class EpisodeResult:
    """Episodes of a policy alone (:func:`run_alone`) or of the teacher (:func:`run_teacher`).

    Attributes
    ----------
    episodes, successes : int
    steps : int
        Steps over all episodes.
    fidelity : ChoiceFidelity
        Choice-set fidelity and wrong actions over the steps taken.
    """

    episodes: int
    successes: int
    steps: int
    fidelity: ChoiceFidelity

    @property
    def success_rate(self) -> float:
        """The share of successful episodes."""
        return self.successes / self.episodes if self.episodes else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The figures as a plain dict (for JSON)."""
        return {
            "episodes": self.episodes,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "steps": self.steps,
            **{f"fidelity_{k}": v for k, v in self.fidelity.to_dict().items()},
        }


Actor = Callable[[np.ndarray, np.random.Generator], tuple[Hashable, frozenset[Hashable], bool]]


def _actor(policy: Any, task: Task) -> tuple[Actor, Callable[[Hashable], None], Callable[[], None]]:
    """(act, executed, start) for a fitted ConfidencePolicy or any classifier with ``predict``.

    ``act(state, rng)`` returns (action, offered choices, whether it would ask); ``executed``
    tells it which action was taken (the commitment); ``start`` begins an episode.
    """
    if isinstance(policy, ConfidencePolicy):
        check_is_fitted(policy)
        episode = policy.episode()

        def act(x: np.ndarray, rng: np.random.Generator) -> tuple[Hashable, frozenset, bool]:
            episode.rng = rng
            d = episode.decide(x)
            return d.action, d.choices, not d.autonomous

        executed, start = episode.executed, episode.reset
        return act, executed, start
    if not hasattr(policy, "predict"):
        raise TypeError(
            "policy must be a fitted ConfidencePolicy or a classifier with predict(); got "
            f"{type(policy).__name__}"
        )

    def act_plain(x: np.ndarray, rng: np.random.Generator) -> tuple[Hashable, frozenset, bool]:
        a = policy.predict(x[None, :])[0]
        a = a.item() if isinstance(a, np.generic) else a
        return a, frozenset([a]), False

    return act_plain, lambda a: None, lambda: None


def _check_episodes(episodes: Any) -> int:
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(f"episodes must be a positive int; got {episodes!r}")
    return int(episodes)


def _seeds(seed: int, episodes: int) -> list[tuple[int, np.random.Generator]]:
    children = np.random.SeedSequence(seed).spawn(2 * episodes)
    return [
        (int(children[2 * i].generate_state(1)[0]), np.random.default_rng(children[2 * i + 1]))
        for i in range(episodes)
    ]


def run_alone(policy: Any, task: Task, episodes: int = 20, seed: int = 0) -> EpisodeResult:
    """Run ``policy`` alone for ``episodes`` episodes of ``task``.

    Episode ``i`` resets the environment with a seed from ``SeedSequence(seed)``'s children, so
    two policies run with the same ``seed`` meet the same starts.
    """
    episodes = _check_episodes(episodes)
    act, executed, start = _actor(policy, task)
    env = task.make_env()
    tally = _Tally()
    successes = steps = 0
    for env_seed, rng in _seeds(seed, episodes):
        obs, info = env.reset(seed=env_seed)
        start()
        terminated = truncated = False
        rewards: list[float] = []
        while not (terminated or truncated) and len(rewards) < task.max_steps:
            x = task.features(obs)
            action, choices, asked = act(x, rng)
            tally.add(action, choices, task.valid(env), task.tolerated(env), asked)
            obs, reward, terminated, truncated, info = env.step(task.to_env(action))
            rewards.append(float(reward))
            executed(action)
        steps += len(rewards)
        successes += task.succeeded(obs, rewards, terminated, truncated, info)
    env.close()
    return EpisodeResult(episodes, successes, steps, ChoiceFidelity._from(tally))


def run_teacher(task: Task, episodes: int = 20, seed: int = 0) -> EpisodeResult:
    """The teacher's own episodes: its success rate is the reference for a learned policy."""
    return run_on_teacher(None, task, episodes, seed)[0]


def run_on_teacher(
    policy: Any, task: Task, episodes: int = 20, seed: int = 0
) -> tuple[EpisodeResult, ChoiceFidelity | None]:
    """Held-out trials: the teacher drives, and ``policy`` (if any) is asked at every state.

    Returns the teacher's episodes and the policy's choice-set fidelity on the states it
    visited (``None`` without a policy). The policy's commitment follows the teacher's
    actions, as in a replay.
    """
    episodes = _check_episodes(episodes)
    env = task.make_env()
    teacher_rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    teacher = task.new_teacher(env, teacher_rng)
    probe = None if policy is None else _actor(policy, task)
    own, judged = _Tally(), _Tally()
    successes = steps = 0
    for env_seed, rng in _seeds(seed, episodes):
        obs, info = env.reset(seed=env_seed)
        teacher.reset()
        if probe is not None:
            probe[2]()
        terminated = truncated = False
        rewards: list[float] = []
        while not (terminated or truncated) and len(rewards) < task.max_steps:
            x = task.features(obs)
            valid, tolerated = task.valid(env), task.tolerated(env)
            action = teacher.demonstrate(x)
            own.add(action, frozenset([action]), valid, tolerated, False)
            if probe is not None:
                p_action, choices, asked = probe[0](x, rng)
                judged.add(p_action, choices, valid, tolerated, asked)
            obs, reward, terminated, truncated, info = env.step(task.to_env(action))
            rewards.append(float(reward))
            if probe is not None:
                probe[1](action)
        steps += len(rewards)
        successes += task.succeeded(obs, rewards, terminated, truncated, info)
    env.close()
    result = EpisodeResult(episodes, successes, steps, ChoiceFidelity._from(own))
    return result, None if policy is None else ChoiceFidelity._from(judged)
