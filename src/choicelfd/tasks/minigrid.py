"""Grid navigation on MiniGrid (Farama) as a :class:`~choicelfd.tasks.Task`.

Two layouts, both with the actions restricted to turn left, turn right and move forward:

- ``"wall"`` (default): a room with a wall block between the start row and the goal; from the
  middle of the start row the wall can be passed on the left or on the right at equal cost, the
  equivalent choice.
- ``"empty"``: MiniGrid's Empty room, a random start, the goal in the far corner: few real
  choices (the order of the moves towards the corner).

The teacher searches the whole grid (breadth-first, over position and heading) and picks
uniformly at random among *all* the optimal actions at the true state, ties included; the
oracle's valid actions are exactly that set. As every optimal action brings the goal one step
nearer, any mixture of them is optimal too, so no action binds the robot.

State features (raw, unscaled): ``[x, y, direction]``: the agent's column and row in the grid
(0 at the outer wall's top-left corner, ``y`` growing downwards) and its heading as MiniGrid's
integer (0 east, 1 south, 2 west, 3 north). Grid states repeat exactly across demonstrations,
so many training points coincide.

Needs the ``domains`` extra (``pip install 'choicelfd[domains]'``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Hashable
from enum import IntEnum
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from choicelfd._extras import require
from choicelfd.tasks.base import Task

__all__ = ["GridAction", "minigrid_task"]

#: Unit step of each MiniGrid heading (0 east, 1 south, 2 west, 3 north).
_DIR_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))


class GridAction(IntEnum):
    """The three MiniGrid actions a task uses (their values are MiniGrid's own)."""

    LEFT = 0
    RIGHT = 1
    FORWARD = 2


def _wall_env_class() -> type:
    """The class of the wall room (built on first use, so importing this module is cheap)."""
    require("minigrid", "the MiniGrid task")
    from minigrid.core.grid import Grid
    from minigrid.core.mission import MissionSpace
    from minigrid.core.world_object import Goal, Wall
    from minigrid.minigrid_env import MiniGridEnv

    class WallRoomEnv(MiniGridEnv):
        """A square room: start in the bottom row, goal top centre, a wall block between."""

        def __init__(self, size: int = 9, wall_width: int = 3, **kwargs: Any) -> None:
            self.wall_width = wall_width
            super().__init__(
                mission_space=MissionSpace(mission_func=lambda: "get to the green goal square"),
                grid_size=size,
                see_through_walls=True,
                **kwargs,
            )

        def _gen_grid(self, width: int, height: int) -> None:
            self.grid = Grid(width, height)
            self.grid.wall_rect(0, 0, width, height)
            mid = width // 2
            self.put_obj(Goal(), mid, 1)
            half = self.wall_width // 2
            for x in range(mid - half, mid + half + 1):
                self.grid.set(x, height // 2, Wall())
            self.agent_pos = (int(self._rand_int(1, width - 1)), height - 2)
            self.agent_dir = int(self._rand_int(0, 4))
            self.mission = "get to the green goal square"

    return WallRoomEnv


class _PositionObservation(gym.ObservationWrapper):
    """Observation ``[x, y, direction]`` and ``info["success"]`` (the goal reached)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        w, h = env.unwrapped.width, env.unwrapped.height  # type: ignore[attr-defined]
        self.observation_space = gym.spaces.Box(
            low=np.zeros(3), high=np.array([w - 1, h - 1, 3], dtype=np.float64), dtype=np.float64
        )

    def observation(self, observation: Any) -> NDArray[np.float64]:
        base = self.env.unwrapped
        x, y = base.agent_pos  # type: ignore[attr-defined]
        return np.array([x, y, base.agent_dir], dtype=np.float64)  # type: ignore[attr-defined]

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        info = dict(info)
        info["success"] = bool(terminated and float(reward) > 0)
        return obs, float(reward), terminated, truncated, info


def _passable(grid: Any, x: int, y: int) -> bool:
    cell = grid.get(x, y)
    return cell is None or (cell.can_overlap() and cell.type != "lava")


def _successor(grid: Any, x: int, y: int, d: int, a: int) -> tuple[int, int, int]:
    if a == GridAction.LEFT:
        return x, y, (d - 1) % 4
    if a == GridAction.RIGHT:
        return x, y, (d + 1) % 4
    nx, ny = x + _DIR_VEC[d][0], y + _DIR_VEC[d][1]
    return (nx, ny, d) if _passable(grid, nx, ny) else (x, y, d)


def cost_to_go(base: Any) -> dict[tuple[int, int, int], int]:
    """Fewest actions from every ``(x, y, direction)`` to the goal (breadth-first search)."""
    grid = base.grid
    states = [
        (x, y, d)
        for x in range(grid.width)
        for y in range(grid.height)
        for d in range(4)
        if _passable(grid, x, y)
    ]
    preds: dict[tuple[int, int, int], list[tuple[int, int, int]]] = {s: [] for s in states}
    goals = []
    for s in states:
        cell = grid.get(s[0], s[1])
        if cell is not None and cell.type == "goal":
            goals.append(s)
            continue
        for a in GridAction:
            t = _successor(grid, *s, int(a))
            if t != s:
                preds[t].append(s)
    cost = {g: 0 for g in goals}
    queue = deque(goals)
    while queue:
        t = queue.popleft()
        for s in preds[t]:
            if s not in cost:
                cost[s] = cost[t] + 1
                queue.append(s)
    return cost


class _Oracle:
    """The optimal actions at the env's true state (the cost table cached per layout)."""

    def __init__(self) -> None:
        self._key: Any = None
        self._cost: dict[tuple[int, int, int], int] = {}

    def optimal(self, env: gym.Env) -> frozenset[Hashable]:
        base = env.unwrapped
        grid = base.grid  # type: ignore[attr-defined]
        key = grid.encode().tobytes()
        if key != self._key:
            self._key, self._cost = key, cost_to_go(base)
        x, y = (int(v) for v in base.agent_pos)  # type: ignore[attr-defined]
        s = (x, y, int(base.agent_dir))  # type: ignore[attr-defined]
        here = self._cost.get(s)
        if here is None or here == 0:
            return frozenset(GridAction)
        best = frozenset(
            a for a in GridAction if self._cost.get(_successor(grid, *s, int(a))) == here - 1
        )
        return best


class GridTeacher:
    """Picks uniformly at random among all the optimal actions at ``env``'s true state."""

    def __init__(self, env: gym.Env, rng: np.random.Generator) -> None:
        self.env = env
        self.rng = rng
        self._oracle = _Oracle()

    def reset(self) -> None:
        """Nothing to forget between episodes."""

    def _best(self) -> list[GridAction]:
        return sorted(GridAction(int(a)) for a in self._oracle.optimal(self.env))  # type: ignore[call-overload]

    def demonstrate(self, state: Any) -> GridAction:
        """One of the optimal actions, uniformly at random."""
        best = self._best()
        return best[int(self.rng.integers(len(best)))]

    def correct(self, state: Any, action: Hashable) -> GridAction | None:
        """``None`` if ``action`` is optimal, else one of the optimal actions."""
        if action in self._oracle.optimal(self.env):
            return None
        return self.demonstrate(state)


def minigrid_task(
    layout: str = "wall",
    *,
    size: int | None = None,
    max_steps: int | None = None,
    render_mode: str | None = None,
) -> Task:
    """Grid navigation on MiniGrid with a breadth-first-search teacher (module docstring).

    Parameters
    ----------
    layout : {"wall", "empty"}, default "wall"
        The room with a wall block to pass on either side, or MiniGrid's Empty room with a
        random start.
    size : int, optional
        Grid side including the outer walls (default 9 for ``"wall"``, 6 for ``"empty"``);
        odd for ``"wall"`` so that both ways round are equally long.
    max_steps : int, optional
        Steps before an episode is cut off (default: three times the grid side).
    render_mode : str, optional
        Passed to MiniGrid (``"rgb_array"`` for frames).

    Returns
    -------
    Task
    """
    if layout not in ("wall", "empty"):
        raise ValueError(f"layout must be 'wall' or 'empty'; got {layout!r}")
    require("minigrid", "the MiniGrid task")
    side = (9 if layout == "wall" else 6) if size is None else size
    if isinstance(side, bool) or not isinstance(side, int) or side < 5:
        raise ValueError(f"size must be an int >= 5; got {size!r}")
    if layout == "wall" and side % 2 == 0:
        raise ValueError(f"size must be odd for the wall layout (a centred wall); got {side}")
    limit = 3 * side if max_steps is None else max_steps

    def make_env() -> gym.Env:
        if layout == "wall":
            base = _wall_env_class()(size=side, max_steps=limit, render_mode=render_mode)
        else:
            from minigrid.envs import EmptyEnv

            base = EmptyEnv(
                size=side, agent_start_pos=None, max_steps=limit, render_mode=render_mode
            )
        return _PositionObservation(base)

    oracle = _Oracle()

    def valid(env: gym.Env) -> frozenset[Hashable]:
        return oracle.optimal(env)

    def success(
        observation: Any, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
    ) -> bool:
        return bool(info.get("success"))

    return Task(
        name="minigrid" if layout == "wall" else "minigrid-empty",
        make_env=make_env,
        make_teacher=GridTeacher,
        valid_actions=valid,
        success=success,
        actions=tuple(GridAction),
        action_names=tuple(a.name for a in GridAction),
        binding_actions=frozenset(),
        max_steps=limit,
        description=(
            "MiniGrid room with a wall to pass on either side"
            if layout == "wall"
            else "MiniGrid Empty room, random start"
        ),
    )
