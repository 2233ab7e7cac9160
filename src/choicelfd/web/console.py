"""The teaching console's state: the robot in its world, a learner, a durable session, in turns.

:class:`TeachingConsole` is the single source of truth behind the web page. It holds an
:class:`~choicelfd.envs.ObstacleAvoidanceEnv`, a :class:`~choicelfd.CBALearner` and a
:class:`~choicelfd.web.session.SessionStore`, and advances one step per call, in the turns of
Confident Execution and Corrective Demonstration (paper, section IV, Fig. 2):

* :meth:`step`: the policy decides on what the robot sees. When it is confident it acts and the
  step is stored; otherwise the robot stops and asks (phase ``"asking"``).
* :meth:`demonstrate`: the teacher answers the open request. The demonstration is stored
  (committed to disk), the policy retrained, then the robot executes it.
* :meth:`correct`: the teacher overrules the robot's last autonomous step. The decision-time state
  with the correct action is stored and learned; the robot is put back where it decided and
  executes the correction instead (so a collision can be corrected too).

A message out of turn raises :class:`OutOfTurn`, bad input :class:`BadInput`; neither changes
anything. Every decision comes from the learner's policy; this module holds no algorithm.
It is independent of the web framework, so it can be driven and tested directly.
"""

from __future__ import annotations

import copy
import logging
import threading
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from choicelfd.commitment import Episode, NoReverse
from choicelfd.data.records import Source
from choicelfd.envs import MAX_EPISODE_STEPS, ObstacleAvoidanceEnv, domain
from choicelfd.envs.domain import Action
from choicelfd.learner import CBALearner
from choicelfd.policy import ConfidencePolicy, Decision
from choicelfd.web.session import SessionStore

__all__ = [
    "MAP_X",
    "MAP_Y",
    "BadInput",
    "ConsoleError",
    "OutOfTurn",
    "TeachingConsole",
    "make_policy",
]

logger = logging.getLogger(__name__)

#: mm, (first, last, step) of the policy map's rows: from beyond the post to behind the start.
MAP_X = (-400.0, 1800.0, 25.0)
#: mm, (first, last, step) of the policy map's columns: from the right (negative y) to the left.
MAP_Y = (-700.0, 700.0, 25.0)

_T = TypeVar("_T")

# What the page needs to draw the world, in mm (choicelfd.envs.domain).
_WORLD = {
    "view_x": [MAP_X[0], MAP_X[1]],
    "view_y": [MAP_Y[0], MAP_Y[1]],
    "post_radius": domain.POST_RADIUS,
    "robot_half_width": domain.ROBOT_HALF_WIDTH,
    "robot_half_depth": domain.ROBOT_HALF_DEPTH,
    "clearance": domain.CLEARANCE,
    "contact_x": domain.CONTACT_X,
    "safe_clearance": domain.SAFE_CLEARANCE,
    "step": domain.STEP,
}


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

    def to_json(self) -> dict[str, Any]:
        """The error as the body of an HTTP reply."""
        err: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.field is not None:
            err["field"] = self.field
        return {"error": err}


class BadInput(ConsoleError):
    """A malformed message or an invalid value (HTTP 400 or 422)."""

    status = 422


class OutOfTurn(ConsoleError):
    """A message that does not fit the current turn (HTTP 409)."""

    status = 409


def _act(value: Any) -> Action:
    return Action(value)


def make_policy(options: bool, seed: int) -> ConfidencePolicy:
    """The console's policy: the library defaults, commitment bound to the sidesteps.

    Only L and R bind a commitment inside an option class: committing to Forward in front of the
    post walks the robot into it (ALGORITHM.md, section 4).
    """
    policy = ConfidencePolicy(commitment=NoReverse(actions=(Action.L, Action.R)), random_state=seed)
    return policy if options else policy.set_params(options=None)


def parse_action(value: Any, field: str = "action") -> Action:
    """Read an action given as ``"F"``/``"L"``/``"R"`` (or their names, any case)."""
    names = {"F": Action.F, "L": Action.L, "R": Action.R}
    long_names = {"FORWARD": Action.F, "LEFT": Action.L, "RIGHT": Action.R}
    if isinstance(value, str):
        key = value.strip().upper()
        if key in names:
            return names[key]
        if key in long_names:
            return long_names[key]
    raise BadInput(
        "unknown_action",
        f"{field} must be one of 'F', 'L', 'R' (forward, left, right); got {value!r}",
        field,
    )


@dataclass(frozen=True)
class _Request:
    """The robot's open request for a demonstration."""

    id: str
    state: NDArray[np.float64]
    decision: Decision | None


@dataclass(frozen=True)
class _LastStep:
    """The last executed step, with what is needed to take it back for a correction.

    ``env_before`` is a copy of the environment before the step (``None`` when it could not be
    copied), ``before`` what else the console must restore (its own view of the observation).
    """

    id: int
    t: int
    action: Any
    source: str
    state: NDArray[np.float64]
    decision: Decision | None
    env_before: Any
    before: Any
    commitment: Hashable | None
    sources_before: tuple[str, ...]


class _Turns:
    """The turns of Confident Execution and Corrective Demonstration, shared by the consoles.

    A console sets ``store`` (a session store), ``_env`` and ``_lock``, calls
    :meth:`_start_turns`, and gives the hooks for what its domain does its own way: the
    learner's policy and actions, action names, the environment's reset, step and copy, and the
    page's domain-specific views.
    """

    store: Any
    _env: Any
    _lock: threading.RLock
    #: The trial outcomes counted in :meth:`state` (``"trials"``).
    _outcomes: tuple[str, ...] = ()

    def _start_turns(self) -> None:
        self._phase = "idle"
        self._trial: int | None = None
        self._t = 0
        self._outcome: str | None = None
        self._request: _Request | None = None
        self._last: _LastStep | None = None
        self._sources: list[str] = []
        n = self.store.interrupt_open_trials()
        if n:
            logger.info("marked %d trial(s) left running as interrupted", n)
        self._learner = self._build_learner(self.store.options)
        self._episode = Episode(self._learner.policy, np.random.default_rng(self.store.seed))

    # -- hooks -----------------------------------------------------------------------------------

    def _new_policy(self, options: bool) -> ConfidencePolicy:
        raise NotImplementedError

    def _learner_actions(self) -> list[Any]:
        raise NotImplementedError

    def _training_data(
        self,
    ) -> tuple[NDArray[np.float64], list[Any], list[int], list[Any | None]]:
        """The stored demonstrations: states, actions, trials, the actions corrections replaced."""
        raise NotImplementedError

    def _parse(self, value: Any) -> Any:
        """The action the teacher named (raise :class:`BadInput` if none)."""
        raise NotImplementedError

    def _name(self, action: Any) -> str:
        raise NotImplementedError

    def _stored(self, action: Any) -> Any:
        """An action as the session store takes it."""
        raise NotImplementedError

    def _choice_names(self, actions: Any) -> list[str]:
        raise NotImplementedError

    def _observed(self) -> NDArray[np.float64]:
        """The state the policy decides on now."""
        raise NotImplementedError

    def _start(self, seed: int) -> None:
        """Reset the environment for a new trial."""
        raise NotImplementedError

    def _end_running(self, outcome: str) -> None:
        """Store the running trial as ``outcome`` (``abandoned``, ``interrupted``), where it is."""
        raise NotImplementedError

    def _snapshot(self, undoable: bool = False) -> tuple[Any, Any, Hashable | None]:
        """``(env copy, console view, commitment)`` before a step (see :class:`_LastStep`)."""
        raise NotImplementedError

    def _restore(self, last: _LastStep) -> None:
        """Put the environment back as it was before ``last``."""
        raise NotImplementedError

    def _release(self, last: _LastStep) -> None:
        """Let go of ``last``'s copy of the environment."""

    def _execute(self, action: Any, source: str) -> None:
        raise NotImplementedError

    def _env_fields(self) -> dict[str, Any]:
        """The stored step's fields taken from the environment (e.g. the valid actions)."""
        raise NotImplementedError

    def _state_head(self) -> dict[str, Any]:
        """The domain's own entries of :meth:`state`, before the counts."""
        raise NotImplementedError

    def _state_world(self) -> dict[str, Any]:
        """The domain's own entries of :meth:`state`, after the policy."""
        return {}

    def _policy_choices(self, policy: ConfidencePolicy | None) -> dict[str, Any]:
        """The domain's own entries of :meth:`state`'s ``"policy"`` (``None`` before any data)."""
        return {}

    def _records_head(self) -> dict[str, Any]:
        return {}

    # -- the learner -----------------------------------------------------------------------------

    def _build_learner(self, options: bool) -> CBALearner:
        """A learner trained on every stored demonstration, in the order they were given."""
        learner = CBALearner(
            self._new_policy(options),
            actions=self._learner_actions(),
            random_state=self.store.seed,
        )
        X, y, trials, corrects = self._training_data()
        if y:
            # Each demonstration's trial and correction as it was given, so that the resumed
            # policy is the one the teacher left (the between-trial novelty radius, the option
            # classes' same-place and corrections tests read them).
            learner.add_demonstrations(X, y, trials, corrects=corrects)
            logger.info("resumed the policy from %d stored demonstrations", len(y))
        if self._trial is not None:
            # Rebuilt during a trial (options switched, a failed store): its next
            # demonstrations join the ones it has given so far, as on resuming from the file.
            learner.trial_ = self._trial
        return learner

    @property
    def learner(self) -> CBALearner:
        """The learner (its policy is the robot's)."""
        return self._learner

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
        self._start(seed)
        self._request = None
        if self._last is not None:
            self._release(self._last)
        self._last = None
        self._sources = []
        rng = np.random.default_rng(np.random.SeedSequence(self.store.seed, spawn_key=(n, 1)))
        self._episode = Episode(self._learner.policy, rng)
        self._phase = "ready"
        return self._state()

    def step(self) -> dict[str, Any]:
        """Advance one step: act when confident, otherwise stop and ask."""
        return self._locked(self._step)

    def _step(self) -> dict[str, Any]:
        self._require("step", ("ready",))
        state = self._observed().copy()
        decision = self._decide(state)
        if decision is None or not decision.autonomous:
            self._request = _Request(f"{self._trial}-{self._t}", state, decision)
            self._phase = "asking"
            return self._state()
        action = self._stored_action(decision.action)
        before = self._snapshot(undoable=True)
        step_id = self.store.add_step(
            **self._step_fields(state, decision),
            action=self._stored(action),
            source="autonomous",
        )
        self._remember(step_id, action, "autonomous", state, decision, before)
        self._execute(action, "autonomous")
        return self._state()

    def _stored_action(self, action: Any) -> Any:
        """The policy's action as the console executes it."""
        return action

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
        act = self._parse(action)
        req = self._request
        before = self._snapshot()
        version = self._learner.n_demonstrations

        def store_and_learn() -> int:
            with self.store.transaction():
                step_id = int(
                    self.store.add_step(
                        **self._step_fields(req.state, req.decision),
                        action=self._stored(act),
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

    def _correct(self, action: Any, step: Any) -> dict[str, Any]:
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
        act = self._parse(action)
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
                self.store.correct_step(last.id, self._stored(act))
                if reopen:
                    self.store.reopen_trial(trial)
                self._learner.demonstrate(last.state, act, Source.CD, corrects=last.action)

        self._durably(store_and_learn)
        logger.info(
            "CD correction %s -> %s at %s", self._name(last.action), self._name(act), last.state
        )
        # Put the robot back where it decided and execute the correction instead.
        self._restore(last)
        self._episode.commitment = last.commitment
        self._sources = list(last.sources_before)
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
        return {
            "trial": self._trial,
            "t": self._t,
            "state": state,
            **self._env_fields(),
            "policy_action": None if d is None else self._stored(d.action),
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
        before: tuple[Any, Any, Hashable | None],
    ) -> None:
        if self._last is not None:
            self._release(self._last)
        self._last = _LastStep(
            step_id, self._t, action, source, state, decision, *before, tuple(self._sources)
        )

    def _advance(self, action: Any, source: str) -> None:
        """The bookkeeping of an executed step."""
        self._episode.executed(action)
        self._sources.append(source)
        self._t += 1

    def _finish(self, outcome: str, *final: Any) -> None:
        """End the trial with ``outcome``; ``final`` is where it ended, as the store takes it."""
        assert self._trial is not None
        self._outcome, self._phase = outcome, "done"
        self.store.end_trial(self._trial, outcome, *final)

    # -- views -----------------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """Everything the page shows, as JSON-ready data."""
        return self._locked(self._state)

    def _state(self) -> dict[str, Any]:
        counts = self.store.counts()
        policy = self._learner.policy_
        req = self._request
        last = self._last
        steps = counts["steps"]
        out: dict[str, Any] = {
            "phase": self._phase,
            "session": str(self.store.path),
            **self._state_head(),
            "counts": {
                "ce": counts["ce"],
                "cd": counts["cd"],
                "autonomous": counts["autonomous"],
                "steps": steps,
                "demonstrations": counts["demonstrations"],
                "autonomy": counts["autonomous"] / steps if steps else 0.0,
            },
            "trial_counts": {s: self._sources.count(s) for s in ("ce", "cd", "autonomous")},
            "trials": {o: counts[o] for o in self._outcomes},
            "policy": {
                "demonstrations": self._learner.n_demonstrations,
                "labels": [] if policy is None else list(policy.label_names_),
                **self._policy_choices(policy),
                "option_classes": []
                if policy is None
                else [o.name for o in policy.option_classes_],
                "complete": False if policy is None else bool(policy.is_complete_),
            },
            **self._state_world(),
            "trail_sources": list(self._sources),
            "request": None,
            "last_step": None,
        }
        if req is not None:
            d = req.decision
            out["request"] = {
                "id": req.id,
                "state": req.state.tolist(),
                "reason": "no_data" if d is None else d.reason,
                "confidence": None if d is None else d.confidence,
                "threshold": None if d is None else d.threshold,
                "label": None if d is None else d.label,
                "guess": None if d is None else self._name(d.action),
            }
        if last is not None:
            d = last.decision
            out["last_step"] = {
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
                "choices": [] if d is None else self._choice_names(d.choices),
            }
        return out

    def close(self) -> None:
        """Stop: a trial still running is stored as ``interrupted`` (the store is the caller's).

        Called when the server shuts down (Ctrl-C or SIGTERM); a console that is killed
        (``kill -9``) leaves the trial running, and the next console marks it so on starting.
        """
        with self._lock:
            if self._trial is not None and self._outcome is None:
                self._end_running("interrupted")
                self._outcome, self._phase = "interrupted", "done"
            self._close_env()

    def _close_env(self) -> None:
        """Let go of the environment."""

    def records(self) -> dict[str, Any]:
        """What the session file holds: demonstrations, steps and trials."""
        with self._lock:
            return {
                "session": str(self.store.path),
                **self._records_head(),
                "counts": self.store.counts(),
                "demonstrations": [d.to_json() for d in self.store.demonstrations()],
                "steps": [s.to_json() for s in self.store.steps()],
                "trials": [
                    {"trial": t.trial, "seed": t.seed, "outcome": t.outcome}
                    for t in self.store.trials()
                ],
            }


class TeachingConsole(_Turns):
    """The robot, its learner and its session, advanced one turn at a time.

    Parameters
    ----------
    store : SessionStore
        The session. Its demonstrations are replayed into the learner, so the console resumes
        the policy the session had; trials left running by an earlier server are marked
        ``interrupted``.

    Notes
    -----
    All public methods are thread-safe (one lock); they return :meth:`state` after the change.
    """

    store: SessionStore
    _outcomes = ("passed", "collided", "truncated", "abandoned")

    def __init__(self, store: SessionStore) -> None:
        if not isinstance(store, SessionStore):
            raise TypeError(f"store must be a SessionStore; got {type(store).__name__}")
        self.store = store
        self._lock = threading.RLock()
        self._env = ObstacleAvoidanceEnv(**store.env_kwargs)
        self._obs = np.zeros(2)
        self._info: dict[str, Any] = {}
        self._map_cache: tuple[tuple[int, bool], dict[str, Any]] | None = None
        self._start_turns()

    # -- the domain ------------------------------------------------------------------------------

    def _new_policy(self, options: bool) -> ConfidencePolicy:
        return make_policy(options, self.store.seed)

    def _learner_actions(self) -> list[Any]:
        return list(Action)

    def _training_data(
        self,
    ) -> tuple[NDArray[np.float64], list[Any], list[int], list[Any | None]]:
        X, y = self.store.training_data()
        trials, corrects = self.store.training_context()
        return X, list(y), trials, list(corrects)

    def _parse(self, value: Any) -> Action:
        return parse_action(value)

    def _name(self, action: Any) -> str:
        return _act(action).name

    def _stored(self, action: Any) -> Action:
        return _act(action)

    _stored_action = _stored

    def _choice_names(self, actions: Any) -> list[str]:
        return sorted(_act(a).name for a in actions)

    def _observed(self) -> NDArray[np.float64]:
        return self._obs

    def _start(self, seed: int) -> None:
        obs, info = self._env.reset(seed=seed)
        self._obs, self._info = np.asarray(obs, dtype=np.float64), info

    def _end_running(self, outcome: str) -> None:
        assert self._trial is not None
        self.store.end_trial(self._trial, outcome, self._obs, self._info.get("true_state"))

    def _snapshot(self, undoable: bool = False) -> tuple[Any, Any, Hashable | None]:
        # The obstacle world is small: every step keeps its copy.
        return copy.deepcopy(self._env), (self._info, self._obs), self._episode.commitment

    def _restore(self, last: _LastStep) -> None:
        self._env = last.env_before
        self._info, self._obs = last.before

    def _env_fields(self) -> dict[str, Any]:
        return {
            "true_state": self._info["true_state"],
            "valid_actions": self._info["valid_actions"],
        }

    def _execute(self, action: Any, source: str) -> None:
        assert self._trial is not None
        obs, _, terminated, _, info = self._env.step(int(action))
        self._obs, self._info = np.asarray(obs, dtype=np.float64), info
        self._advance(action, source)
        if info["collided"]:
            self._finish("collided", self._obs, info["true_state"])
        elif terminated:
            self._finish("passed", self._obs, info["true_state"])
        elif self._t >= MAX_EPISODE_STEPS:
            self._finish("truncated", self._obs, info["true_state"])

    # -- views -----------------------------------------------------------------------------------

    def _state_head(self) -> dict[str, Any]:
        return {
            "actions": [a.name for a in Action],
            "world": _WORLD,
            "options": self.store.options,
            "trial": self._trial,
            "t": self._t,
            "outcome": self._outcome,
        }

    def _state_world(self) -> dict[str, Any]:
        if self._trial is None:
            return {"robot": None, "trajectory": []}
        side = self._info.get("committed_side")
        return {
            "robot": {
                "true": [float(v) for v in self._info["true_state"]],
                "observed": [float(v) for v in self._obs],
                "side": None if side is None else side.name,
            },
            "trajectory": self._env.trajectory.tolist(),
        }

    def policy_map(self) -> dict[str, Any]:
        """The policy over the map's grid: label of each cell, where it would ask, demonstrations.

        ``label`` and ``ask`` are flat, row-major lists over ``rows`` (x from ``MAP_X[0]``) by
        ``cols`` (y from ``MAP_Y[0]``); ``label`` indexes ``labels``.
        """
        return self._locked(self._policy_map)

    def _policy_map(self) -> dict[str, Any]:
        key = (self._learner.n_demonstrations, self.store.options)
        if self._map_cache is not None and self._map_cache[0] == key:
            return self._map_cache[1]
        xs = np.arange(MAP_X[0], MAP_X[1] + MAP_X[2] / 2, MAP_X[2])
        ys = np.arange(MAP_Y[0], MAP_Y[1] + MAP_Y[2] / 2, MAP_Y[2])
        out: dict[str, Any] = {
            "x": list(MAP_X),
            "y": list(MAP_Y),
            "rows": int(xs.size),
            "cols": int(ys.size),
            "version": key[0],
            "options": key[1],
            "labels": [],
            "choices": [],
            "label": [],
            "ask": [],
            "demonstrations": [d.to_json() for d in self.store.demonstrations()],
        }
        policy = self._learner.policy_
        if policy is not None:
            gx, gy = np.meshgrid(xs, ys, indexing="ij")
            res = policy.classify(np.column_stack([gx.ravel(), gy.ravel()]))
            out["labels"] = list(policy.label_names_)
            out["choices"] = [sorted(_act(a).name for a in s) for s in policy.labels_]
            out["label"] = res.label.astype(int).tolist()
            out["ask"] = (~res.autonomous).astype(int).tolist()
        self._map_cache = (key, out)
        return out
