"""The learning loop: Confident Execution and Corrective Demonstration (paper, section IV).

At every step the policy classifies the current state. When it is unsure (or the state is far
from every demonstration) the robot asks and the teacher demonstrates (CE); otherwise the robot
acts alone and the teacher may correct it (CD). Every demonstration is stored with the
decision-time state and the policy is retrained at once, so the next step already uses it.

The learner holds no I/O and no UI: a simulated teacher, a replayed library or a person at a
browser all come in through the :class:`~choicelfd.Teacher` protocol, or through
:meth:`CBALearner.decide` and :meth:`CBALearner.demonstrate` directly.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Hashable, Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import clone

from choicelfd.accel.cache import FitCache
from choicelfd.commitment import Episode
from choicelfd.data.records import Source, StepRecord
from choicelfd.policy import ConfidencePolicy, Decision
from choicelfd.teachers.base import Teacher

__all__ = ["CBALearner"]

logger = logging.getLogger(__name__)

# step() warns once when more than this share of the last _ASK_WINDOW steps asked the teacher,
# after at least _ASK_WARN_AFTER steps.
_ASK_WINDOW = 50
_ASK_WARN_SHARE = 0.9
_ASK_WARN_AFTER = 200

_NO_DATA = Decision(
    action=None,
    confidence=0.0,
    boundary=-1,
    threshold=0.0,
    autonomous=False,
    choices=frozenset(),
    reason="no_data",
    label="",
    distance=float("inf"),
)


class CBALearner:
    """Confidence-Based Autonomy: learn a policy by asking for and accepting demonstrations.

    Parameters
    ----------
    policy : ConfidencePolicy, optional
        The policy to train (cloned, so the argument is left untouched). Defaults to
        ``ConfidencePolicy()``.
    teacher : Teacher, optional
        Answers requests and corrects mistakes in :meth:`step`. Not needed when demonstrations
        arrive through :meth:`demonstrate` (for instance from a person at a console).
    actions : iterable, optional
        The actions a teacher may demonstrate. When given, any other action is refused with a
        ``ValueError`` and nothing is stored; when ``None``, new actions are accepted.
    random_state : int or None, optional
        Seeds the choice among an option's actions during :meth:`step`, and the policy's fits
        when the policy has no ``random_state`` of its own (so that a seeded learner repeats
        its run exactly).
    action_names : mapping of action to str, optional
        The actions' readable names, passed to every fit (``ConfidencePolicy.fit``'s
        ``action_names``: the policy's labels and option classes read ``O-DOWN|RIGHT``) and
        used in the learner's messages. :func:`~choicelfd.tasks.run_cba` passes its task's.

    Attributes
    ----------
    policy_ : ConfidencePolicy or None
        The current policy; ``None`` before the first demonstration.
    records_ : list of StepRecord
        One record per step.
    policy_version_ : int
        Number of retrains so far.
    n_ce_, n_cd_, n_autonomous_ : int
        Counters by source: demonstrations asked for (CE, including those given through
        :meth:`demonstrate` and :meth:`add_demonstrations`), corrections (CD), and steps the
        robot took alone. A run that asks on over 90% of 50 steps after 200 steps logs a warning.
    episode_ : Episode
        The current trial's :class:`~choicelfd.commitment.Episode`: it carries the commitment.
    commitment_ : hashable or None
        The action this trial is committed to (the last binding action taken); ``None`` at the
        start of a trial.

    Examples
    --------
    >>> from choicelfd import CBALearner, ConfidencePolicy
    >>> class Teacher:
    ...     def demonstrate(self, state):
    ...         return "F" if state[0] > 0 else "L"
    ...     def correct(self, state, action):
    ...         right = self.demonstrate(state)
    ...         return None if action == right else right
    >>> learner = CBALearner(ConfidencePolicy(random_state=0), Teacher(), random_state=0)
    >>> rec = learner.step([1.0, 0.0])
    >>> rec.source.value, rec.action
    ('ce', 'F')
    """

    def __init__(
        self,
        policy: ConfidencePolicy | None = None,
        teacher: Teacher | None = None,
        *,
        actions: Iterable[Hashable] | None = None,
        random_state: int | None = None,
        action_names: Mapping[Hashable, str] | None = None,
    ) -> None:
        if policy is not None and not isinstance(policy, ConfidencePolicy):
            raise TypeError(f"policy must be a ConfidencePolicy; got {type(policy).__name__}")
        if teacher is not None and not isinstance(teacher, Teacher):
            raise TypeError(
                "teacher must have demonstrate(state) and correct(state, action); got "
                f"{type(teacher).__name__}"
            )
        self.policy = ConfidencePolicy() if policy is None else policy
        self.teacher = teacher
        order = None if actions is None else list(dict.fromkeys(actions))
        self.actions = None if order is None else frozenset(order)
        self._action_order = order
        if action_names is not None and (
            not isinstance(action_names, Mapping)
            or not all(isinstance(v, str) for v in action_names.values())
        ):
            raise TypeError(
                "action_names must map each action to its name (a str), such as "
                f"{{1: 'DOWN', 2: 'RIGHT'}}; got {action_names!r:.80}"
            )
        self.action_names = None if action_names is None else dict(action_names)
        self.random_state = random_state
        self._rng = np.random.default_rng(random_state)
        self._states: list[NDArray[np.float64]] = []
        self._actions: list[Hashable] = []
        self._sources: list[Source] = []
        self._trials: list[int] = []  # the trial of each demonstration (novelty radius)
        self._corrects: list[Hashable | None] = []  # the robot's action a correction replaced
        self.policy_: ConfidencePolicy | None = None
        self.records_: list[StepRecord] = []
        self.policy_version_ = 0
        self.n_ce_ = 0
        self.n_cd_ = 0
        self.n_autonomous_ = 0
        self.trial_ = 0
        # Decides with the retrained policy_ once there is one; the template binds as it does.
        self.episode_ = Episode(self.policy, self._rng)
        self._n_features: int | None = None
        # Shared by every policy this learner fits: a retrain refits only the labels whose
        # points changed since the previous one (classifiers/_cache.py).
        self._fit_cache = FitCache()
        self._recent_asks: deque[bool] = deque(maxlen=_ASK_WINDOW)
        self._warned_asking = False

    # -- data ----------------------------------------------------------------------------------

    @property
    def X_(self) -> NDArray[np.float64]:
        """The demonstrated states, shape (n_demonstrations, n_features)."""
        if not self._states:
            return np.empty((0, self._n_features or 0))
        return np.vstack(self._states)

    @property
    def y_(self) -> list[Hashable]:
        """The demonstrated actions, in order."""
        return list(self._actions)

    @property
    def sources_(self) -> list[Source]:
        """How each demonstration was given (CE or CD), in order."""
        return list(self._sources)

    @property
    def corrects_(self) -> list[Hashable | None]:
        """For each demonstration, the robot's action it corrected (``None`` for a request)."""
        return list(self._corrects)

    @property
    def trials_(self) -> list[int]:
        """The trial each demonstration was given in, in order."""
        return list(self._trials)

    @property
    def commitment_(self) -> Hashable | None:
        """The action this trial is committed to (see :attr:`episode_`)."""
        return self.episode_.commitment

    @property
    def n_demonstrations(self) -> int:
        return len(self._actions)

    def _check_state(self, state: ArrayLike) -> NDArray[np.float64]:
        try:
            arr = np.array(state, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"state must be a vector of numbers; got {state!r}") from exc
        if arr.size == 0:
            raise ValueError("state is empty: it needs at least one coordinate")
        if self._n_features is not None and arr.size != self._n_features:
            raise ValueError(
                f"state has {arr.size} coordinates, but earlier states had {self._n_features}"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"state contains NaN or infinity: {arr}")
        arr.setflags(write=False)
        return arr

    def _check_action(self, action: Hashable, name: str) -> None:
        if action is None or not isinstance(action, Hashable):
            raise TypeError(f"{name} must be a hashable action, not {action!r}")
        if self.actions is not None and action not in self.actions:
            assert self._action_order is not None
            allowed = ", ".join(self._describe(a) for a in self._action_order)
            raise ValueError(
                f"{name} {self._describe(action)} is not one of the allowed actions [{allowed}]"
            )

    def _describe(self, action: Hashable) -> str:
        """An action in a message: its value as Python writes it, and its name when it has one."""
        names = self.action_names or {}
        text = repr(action.item() if isinstance(action, np.generic) else action)
        try:
            named = names.get(action)
        except TypeError:  # an unhashable value, refused elsewhere
            named = None
        return text if named is None else f"{text} ({named})"

    # -- the loop ------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trial: forget the previous action and reset the teacher if it can.

        The trial number moves on when the trial that ends holds a step or a demonstration
        (a caller that executes actions itself and only reports demonstrations, as the teaching
        console does, starts trials with this too).
        """
        ran = bool(self.records_) and self.records_[-1].trial == self.trial_
        if ran or (self._trials and self._trials[-1] == self.trial_):
            self.trial_ += 1
        self.episode_.reset()
        reset = getattr(self.teacher, "reset", None)
        if callable(reset):
            reset()

    def decide(self, state: ArrayLike) -> Decision:
        """The policy's decision for ``state``, honouring this trial's commitment.

        The commitment is the last action of the trial that binds; :meth:`step` keeps it, and a
        caller that executes actions itself reports each with :meth:`executed`.
        """
        x = self._check_state(state)
        if self.policy_ is None:
            return _NO_DATA
        return self.episode_.decide(x)

    def demonstrate(
        self,
        state: ArrayLike,
        action: Hashable,
        source: Source | str = Source.CE,
        *,
        corrects: Hashable | None = None,
    ) -> None:
        """Store a demonstration ``(state, action)`` and retrain the policy.

        The state is the one captured when the robot decided. ``corrects`` names, for a
        correction (``source="cd"``), the robot's own action that the teacher rejected there;
        the option classes read it (``ConfidencePolicy.fit(corrects=)``). If retraining fails,
        the demonstration is taken back, so the stored data stay as they were.
        """
        x = self._check_state(state)
        self._check_action(action, "action")
        source = Source(source)
        if source is Source.AUTONOMOUS:
            raise ValueError("source of a demonstration must be 'ce' or 'cd', not 'autonomous'")
        if corrects is not None:
            if source is not Source.CD:
                raise ValueError(
                    f"corrects names the action a correction replaced; source must be 'cd', "
                    f"got {source.value!r}"
                )
            self._check_action(corrects, "corrects")
        self._states.append(x)
        self._actions.append(action)
        self._sources.append(source)
        self._trials.append(self.trial_)
        self._corrects.append(corrects)
        try:
            self._retrain()
        except Exception:
            self._states.pop()
            self._actions.pop()
            self._sources.pop()
            self._trials.pop()
            self._corrects.pop()
            raise
        self._n_features = x.size
        if source is Source.CE:
            self.n_ce_ += 1
        else:
            self.n_cd_ += 1

    def add_demonstrations(
        self,
        X: ArrayLike,
        y: Iterable[Hashable],
        trials: Iterable[int] | None = None,
        *,
        corrects: Iterable[Hashable | None] | None = None,
    ) -> None:
        """Store many demonstrations at once and retrain once, e.g. to resume a session.

        ``trials`` gives the trial each was given in (as :meth:`demonstrate` records it); by
        default they are all of the current trial. Given, the learner goes on in a trial after
        all of them. ``corrects`` names, for each demonstration that was a correction, the
        robot's action it replaced (``None`` for one the robot asked for), as
        :meth:`demonstrate` takes it; by default every demonstration was asked for.
        """
        X = np.asarray(X, dtype=np.float64)
        y = list(y)
        if X.ndim != 2 or X.shape[0] != len(y):
            raise ValueError(
                f"X must have shape (n, n_features) with n = len(y) = {len(y)}; got {X.shape}"
            )
        groups = [self.trial_] * len(y) if trials is None else [int(t) for t in trials]
        if len(groups) != len(y):
            raise ValueError(f"trials must have one entry per demonstration ({len(y)})")
        replaced = [None] * len(y) if corrects is None else list(corrects)
        if len(replaced) != len(y):
            raise ValueError(f"corrects must have one entry per demonstration ({len(y)})")
        states = [self._check_state(row) for row in X]
        for i, (a, c) in enumerate(zip(y, replaced, strict=True)):
            self._check_action(a, f"y[{i}]")
            if c is not None:
                self._check_action(c, f"corrects[{i}]")
        sources = [Source.CE if c is None else Source.CD for c in replaced]
        n0 = len(self._states)
        self._states.extend(states)
        self._actions.extend(y)
        self._sources.extend(sources)
        self._trials.extend(groups)
        self._corrects.extend(replaced)
        try:
            self._retrain()
        except Exception:
            del self._states[n0:], self._actions[n0:], self._sources[n0:], self._trials[n0:]
            del self._corrects[n0:]
            raise
        if states:
            self._n_features = states[0].size
        n_cd = sources.count(Source.CD)
        self.n_ce_ += len(states) - n_cd
        self.n_cd_ += n_cd
        if trials is not None and groups:
            self.trial_ = max(self.trial_, max(groups) + 1)

    def _retrain(self) -> None:
        policy = clone(self.policy)
        if policy.random_state is None and self.random_state is not None:
            policy.set_params(random_state=self.random_state)
        policy.fit(
            np.vstack(self._states),
            self._actions,
            groups=self._trials,
            corrects=self._corrects,
            fit_cache=self._fit_cache,
            action_names=self.action_names,
        )
        self.policy_ = self.episode_.policy = policy
        self.policy_version_ += 1

    def step(self, state: ArrayLike, *, executed: Hashable | None = None) -> StepRecord:
        """One step of Confident Execution with Corrective Demonstration.

        Asks the teacher when the policy is not confident (CE); otherwise takes the policy's
        action and lets the teacher correct it (CD). Returns the record of the step, whose
        ``action`` is the one the robot executes. ``executed`` names the action that was
        actually carried out when it is another (a replay, whose states follow the recorded
        trajectory): the commitment follows it.
        """
        if self.teacher is None:
            raise ValueError("step() needs a teacher; pass teacher= or use decide()/demonstrate()")
        x = self._check_state(state)
        decision = self.decide(x)
        version = self.policy_version_
        if not decision.autonomous:
            action = self.teacher.demonstrate(x)
            self._check_action(action, "the teacher's demonstration")
            self.demonstrate(x, action, Source.CE)
            source = Source.CE
        else:
            correction = self.teacher.correct(x, decision.action)
            if correction is not None and correction != decision.action:
                self._check_action(correction, "the teacher's correction")
                self.demonstrate(x, correction, Source.CD, corrects=decision.action)
                action, source = correction, Source.CD
            else:
                action, source = decision.action, Source.AUTONOMOUS
                self.n_autonomous_ += 1
        record = StepRecord(
            index=len(self.records_),
            trial=self.trial_,
            state=x,
            action=action,
            source=source,
            policy_action=decision.action,
            confidence=decision.confidence,
            threshold=decision.threshold,
            choices=decision.choices,
            label=decision.label,
            reason=decision.reason,
            policy_version=version,
        )
        self.records_.append(record)
        self._watch_asking(source is Source.CE)
        self.executed(action if executed is None else executed)
        return record

    def _watch_asking(self, asked: bool) -> None:
        """Log a warning, once, when the robot asks on almost every step of a long run."""
        self._recent_asks.append(asked)
        if (
            not self._warned_asking
            and len(self.records_) >= _ASK_WARN_AFTER
            and sum(self._recent_asks) > _ASK_WARN_SHARE * len(self._recent_asks)
        ):
            self._warned_asking = True
            logger.warning(
                "CBALearner: the robot asked the teacher on %d of the last %d steps after %d "
                "steps: the policy is not becoming confident (the teacher's answers conflict "
                "where no option class holds them, as in plain CE; features on very different "
                "scales; a risk or distance_multiplier too small?)",
                sum(self._recent_asks),
                len(self._recent_asks),
                len(self.records_),
            )

    def executed(self, action: Hashable) -> None:
        """Tell the learner which action the robot took, to keep the trial's commitment."""
        self.episode_.executed(action)

    def counts(self) -> dict[str, Any]:
        """Counters of the steps so far: ``{"ce", "cd", "autonomous", "total"}``."""
        return {
            "ce": self.n_ce_,
            "cd": self.n_cd_,
            "autonomous": self.n_autonomous_,
            "total": self.n_ce_ + self.n_cd_,
        }
