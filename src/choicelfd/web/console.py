"""The teaching console's state: a task's robot in its world, a learner, a session, in turns.

:class:`TeachingConsole` is the single source of truth behind the web page, for every domain: the
obstacle domain, highway driving, MiniGrid, a :class:`~choicelfd.tasks.Task` of your own. It holds
the task's environment, a :class:`~choicelfd.CBALearner` and a
:class:`~choicelfd.web.session.SessionStore`, and advances one step per call, in the turns of
Confident Execution and Corrective Demonstration (paper, section IV, Fig. 2):

* :meth:`step`: the policy decides on the task's features of what the robot sees. When it is
  confident it acts and the step is stored; otherwise the robot stops and asks (phase
  ``"asking"``).
* :meth:`demonstrate`: the teacher answers the open request. The demonstration is stored
  (committed to disk), the policy retrained, then the robot executes it.
* :meth:`correct`: the teacher overrules the robot's last autonomous step. The decision-time state
  with the correct action is stored and learned; the environment is put back as it was when the
  robot decided (a copy taken before the step) and executes the correction instead (so a
  collision can be corrected too).

A message out of turn raises :class:`OutOfTurn`, bad input :class:`BadInput`; neither changes
anything. Every decision comes from the learner's policy; this module holds no algorithm. What the
page shows besides the turns (the obstacle world and its policy map, or a task's frames) is the
console's view (:mod:`choicelfd.web._views`). It is independent of the web framework, so it can
be driven and tested directly. The oracle (``task.valid``) is read only to store each step's
valid actions for later evaluation; no decision uses it.
"""

from __future__ import annotations

import copy
import logging
import threading
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from choicelfd.commitment import Episode
from choicelfd.data.library import TrialLibrary
from choicelfd.data.records import Source
from choicelfd.learner import CBALearner
from choicelfd.policy import Decision
from choicelfd.tasks.base import Task
from choicelfd.web._tasks import DOMAINS, domain_task, make_policy
from choicelfd.web._views import MAP_X, MAP_Y, FrameView, choice_names, view_for
from choicelfd.web.session import SessionStore

__all__ = ["MAP_X", "MAP_Y", "BadInput", "ConsoleError", "OutOfTurn", "TeachingConsole"]

logger = logging.getLogger(__name__)

_T = TypeVar("_T")


class ConsoleError(Exception):
    """A request the console refuses; nothing was changed.

    Attributes
    ----------
    status : int
        The HTTP status to answer with.
    code : str
        A short machine-readable name of the problem.
    field : str or None
        The field of the message that was wrong, if one was.
    """

    status = 400

    def __init__(
        self, code: str, message: str, field: str | None = None, *, status: int | None = None
    ) -> None:
        super().__init__(message)
        if status is not None:
            self.status = status
        self.code = code
        self.message = message
        self.field = field


class BadInput(ConsoleError):
    """A malformed message or an invalid value (HTTP 400 or 422)."""

    status = 422


class OutOfTurn(ConsoleError):
    """A message that does not fit the current turn (HTTP 409)."""

    status = 409


@dataclass(frozen=True)
class _Request:
    """The robot's open request for a demonstration."""

    id: str
    state: NDArray[np.float64]
    decision: Decision | None


@dataclass(frozen=True)
class _LastStep:
    """The last executed step, with what is needed to take it back for a correction.

    ``env_before`` is a copy of the environment before the step (``None`` when it was not, or
    could not be, copied), ``before`` the state the robot saw then.
    """

    id: int
    t: int
    action: Any
    source: str
    state: NDArray[np.float64]
    decision: Decision | None
    env_before: gym.Env | None
    before: NDArray[np.float64]
    commitment: Hashable | None
    sources_before: tuple[str, ...]


class TeachingConsole:
    """A task's environment, its learner and its session, advanced one turn at a time.

    Parameters
    ----------
    store : SessionStore
        The session. Its demonstrations are replayed into the learner, so the console resumes
        the policy the session had; trials left running by an earlier server are marked
        ``interrupted``.
    task : Task, optional
        The task taught; by default the session's domain's (:data:`~choicelfd.web._tasks.
        DOMAINS`). Its action names must be the session's. Outside the obstacle domain its
        environment must be made with ``render_mode="rgb_array"``: the page shows its frames.

    Notes
    -----
    All public methods are thread-safe (one lock); the turns return :meth:`state` after the
    change. Close the console (:meth:`close`), then its store.
    """

    def __init__(self, store: SessionStore, task: Task | None = None) -> None:
        if not isinstance(store, SessionStore):
            raise TypeError(f"store must be a SessionStore; got {type(store).__name__}")
        if task is None:
            if store.domain not in DOMAINS:
                raise ValueError(
                    f"session {store.path} was taught on the task {store.domain!r}: pass it"
                )
            task = domain_task(store.domain, store.env_kwargs)
        if not isinstance(task, Task):
            raise TypeError(f"task must be a choicelfd.tasks.Task; got {type(task).__name__}")
        store.bind(task)
        self.store = store
        self.task = task
        self.view: FrameView = view_for(task)
        names = self.view.names
        self._action_of = dict(zip(names, task.actions, strict=True))
        self._upper = {n.upper(): n for n in names}
        self._upper.update({k: v for k, v in self.view.aliases if v in names})
        self._lock = threading.RLock()
        self._env = task.make_env()
        try:
            self.view.check(self._env)
        except BaseException:
            self._env.close()
            raise
        self._state_vec = np.zeros(0)
        self._phase = "idle"
        self._trial: int | None = None
        self._t = 0
        self._outcome: str | None = None
        self._request: _Request | None = None
        self._last: _LastStep | None = None
        self._sources: list[str] = []
        self._rewards: list[float] = []  # this trial's, for the task's success rule
        n = store.interrupt_open_trials()
        if n:
            logger.info("marked %d trial(s) left running as interrupted", n)
        self._learner = self._build_learner(store.options)
        self._episode = Episode(self._learner.policy, np.random.default_rng(store.seed))

    # -- what it holds ---------------------------------------------------------------------------

    @property
    def learner(self) -> CBALearner:
        """The learner (its policy is the robot's)."""
        return self._learner

    @property
    def env(self) -> gym.Env:
        """The environment the robot is in (replaced by a copy when a step is corrected)."""
        return self._env

    @property
    def trial(self) -> int | None:
        """The running trial's number (``None`` before the first)."""
        return self._trial

    @property
    def observed(self) -> NDArray[np.float64]:
        """The state the policy decides on now (the task's features of the observation)."""
        return self._state_vec

    def choice_names(self, actions: Any) -> list[str]:
        """The names of ``actions``, in the task's order."""
        return choice_names(self.task, actions)

    def _name(self, action: Hashable) -> str:
        return self.task.name_of(action)

    # -- the learner -----------------------------------------------------------------------------

    def _build_learner(self, options: bool) -> CBALearner:
        """A learner trained on every stored demonstration, in the order they were given."""
        learner = CBALearner(
            make_policy(self.task, options, self.store.seed),
            actions=list(self.task.actions),
            random_state=self.store.seed,
        )
        X, y = self.store.training_data()
        if y:
            # Each demonstration's trial and correction as it was given, so that the resumed
            # policy is the one the teacher left (the between-trial novelty radius, the option
            # classes' same-place and corrections tests read them).
            trials, corrects = self.store.training_context()
            learner.add_demonstrations(X, y, trials, corrects=corrects)
            logger.info("resumed the policy from %d stored demonstrations", len(y))
        if self._trial is not None:
            # Rebuilt during a trial (options switched, a failed store): its next
            # demonstrations join the ones it has given so far, as on resuming from the file.
            learner.trial_ = self._trial
        return learner

    def _decide(self, state: NDArray[np.float64]) -> Decision | None:
        policy = self._learner.policy_
        if policy is None:
            return None
        self._episode.policy = policy
        return self._episode.decide(state)

    # -- turns -----------------------------------------------------------------------------------

    def _locked(self, fn: Callable[[], _T]) -> _T:
        with self._lock:
            return fn()

    def reset(self) -> dict[str, Any]:
        """Start a new trial (an unfinished one is stored as ``abandoned``)."""
        return self._locked(self._reset)

    def _reset(self) -> dict[str, Any]:
        if self._trial is not None and self._outcome is None:
            self._end_running("abandoned")
        n = self.store.next_trial()
        seed = int(np.random.SeedSequence(self.store.seed, spawn_key=(n,)).generate_state(1)[0])
        trial = self.store.begin_trial(seed)
        self._learner.reset()  # the demonstrations from here on are another trial's
        self._trial, self._t, self._outcome = trial, 0, None
        obs, _ = self._env.reset(seed=seed)
        self._state_vec = self._features(obs)
        self.view.moved()
        self._request = None
        if self._last is not None:
            self._release(self._last)
        self._last = None
        self._sources = []
        self._rewards = []
        rng = np.random.default_rng(np.random.SeedSequence(self.store.seed, spawn_key=(n, 1)))
        self._episode = Episode(self._learner.policy, rng)
        self._phase = "ready"
        return self._state()

    def step(self) -> dict[str, Any]:
        """Advance one step: act when confident, otherwise stop and ask."""
        return self._locked(self._step)

    def _step(self) -> dict[str, Any]:
        self._require("step", ("ready",))
        state = self._state_vec.copy()
        decision = self._decide(state)
        if decision is None or not decision.autonomous:
            self._request = _Request(f"{self._trial}-{self._t}", state, decision)
            self._phase = "asking"
            return self._state()
        action = decision.action
        before = self._snapshot(undoable=True)
        step_id = self.store.add_step(
            **self._step_fields(state, decision),
            action=self._name(action),
            source="autonomous",
        )
        self._remember(step_id, action, "autonomous", state, decision, before)
        self._execute(action, "autonomous")
        return self._state()

    def demonstrate(self, action: Any, request: Any) -> dict[str, Any]:
        """Answer the open request ``request`` with ``action`` (Confident Execution)."""
        return self._locked(lambda: self._demonstrate(action, request))

    def _demonstrate(self, action: Any, request: Any) -> dict[str, Any]:
        self._require("demonstrate", ("asking",))
        assert self._request is not None
        if request != self._request.id:
            raise OutOfTurn(
                "stale_request",
                f"request {request!r} is not the robot's open request {self._request.id!r}",
                "request",
            )
        act = self.parse_action(action)
        req = self._request
        before = self._snapshot()
        version = self._learner.n_demonstrations

        def store_and_learn() -> int:
            with self.store.transaction():
                step_id = int(
                    self.store.add_step(
                        **self._step_fields(req.state, req.decision),
                        action=self._name(act),
                        source="ce",
                    )
                )
                self._learner.demonstrate(req.state, act, Source.CE)
            return step_id

        step_id = self._durably(store_and_learn)
        logger.info("CE demonstration %s at %s (policy v%d)", self._name(act), req.state, version)
        self._request = None
        self._phase = "ready"
        self._remember(step_id, act, "ce", req.state, req.decision, before)
        self._execute(act, "ce")
        return self._state()

    def correct(self, action: Any, step: Any) -> dict[str, Any]:
        """Correct the last autonomous step ``step`` with ``action`` (Corrective Demonstration)."""
        return self._locked(lambda: self._correct(action, step))

    def _correctable(self, step: Any) -> _LastStep:
        """The last step, if ``step`` names it and it can be corrected; else raise."""
        if self._phase == "asking":
            assert self._request is not None
            raise OutOfTurn(
                "asking",
                f"the robot is asking for a demonstration (request {self._request.id!r}); answer "
                "it with POST /api/demonstrate instead of correcting",
            )
        self._require("correct", ("ready", "done"))
        last = self._last
        if last is None:
            raise OutOfTurn("nothing_to_correct", "no step of this trial can be corrected yet")
        if isinstance(step, bool) or not isinstance(step, int):
            raise BadInput("bad_step", f"step must be an integer step id; got {step!r}", "step")
        if step != last.id:
            raise OutOfTurn(
                "not_last_step",
                f"only the last step ({last.id}) can be corrected; got step {step}",
                "step",
            )
        if last.source != "autonomous":
            raise OutOfTurn(
                "not_autonomous",
                f"step {last.id} was a {last.source} step (the teacher's own action); only "
                "an autonomous step can be corrected",
                "step",
            )
        if last.env_before is None:
            raise OutOfTurn(
                "not_undoable",
                f"step {last.id} cannot be taken back: the environment could not be copied "
                "before it (see the server's log)",
                "step",
            )
        return last

    def _correct(self, action: Any, step: Any) -> dict[str, Any]:
        last = self._correctable(step)
        act = self.parse_action(action)
        if act == last.action:
            raise BadInput(
                "same_action",
                f"the robot already took {self._name(act)} at step {last.id}; a correction must "
                "be a different action",
                "action",
            )
        trial = self._trial
        assert trial is not None
        reopen = self._outcome is not None

        def store_and_learn() -> None:
            with self.store.transaction():
                self.store.correct_step(last.id, self._name(act))
                if reopen:
                    self.store.reopen_trial(trial)
                self._learner.demonstrate(last.state, act, Source.CD, corrects=last.action)

        self._durably(store_and_learn)
        logger.info(
            "CD correction %s -> %s at %s", self._name(last.action), self._name(act), last.state
        )
        # Put the robot back where it decided and execute the correction instead.
        self._env.close()
        assert last.env_before is not None
        self._env = last.env_before
        self._state_vec = last.before
        self._episode.commitment = last.commitment
        self._sources = list(last.sources_before)
        del self._rewards[last.t :]
        self._t, self._outcome, self._phase = last.t, None, "ready"
        self._last = None  # its copy of the environment is the live one now
        before = self._snapshot()
        self._remember(last.id, act, "cd", last.state, last.decision, before)
        self._execute(act, "cd")
        return self._state()

    def set_options(self, enabled: Any) -> dict[str, Any]:
        """Switch option classes on or off; the policy is refitted on the same demonstrations."""
        return self._locked(lambda: self._set_options(enabled))

    def _set_options(self, enabled: Any) -> dict[str, Any]:
        if not isinstance(enabled, bool):
            raise BadInput(
                "bad_enabled", f"enabled must be true or false; got {enabled!r}", "enabled"
            )
        if enabled != self.store.options:
            learner = self._build_learner(enabled)
            self.store.set_options(enabled)
            self._learner = learner
        return self._state()

    def close(self) -> None:
        """Stop: a trial still running is stored as ``interrupted``; the environment is closed.

        Called when the server shuts down (Ctrl-C or SIGTERM); a console that is killed
        (``kill -9``) leaves the trial running, and the next console marks it so on starting.
        The store is the caller's to close.
        """
        with self._lock:
            if self._trial is not None and self._outcome is None:
                self._end_running("interrupted")
                self._outcome, self._phase = "interrupted", "done"
            self._env.close()

    # -- the environment -------------------------------------------------------------------------

    def parse_action(self, value: Any, field: str = "action") -> Hashable:
        """The task's action named ``value`` (any case)."""
        if isinstance(value, str) and value.strip().upper() in self._upper:
            return self._action_of[self._upper[value.strip().upper()]]
        names = ", ".join(repr(n) for n in self.view.names)
        raise BadInput("unknown_action", f"{field} must be one of {names}; got {value!r}", field)

    def _features(self, obs: Any) -> NDArray[np.float64]:
        return np.asarray(self.task.features(obs), dtype=np.float64).reshape(-1)

    def _snapshot(
        self, undoable: bool = False
    ) -> tuple[gym.Env | None, NDArray[np.float64], Hashable | None]:
        """The state and the commitment before a step, and (``undoable``) a deep copy of the env.

        Only an autonomous step can be corrected, so only it pays for the copy.
        """
        env: gym.Env | None = None
        if undoable:
            try:
                env = copy.deepcopy(self._env)
            except Exception:  # an env that cannot be copied: its steps cannot be corrected
                logger.exception("cannot copy the environment; this step will not be correctable")
        return env, self._state_vec.copy(), self._episode.commitment

    def _release(self, last: _LastStep) -> None:
        if last.env_before is not None:
            last.env_before.close()

    def _execute(self, action: Hashable, source: str) -> None:
        obs, reward, terminated, truncated, info = self._env.step(self.task.to_env(action))
        self._rewards.append(float(reward))
        self._state_vec = self._features(obs)
        self._episode.executed(action)
        self._sources.append(source)
        self._t += 1
        self.view.moved()
        if not (terminated or truncated or self._t >= self.task.max_steps):
            return
        if self.task.succeeded(obs, self._rewards, terminated, truncated, info):
            self._finish("succeeded")
        elif terminated:
            self._finish("failed")
        else:
            self._finish("truncated")

    def _finish(self, outcome: str) -> None:
        assert self._trial is not None
        self._outcome, self._phase = outcome, "done"
        self._end_running(outcome)

    def _end_running(self, outcome: str) -> None:
        assert self._trial is not None
        true = self.view.true_state(self._env)
        self.store.end_trial(self._trial, outcome, self._state_vec, true)

    # -- helpers ---------------------------------------------------------------------------------

    def _durably(self, fn: Callable[[], _T]) -> _T:
        """Run a store-and-learn transaction; on failure rebuild the learner from the store."""
        try:
            return fn()
        except Exception:
            logger.exception("storing a demonstration failed; reloading the policy from the store")
            self._learner = self._build_learner(self.store.options)
            raise

    def _require(self, what: str, phases: tuple[str, ...]) -> None:
        if self._phase in phases:
            return
        hint = {
            "idle": "no trial is running; POST /api/reset to start one",
            "asking": "the robot is waiting for a demonstration; POST /api/demonstrate",
            "done": f"the trial is over ({self._outcome}); POST /api/reset for a new one",
            "ready": "the robot is not asking; POST /api/step to advance it",
        }[self._phase]
        raise OutOfTurn("out_of_turn", f"cannot {what} now: {hint}")

    def _step_fields(self, state: NDArray[np.float64], decision: Decision | None) -> dict[str, Any]:
        assert self._trial is not None
        d = decision
        valid, tolerated = self.task.valid(self._env), self.task.tolerated(self._env)
        return {
            "trial": self._trial,
            "t": self._t,
            "state": state,
            "true_state": self.view.true_state(self._env),
            "valid_actions": None if valid is None else [self._name(a) for a in valid],
            "tolerated_actions": None if tolerated is None else [self._name(a) for a in tolerated],
            "policy_action": None if d is None else self._name(d.action),
            "confidence": 0.0 if d is None else d.confidence,
            "threshold": 0.0 if d is None else d.threshold,
            "label": "" if d is None else d.label,
            "reason": "no_data" if d is None else d.reason,
            "policy_version": self._learner.n_demonstrations,
        }

    def _remember(
        self,
        step_id: int,
        action: Any,
        source: str,
        state: NDArray[np.float64],
        decision: Decision | None,
        before: tuple[gym.Env | None, NDArray[np.float64], Hashable | None],
    ) -> None:
        if self._last is not None:
            self._release(self._last)
        self._last = _LastStep(
            step_id, self._t, action, source, state, decision, *before, tuple(self._sources)
        )

    # -- views -----------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """Everything the page shows, as JSON-ready data."""
        return self._locked(self._state)

    def _state(self) -> dict[str, Any]:
        counts = self.store.counts()
        policy = self._learner.policy_
        steps = counts["steps"]
        return {
            "phase": self._phase,
            "session": str(self.store.path),
            **self.view.head(self),
            "options": self.store.options,
            "trial": self._trial,
            "t": self._t,
            "outcome": self._outcome,
            "counts": {
                **{k: counts[k] for k in ("ce", "cd", "autonomous", "steps", "demonstrations")},
                "autonomy": counts["autonomous"] / steps if steps else 0.0,
            },
            "trial_counts": {s: self._sources.count(s) for s in ("ce", "cd", "autonomous")},
            "trials": {o: counts[o] for o in ("succeeded", "failed", "truncated", "abandoned")},
            "policy": {
                "demonstrations": self._learner.n_demonstrations,
                "labels": [] if policy is None else list(policy.label_names_),
                **self.view.policy_choices(self, policy),
                "option_classes": []
                if policy is None
                else [o.name for o in policy.option_classes_],
                "complete": False if policy is None else bool(policy.is_complete_),
            },
            **self.view.world(self),
            "trail_sources": list(self._sources),
            "request": self._request_json(),
            "last_step": self._last_step_json(),
        }

    def _request_json(self) -> dict[str, Any] | None:
        req = self._request
        if req is None:
            return None
        d = req.decision
        return {
            "id": req.id,
            "state": req.state.tolist(),
            "reason": "no_data" if d is None else d.reason,
            "confidence": None if d is None else d.confidence,
            "threshold": None if d is None else d.threshold,
            "label": None if d is None else d.label,
            "guess": None if d is None else self._name(d.action),
        }

    def _last_step_json(self) -> dict[str, Any] | None:
        last = self._last
        if last is None:
            return None
        d = last.decision
        return {
            "id": last.id,
            "t": last.t,
            "action": self._name(last.action),
            "source": last.source,
            "correctable": last.source == "autonomous"
            and self._phase != "asking"
            and last.env_before is not None,
            "label": None if d is None else d.label,
            "confidence": None if d is None else d.confidence,
            "threshold": None if d is None else d.threshold,
            "choices": [] if d is None else self.choice_names(d.choices),
        }

    def records(self) -> dict[str, Any]:
        """What the session file holds: demonstrations, steps and trials."""
        with self._lock:
            return {
                "session": str(self.store.path),
                **self.view.records_head(self),
                "counts": self.store.counts(),
                "demonstrations": [d.to_json() for d in self.store.demonstrations()],
                "steps": [s.to_json() for s in self.store.steps()],
                "trials": [
                    {"trial": t.trial, "seed": t.seed, "outcome": t.outcome}
                    for t in self.store.trials()
                ],
            }

    def library(self) -> TrialLibrary:
        """The session's trials as a trial library (:meth:`SessionStore.to_library`)."""
        return self._locked(lambda: self.store.to_library(self.task))

    def policy_map(self) -> dict[str, Any]:
        """The policy over the obstacle world's grid (the obstacle domain's console only)."""
        policy_map = getattr(self.view, "policy_map", None)
        if policy_map is None:
            raise BadInput("no_map", f"the {self.task.name} console has no policy map", status=404)
        return self._locked(lambda: policy_map(self))

    def frame_png(self) -> bytes:
        """The environment's current frame (``env.render()``) as PNG bytes."""
        return self._locked(lambda: self.view.frame_png(self))
