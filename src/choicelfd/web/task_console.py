"""The teaching console for any task: the env's own frames, one control per action.

:class:`TaskConsole` does for a :class:`~choicelfd.tasks.Task` (highway driving, MiniGrid, or a
task of your own) what :class:`~choicelfd.web.TeachingConsole` does for the obstacle domain: it
holds the task's environment, a :class:`~choicelfd.CBALearner` and a
:class:`~choicelfd.web.task_session.TaskSessionStore`, and advances one turn per call in
Confident Execution and Corrective Demonstration:

* :meth:`step`: the policy decides on the task's features of the observation; confident, it
  acts (the step is stored), otherwise the robot stops and asks (phase ``"asking"``);
* :meth:`demonstrate`: the teacher's answer is stored (committed to disk), the policy retrained,
  and the action executed;
* :meth:`correct`: the teacher overrules the last autonomous step; the correction is stored and
  learned, the environment put back as it was when the robot decided (a copy taken before the
  step), and the correction executed instead.

Option classes and commitment are the task's: the policy is the library's
:class:`~choicelfd.ConfidencePolicy` with :meth:`Task.with_commitment
<choicelfd.tasks.Task.with_commitment>` (its binding actions, none for MiniGrid). The page shows
:meth:`frame_png`, the environment's ``render()`` (it must be made with
``render_mode="rgb_array"``), and a button per action, named by the task's action names.
The oracle (``task.valid``) is read only to store each step's valid actions for later
evaluation; no decision uses it.
"""

from __future__ import annotations

import copy
import logging
import os
import threading
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from choicelfd.commitment import Episode
from choicelfd.data.records import Source
from choicelfd.learner import CBALearner
from choicelfd.policy import ConfidencePolicy, Decision
from choicelfd.tasks.base import Task
from choicelfd.web._png import encode_png
from choicelfd.web.console import BadInput, OutOfTurn, TeachingConsole
from choicelfd.web.session import SessionError, SessionStore
from choicelfd.web.task_session import TaskSessionStore, resolve_domain

__all__ = [
    "DOMAINS",
    "TaskConsole",
    "action_keys",
    "console_task",
    "make_task_policy",
    "open_console",
]

logger = logging.getLogger(__name__)

#: The domains ``choicelfd teach --domain`` knows (``obstacle`` is the paper's own console).
DOMAINS = ("obstacle", "highway", "minigrid", "minigrid-empty")

_T = TypeVar("_T")

#: Arrow keys for actions whose names say a direction (given only where one action matches).
_ARROWS = {
    "ArrowLeft": ("LEFT", "L", "LANE_LEFT", "TURN_LEFT"),
    "ArrowRight": ("RIGHT", "R", "LANE_RIGHT", "TURN_RIGHT"),
    "ArrowUp": ("FORWARD", "F", "UP", "FASTER"),
    "ArrowDown": ("DOWN", "BACKWARD", "SLOWER"),
}


def console_task(domain: str) -> Task:
    """The task of ``domain`` (one of :data:`DOMAINS` but ``obstacle``), rendering frames.

    Raises
    ------
    ValueError
        For an unknown domain.
    choicelfd._extras.MissingExtraError
        When the domain's simulator is not installed (the ``domains`` extra).
    """
    if domain not in DOMAINS or domain == "obstacle":
        raise ValueError(
            f"unknown domain {domain!r}; expected one of {', '.join(repr(d) for d in DOMAINS)}"
        )
    from choicelfd.experiments.domains import domain_task

    return domain_task(domain, render_mode="rgb_array")


def open_console(
    session: str | os.PathLike[str],
    *,
    domain: str | None = None,
    task: Task | None = None,
    seed: int | None = None,
) -> TeachingConsole | TaskConsole:
    """The console of a session file: resumed in its own domain, or created for ``domain``.

    A new session is the obstacle domain's (:class:`~choicelfd.web.TeachingConsole`, session
    format version 1) unless ``domain`` names another of :data:`DOMAINS`, or ``task`` is a
    :class:`~choicelfd.tasks.Task` of your own (a :class:`TaskConsole`, format version 2; the
    session's domain is ``task.name``). The domain's task is built before the file is created,
    so a missing extra leaves no file behind. Close the console's ``store`` when done (and a
    :class:`TaskConsole` itself, which closes its environment).

    Raises
    ------
    SessionError
        If the file holds a session of another domain, or of a task the command line does not
        know, or cannot be used (see :class:`~choicelfd.web.session.SessionStore`).
    ValueError
        For an unknown ``domain``.
    choicelfd._extras.MissingExtraError
        When the domain's simulator is not installed.
    """
    if task is not None:
        if not isinstance(task, Task):
            raise TypeError(f"task must be a choicelfd.tasks.Task; got {type(task).__name__}")
        if task.name == "obstacle":
            raise ValueError(
                "the obstacle domain has its own console: pass domain='obstacle', not a task"
            )
        if domain is not None and domain != task.name:
            raise ValueError(f"domain {domain!r} is not the task's name {task.name!r}")
        domain = task.name
    elif domain is not None and domain not in DOMAINS:
        raise ValueError(
            f"unknown domain {domain!r}; expected one of {', '.join(repr(d) for d in DOMAINS)}"
        )
    chosen = resolve_domain(session, domain)
    if chosen == "obstacle":
        store = SessionStore(session, seed=seed)
        try:
            return TeachingConsole(store)
        except BaseException:
            store.close()
            raise
    if task is None and chosen not in DOMAINS:
        raise SessionError(
            f"session file {session} was taught on the task {chosen!r}, which choicelfd teach "
            "does not know; serve it from Python with that task: "
            "choicelfd.web.app.serve(path, task=task)"
        )
    if task is None:
        task = console_task(chosen)
    task_store = TaskSessionStore(
        session, domain=chosen, actions=[task.name_of(a) for a in task.actions], seed=seed
    )
    try:
        return TaskConsole(task_store, task)
    except BaseException:
        task_store.close()
        raise


def make_task_policy(task: Task, options: bool, seed: int) -> ConfidencePolicy:
    """The console's policy for ``task``: the library defaults, the task's commitment."""
    policy = task.with_commitment(ConfidencePolicy(random_state=seed))
    return policy if options else policy.set_params(options=None)


def action_keys(names: Sequence[str]) -> list[list[str]]:
    """The keyboard keys of each action: an arrow where its name says one, then its digit.

    Action ``i`` gets the digit ``i + 1`` (the first nine); an arrow key goes to the one action
    whose name matches it (``LEFT`` and ``LANE_LEFT`` take the left arrow), if exactly one does.
    """
    keys: list[list[str]] = [[] for _ in names]
    upper = [n.upper() for n in names]
    for arrow, words in _ARROWS.items():
        hits = [i for i, n in enumerate(upper) if n in words]
        if len(hits) == 1:
            keys[hits[0]].append(arrow)
    for i in range(min(len(names), 9)):
        keys[i].append(str(i + 1))
    return keys


@dataclass(frozen=True)
class _Request:
    """The robot's open request for a demonstration."""

    id: str
    state: NDArray[np.float64]
    decision: Decision | None


@dataclass(frozen=True)
class _LastStep:
    """The last executed step, with the environment as it was before it (for a correction)."""

    id: int
    t: int
    action: Hashable
    source: str
    state: NDArray[np.float64]
    decision: Decision | None
    env_before: gym.Env | None
    state_before: NDArray[np.float64]
    commitment: Hashable | None
    sources_before: tuple[str, ...]


class TaskConsole:
    """A task's environment, its learner and its session, advanced one turn at a time.

    Parameters
    ----------
    store : TaskSessionStore
        The session; its demonstrations are replayed into the learner (the console resumes
        the session's policy), and trials left running are marked ``interrupted``.
    task : Task
        The task; ``task.make_env()`` must give an environment made with
        ``render_mode="rgb_array"``, and its action names must be the session's.

    Notes
    -----
    All public methods are thread-safe (one lock); the turns return :meth:`state` after the
    change. Errors are :class:`~choicelfd.web.BadInput` and :class:`~choicelfd.web.OutOfTurn`,
    as in the obstacle console, and change nothing.
    """

    def __init__(self, store: TaskSessionStore, task: Task) -> None:
        if not isinstance(store, TaskSessionStore):
            raise TypeError(f"store must be a TaskSessionStore; got {type(store).__name__}")
        if not isinstance(task, Task):
            raise TypeError(f"task must be a choicelfd.tasks.Task; got {type(task).__name__}")
        self.store = store
        self.task = task
        self._names = tuple(task.name_of(a) for a in task.actions)
        if store.action_names != self._names:
            raise ValueError(
                f"session {store.path} has the actions {list(store.action_names)}, task "
                f"{task.name!r} has {list(self._names)}"
            )
        self._action_of = dict(zip(self._names, task.actions, strict=True))
        self._upper = {n.upper(): n for n in self._names}
        self._keys = action_keys(self._names)
        self._lock = threading.RLock()
        self._env = task.make_env()
        mode = getattr(self._env, "render_mode", None)
        if mode != "rgb_array":
            self._env.close()
            raise ValueError(
                f"the console shows the environment's frames: task {task.name!r} must make its "
                f"environment with render_mode='rgb_array'; got render_mode={mode!r}"
            )
        self._phase = "idle"
        self._trial: int | None = None
        self._t = 0
        self._state_vec = np.zeros(0)
        self._outcome: str | None = None
        self._request: _Request | None = None
        self._last: _LastStep | None = None
        self._sources: list[str] = []
        self._frame_version = 0
        self._frame: tuple[int, bytes] | None = None
        n = store.interrupt_open_trials()
        if n:
            logger.info("marked %d trial(s) left running as interrupted", n)
        self._learner = self._build_learner(store.options)
        self._episode = Episode(self._learner.policy, np.random.default_rng(store.seed))

    # -- the learner -----------------------------------------------------------------------------

    def _build_learner(self, options: bool) -> CBALearner:
        """A learner trained on every stored demonstration, in the order they were given."""
        learner = CBALearner(
            make_task_policy(self.task, options, self.store.seed),
            actions=self.task.actions,
            random_state=self.store.seed,
        )
        X, names = self.store.training_data()
        if names:
            learner.add_demonstrations(X, [self._action_of[n] for n in names])
            logger.info("resumed the policy from %d stored demonstrations", len(names))
        return learner

    @property
    def learner(self) -> CBALearner:
        """The learner (its policy is the robot's)."""
        return self._learner

    @property
    def env(self) -> gym.Env:
        """The environment the robot is in (replaced by a copy when a step is corrected)."""
        return self._env

    def _decide(self, state: NDArray[np.float64]) -> Decision | None:
        policy = self._learner.policy_
        if policy is None:
            return None
        self._episode.policy = policy
        return self._episode.decide(state)

    def parse_action(self, value: Any, field: str = "action") -> Hashable:
        """The task's action named ``value`` (any case)."""
        if isinstance(value, str) and value.strip().upper() in self._upper:
            return self._action_of[self._upper[value.strip().upper()]]
        raise BadInput(
            "unknown_action",
            f"{field} must be one of {', '.join(repr(n) for n in self._names)}; got {value!r}",
            field,
        )

    # -- turns -----------------------------------------------------------------------------------

    def _locked(self, fn: Callable[[], _T]) -> _T:
        with self._lock:
            return fn()

    def reset(self) -> dict[str, Any]:
        """Start a new trial (an unfinished one is stored as ``abandoned``)."""
        return self._locked(self._reset)

    def _reset(self) -> dict[str, Any]:
        if self._trial is not None and self._outcome is None:
            self.store.end_trial(self._trial, "abandoned", self._state_vec)
        n = self.store.next_trial()
        seed = int(np.random.SeedSequence(self.store.seed, spawn_key=(n,)).generate_state(1)[0])
        trial = self.store.begin_trial(seed)
        obs, _ = self._env.reset(seed=seed)
        self._trial, self._t, self._outcome = trial, 0, None
        self._state_vec = self._features(obs)
        self._request = None
        if self._last is not None and self._last.env_before is not None:
            self._last.env_before.close()
        self._last = None
        self._sources = []
        rng = np.random.default_rng(np.random.SeedSequence(self.store.seed, spawn_key=(n, 1)))
        self._episode = Episode(self._learner.policy, rng)
        self._phase = "ready"
        self._frame_version += 1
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
            **self._step_fields(state, decision), action=self._name(action), source="autonomous"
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

        def store_and_learn() -> int:
            with self.store.transaction():
                step_id = self.store.add_step(
                    **self._step_fields(req.state, req.decision),
                    action=self._name(act),
                    source="ce",
                )
                self._learner.demonstrate(req.state, act, Source.CE)
            return step_id

        step_id = self._durably(store_and_learn)
        logger.info("CE demonstration %s at %s", self._name(act), req.state)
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
                self._learner.demonstrate(last.state, act, Source.CD)

        self._durably(store_and_learn)
        logger.info("CD correction %s -> %s", self._name(last.action), self._name(act))
        # Put the environment back where the robot decided and execute the correction instead.
        self._env.close()
        self._env = last.env_before
        self._state_vec = last.state_before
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

    def close(self) -> None:
        """Close the environment (the store is the caller's)."""
        with self._lock:
            self._env.close()

    # -- helpers ---------------------------------------------------------------------------------

    def _name(self, action: Hashable) -> str:
        return self.task.name_of(action)

    def _features(self, obs: Any) -> NDArray[np.float64]:
        return np.asarray(self.task.features(obs), dtype=np.float64).reshape(-1)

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
        valid = self.task.valid(self._env)
        return {
            "trial": self._trial,
            "t": self._t,
            "state": state,
            "valid_actions": None if valid is None else [self._name(a) for a in valid],
            "policy_action": None if d is None else self._name(d.action),
            "confidence": 0.0 if d is None else d.confidence,
            "threshold": 0.0 if d is None else d.threshold,
            "label": "" if d is None else d.label,
            "reason": "no_data" if d is None else d.reason,
            "policy_version": self._learner.n_demonstrations,
        }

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

    def _remember(
        self,
        step_id: int,
        action: Hashable,
        source: str,
        state: NDArray[np.float64],
        decision: Decision | None,
        before: tuple[gym.Env | None, NDArray[np.float64], Hashable | None],
    ) -> None:
        if self._last is not None and self._last.env_before is not None:
            self._last.env_before.close()
        self._last = _LastStep(
            step_id, self._t, action, source, state, decision, *before, tuple(self._sources)
        )

    def _execute(self, action: Hashable, source: str) -> None:
        assert self._trial is not None
        obs, _, terminated, truncated, info = self._env.step(self.task.to_env(action))
        self._state_vec = self._features(obs)
        self._episode.executed(action)
        self._sources.append(source)
        self._t += 1
        self._frame_version += 1
        if not (terminated or truncated or self._t >= self.task.max_steps):
            return
        if self.task.success(info, bool(terminated), bool(truncated)):
            outcome = "succeeded"
        elif terminated:
            outcome = "failed"
        else:
            outcome = "truncated"
        self._outcome, self._phase = outcome, "done"
        self.store.end_trial(self._trial, outcome, self._state_vec)

    # -- views -----------------------------------------------------------------------------------

    def frame_png(self) -> bytes:
        """The environment's current frame (``env.render()``) as PNG bytes."""
        with self._lock:
            if self._frame is not None and self._frame[0] == self._frame_version:
                return self._frame[1]
            if self._trial is None:  # gymnasium requires a reset before rendering
                self._env.reset(seed=self.store.seed)
            frame = self._env.render()
            if frame is None:
                raise RuntimeError(f"the {self.task.name} environment rendered no frame")
            png = encode_png(np.asarray(frame))
            self._frame = (self._frame_version, png)
            return png

    def _names_of(self, actions: Any) -> list[str]:
        chosen = set(actions)
        return [self._name(a) for a in self.task.actions if a in chosen]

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
            "domain": self.task.name,
            "description": self.task.description,
            "actions": [
                {"name": n, "keys": k} for n, k in zip(self._names, self._keys, strict=True)
            ],
            "options": self.store.options,
            "trial": self._trial,
            "t": self._t,
            "max_steps": self.task.max_steps,
            "outcome": self._outcome,
            "frame": {"version": self._frame_version, "url": f"/api/frame?v={self._frame_version}"},
            "features": self._state_vec.tolist() if self._trial is not None else None,
            "counts": {
                "ce": counts["ce"],
                "cd": counts["cd"],
                "autonomous": counts["autonomous"],
                "steps": steps,
                "demonstrations": counts["demonstrations"],
                "autonomy": counts["autonomous"] / steps if steps else 0.0,
            },
            "trial_counts": {s: self._sources.count(s) for s in ("ce", "cd", "autonomous")},
            "trials": {o: counts[o] for o in ("succeeded", "failed", "truncated", "abandoned")},
            "policy": {
                "demonstrations": self._learner.n_demonstrations,
                "labels": [] if policy is None else list(policy.label_names_),
                "choices": [] if policy is None else [self._names_of(s) for s in policy.labels_],
                "option_classes": []
                if policy is None
                else [o.name for o in policy.option_classes_],
                "complete": False if policy is None else bool(policy.is_complete_),
            },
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
                "choices": [] if d is None else self._names_of(d.choices),
            }
        return out

    def records(self) -> dict[str, Any]:
        """What the session file holds: demonstrations, steps and trials."""
        with self._lock:
            return {
                "session": str(self.store.path),
                "domain": self.store.domain,
                "actions": list(self.store.action_names),
                "counts": self.store.counts(),
                "demonstrations": [d.to_json() for d in self.store.demonstrations()],
                "steps": [s.to_json() for s in self.store.steps()],
                "trials": [
                    {"trial": t.trial, "seed": t.seed, "outcome": t.outcome}
                    for t in self.store.trials()
                ],
            }
