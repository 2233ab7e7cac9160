"""What the page shows of a domain: the obstacle world it draws, or the frames a task renders.

A :class:`~choicelfd.web.TeachingConsole` runs the same turns on every task; its view says what
the page needs besides them. :class:`ObstacleView` gives the obstacle page the world in mm (the
post, the robot, its trajectory) and the policy map over it; :class:`FrameView` gives any other
task's page the environment's own frames (``render()``, as PNG) and a key per action. Neither
decides anything.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from choicelfd.envs import domain
from choicelfd.tasks.obstacle import true_state
from choicelfd.web._png import encode_png

if TYPE_CHECKING:
    import gymnasium as gym
    from numpy.typing import NDArray

    from choicelfd.learner import CBALearner
    from choicelfd.policy import ConfidencePolicy
    from choicelfd.tasks.base import Task
    from choicelfd.web.session import SessionStore


class TeachingConsole(Protocol):
    """What a view reads of its :class:`~choicelfd.web.console.TeachingConsole` (which imports
    this module)."""

    store: SessionStore

    @property
    def env(self) -> gym.Env: ...

    @property
    def trial(self) -> int | None: ...

    @property
    def observed(self) -> NDArray[np.float64]: ...

    @property
    def learner(self) -> CBALearner: ...

    def choice_names(self, actions: Any) -> list[str]: ...


__all__ = ["MAP_X", "MAP_Y", "FrameView", "ObstacleView", "action_keys", "view_for"]

#: mm, (first, last, step) of the policy map's rows: from beyond the post to behind the start.
MAP_X = (-400.0, 1800.0, 25.0)
#: mm, (first, last, step) of the policy map's columns: from the right (negative y) to the left.
MAP_Y = (-700.0, 700.0, 25.0)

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

#: Arrow keys for actions whose names say a direction (given only where one action matches).
_ARROWS = {
    "ArrowLeft": ("LEFT", "L", "LANE_LEFT", "TURN_LEFT"),
    "ArrowRight": ("RIGHT", "R", "LANE_RIGHT", "TURN_RIGHT"),
    "ArrowUp": ("FORWARD", "F", "UP", "FASTER"),
    "ArrowDown": ("DOWN", "BACKWARD", "SLOWER"),
}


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


class FrameView:
    """A task's page: the environment's frames and one button (and key) per action.

    The environment must be made with ``render_mode="rgb_array"``.
    """

    page = "task.html"
    #: Other names the teacher may give an action by: (upper case, the action's name).
    aliases: ClassVar[tuple[tuple[str, str], ...]] = ()

    def __init__(self, task: Task) -> None:
        self.task = task
        self.names = tuple(task.name_of(a) for a in task.actions)
        self.keys = action_keys(self.names)
        self._frame: tuple[int, bytes] | None = None
        self.frame_version = 0

    def check(self, env: gym.Env) -> None:
        """Refuse an environment that draws no frames."""
        mode = getattr(env, "render_mode", None)
        if mode != "rgb_array":
            raise ValueError(
                f"the console shows the environment's frames: task {self.task.name!r} must make "
                f"its environment with render_mode='rgb_array'; got render_mode={mode!r}"
            )

    def true_state(self, env: gym.Env) -> tuple[float, ...] | None:
        """Where the robot truly is, where the domain says (a task's features are all it has)."""
        return None

    def moved(self) -> None:
        """The environment changed (a reset, a step, a correction): its frame is another."""
        self.frame_version += 1

    def frame_png(self, console: TeachingConsole) -> bytes:
        """The environment's current frame (``env.render()``) as PNG bytes."""
        if self._frame is not None and self._frame[0] == self.frame_version:
            return self._frame[1]
        env = console.env
        if console.trial is None:  # gymnasium requires a reset before rendering
            env.reset(seed=console.store.seed)
        frame = env.render()
        if frame is None:
            raise RuntimeError(f"the {self.task.name} environment rendered no frame")
        png = encode_png(np.asarray(frame))
        self._frame = (self.frame_version, png)
        return png

    def head(self, console: TeachingConsole) -> dict[str, Any]:
        """The view's entries of the state, before the counts."""
        v = self.frame_version
        return {
            "domain": self.task.name,
            "description": self.task.description,
            "actions": [{"name": n, "keys": k} for n, k in zip(self.names, self.keys, strict=True)],
            "max_steps": self.task.max_steps,
            "frame": {"version": v, "url": f"/api/frame?v={v}"},
            "features": console.observed.tolist() if console.trial is not None else None,
        }

    def world(self, console: TeachingConsole) -> dict[str, Any]:
        """The view's entries of the state, after the policy."""
        return {}

    def policy_choices(
        self, console: TeachingConsole, policy: ConfidencePolicy | None
    ) -> dict[str, Any]:
        return {
            "choices": [] if policy is None else [console.choice_names(s) for s in policy.labels_]
        }

    def records_head(self, console: TeachingConsole) -> dict[str, Any]:
        return {"domain": console.store.domain, "actions": list(console.store.action_names)}


class ObstacleView(FrameView):
    """The obstacle page: the world in mm, the robot and its trajectory, the policy map."""

    page = "index.html"
    aliases = (("FORWARD", "F"), ("LEFT", "L"), ("RIGHT", "R"))

    def __init__(self, task: Task) -> None:
        super().__init__(task)
        self._map: tuple[tuple[int, bool], dict[str, Any]] | None = None

    def check(self, env: gym.Env) -> None:
        """The page draws the world itself: any render mode will do."""

    def true_state(self, env: gym.Env) -> tuple[float, ...] | None:
        return true_state(env)

    def head(self, console: TeachingConsole) -> dict[str, Any]:
        return {"domain": self.task.name, "actions": list(self.names), "world": _WORLD}

    def world(self, console: TeachingConsole) -> dict[str, Any]:
        if console.trial is None:
            return {"robot": None, "trajectory": []}
        base = console.env.unwrapped
        side = base.committed_side  # type: ignore[attr-defined]
        return {
            "robot": {
                "true": [float(v) for v in base.true_state],  # type: ignore[attr-defined]
                "observed": [float(v) for v in console.observed],
                "side": None if side is None else side.name,
            },
            "trajectory": base.trajectory.tolist(),  # type: ignore[attr-defined]
        }

    def policy_choices(
        self, console: TeachingConsole, policy: ConfidencePolicy | None
    ) -> dict[str, Any]:
        return {}

    def records_head(self, console: TeachingConsole) -> dict[str, Any]:
        return {}

    def policy_map(self, console: TeachingConsole) -> dict[str, Any]:
        """The policy over the map's grid: label of each cell, where it would ask, demonstrations.

        ``label`` and ``ask`` are flat, row-major lists over ``rows`` (x from ``MAP_X[0]``) by
        ``cols`` (y from ``MAP_Y[0]``); ``label`` indexes ``labels``.
        """
        key = (console.learner.n_demonstrations, console.store.options)
        if self._map is not None and self._map[0] == key:
            return self._map[1]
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
            "demonstrations": [d.to_json() for d in console.store.demonstrations()],
        }
        policy = console.learner.policy_
        if policy is not None:
            gx, gy = np.meshgrid(xs, ys, indexing="ij")
            res = policy.classify(np.column_stack([gx.ravel(), gy.ravel()]))
            out["labels"] = list(policy.label_names_)
            out["choices"] = [console.choice_names(s) for s in policy.labels_]
            out["label"] = res.label.astype(int).tolist()
            out["ask"] = (~res.autonomous).astype(int).tolist()
        self._map = (key, out)
        return out


def view_for(task: Task) -> FrameView:
    """The view of ``task``'s page: the obstacle world for the obstacle domain, else frames."""
    return (ObstacleView if task.name == "obstacle" else FrameView)(task)


def choice_names(task: Task, actions: Any) -> list[str]:
    """The names of ``actions``, in the task's order."""
    chosen: set[Hashable] = set(actions)
    return [task.name_of(a) for a in task.actions if a in chosen]
