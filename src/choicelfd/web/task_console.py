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
from collections.abc import Hashable, Sequence
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks.base import Task
from choicelfd.web._png import encode_png
from choicelfd.web.console import BadInput, TeachingConsole, _LastStep, _Turns
from choicelfd.web.session import SessionError, SessionStore
from choicelfd.web.task_session import TaskSessionStore, resolve_domain

__all__ = [
    "DOMAINS",
    "TaskConsole",
    "action_keys",
    "console_for",
    "console_task",
    "make_task_policy",
    "open_console",
    "open_store",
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
    so a missing extra leaves no file behind. Close the console (it closes its environment, and
    stores a trial left running as interrupted), then its ``store``.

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
    store, chosen = open_store(session, domain=domain, task=task, seed=seed)
    try:
        return console_for(store, chosen)
    except BaseException:
        store.close()
        raise


def open_store(
    session: str | os.PathLike[str],
    *,
    domain: str | None = None,
    task: Task | None = None,
    seed: int | None = None,
) -> tuple[SessionStore | TaskSessionStore, Task | None]:
    """The first half of :func:`open_console`: the session file opened, and its task.

    The task is ``None`` for the obstacle domain. Everything that can refuse a session is
    checked here; :func:`console_for` then builds the console (its environment, its learner).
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
        return SessionStore(session, seed=seed), None
    if task is None and chosen not in DOMAINS:
        raise SessionError(
            f"session file {session} was taught on the task {chosen!r}, which choicelfd teach "
            "does not know; serve it from Python with that task: "
            "choicelfd.web.app.serve(path, task=task)"
        )
    if task is None:
        task = console_task(chosen)
    names = [task.name_of(a) for a in task.actions]
    return TaskSessionStore(session, domain=chosen, actions=names, seed=seed), task


def console_for(
    store: SessionStore | TaskSessionStore, task: Task | None
) -> TeachingConsole | TaskConsole:
    """The console over an open session ``store`` (see :func:`open_store`)."""
    if task is None:
        assert isinstance(store, SessionStore)
        return TeachingConsole(store)
    assert isinstance(store, TaskSessionStore)
    return TaskConsole(store, task)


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


class TaskConsole(_Turns):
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

    store: TaskSessionStore
    _outcomes = ("succeeded", "failed", "truncated", "abandoned")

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
        self._state_vec = np.zeros(0)
        self._frame_version = 0
        self._frame: tuple[int, bytes] | None = None
        self._start_turns()

    # -- the domain ------------------------------------------------------------------------------

    def _new_policy(self, options: bool) -> ConfidencePolicy:
        return make_task_policy(self.task, options, self.store.seed)

    def _learner_actions(self) -> list[Any]:
        return list(self.task.actions)

    def _training_data(
        self,
    ) -> tuple[NDArray[np.float64], list[Any], list[int], list[Any | None]]:
        X, names = self.store.training_data()
        trials, corrects = self.store.training_context()
        replaced = [None if c is None else self._action_of[c] for c in corrects]
        return X, [self._action_of[n] for n in names], trials, replaced

    @property
    def env(self) -> gym.Env:
        """The environment the robot is in (replaced by a copy when a step is corrected)."""
        return self._env

    def parse_action(self, value: Any, field: str = "action") -> Hashable:
        """The task's action named ``value`` (any case)."""
        if isinstance(value, str) and value.strip().upper() in self._upper:
            return self._action_of[self._upper[value.strip().upper()]]
        raise BadInput(
            "unknown_action",
            f"{field} must be one of {', '.join(repr(n) for n in self._names)}; got {value!r}",
            field,
        )

    def _parse(self, value: Any) -> Hashable:
        return self.parse_action(value)

    def _stored(self, action: Any) -> str:
        return self._name(action)

    def _observed(self) -> NDArray[np.float64]:
        return self._state_vec

    def _start(self, seed: int) -> None:
        obs, _ = self._env.reset(seed=seed)
        self._state_vec = self._features(obs)
        self._frame_version += 1

    def _end_running(self, outcome: str) -> None:
        assert self._trial is not None
        self.store.end_trial(self._trial, outcome, self._state_vec)

    def _restore(self, last: _LastStep) -> None:
        self._env.close()
        self._env = last.env_before
        self._state_vec = last.before

    def _release(self, last: _LastStep) -> None:
        if last.env_before is not None:
            last.env_before.close()

    def _close_env(self) -> None:
        self._env.close()

    # -- helpers ---------------------------------------------------------------------------------

    def _name(self, action: Hashable) -> str:
        return self.task.name_of(action)

    def _features(self, obs: Any) -> NDArray[np.float64]:
        return np.asarray(self.task.features(obs), dtype=np.float64).reshape(-1)

    def _env_fields(self) -> dict[str, Any]:
        valid = self.task.valid(self._env)
        return {"valid_actions": None if valid is None else [self._name(a) for a in valid]}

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

    def _execute(self, action: Hashable, source: str) -> None:
        obs, _, terminated, truncated, info = self._env.step(self.task.to_env(action))
        self._state_vec = self._features(obs)
        self._advance(action, source)
        self._frame_version += 1
        if not (terminated or truncated or self._t >= self.task.max_steps):
            return
        if self.task.success(info, bool(terminated), bool(truncated)):
            self._finish("succeeded", self._state_vec)
        elif terminated:
            self._finish("failed", self._state_vec)
        else:
            self._finish("truncated", self._state_vec)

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

    def _choice_names(self, actions: Any) -> list[str]:
        chosen = set(actions)
        return [self._name(a) for a in self.task.actions if a in chosen]

    def _state_head(self) -> dict[str, Any]:
        return {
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
        }

    def _policy_choices(self, policy: ConfidencePolicy | None) -> dict[str, Any]:
        return {
            "choices": [] if policy is None else [self._choice_names(s) for s in policy.labels_]
        }

    def _records_head(self) -> dict[str, Any]:
        return {"domain": self.store.domain, "actions": list(self.store.action_names)}
