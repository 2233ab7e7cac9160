"""The obstacle-avoidance domain of the paper (section III) as a Gymnasium environment."""

from __future__ import annotations

import itertools
import logging
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from choicelfd.envs.domain import (
    CLEARANCE,
    CONTACT_X,
    POST_RADIUS,
    ROBOT_HALF_DEPTH,
    ROBOT_HALF_WIDTH,
    START_X,
    START_Y,
    STEP,
    Action,
)
from choicelfd.envs.oracle import collides, valid_actions

__all__ = [
    "DEFAULT_ACTUATION_NOISE",
    "DEFAULT_SENSOR_NOISE",
    "OBSERVATION_BOUND",
    "SENSOR_NOISE_FLOOR",
    "ObstacleAvoidanceEnv",
]

logger = logging.getLogger(__name__)

#: Fraction of the distance to the post. Standard deviation of the vision estimate per unit of
#: distance: QRIO locates the post from its position and size in a low-resolution (CIF) head camera,
#: so the error grows with range; 3 % puts it at about 5 cm at the starting 1.5 m and under 2 cm
#: at half a metre, the order of a colour-blob estimate at that resolution.
DEFAULT_SENSOR_NOISE: float = 0.03

#: mm. Standard deviation of the vision estimate that remains at zero distance (pixel quantisation
#: and the robot's sway while walking).
SENSOR_NOISE_FLOOR: float = 10.0

#: Fraction of a step. Standard deviation of each step's displacement, along and across its
#: direction: a small humanoid's footfall varies by about a centimetre on a 10 cm step.
DEFAULT_ACTUATION_NOISE: float = 0.1

#: mm. Bound of the observation space in both coordinates; observations are clipped to it. Far
#: beyond anything reachable in the registered time limit (60 steps of at most about 1.5 x STEP).
OBSERVATION_BOUND: float = 10_000.0

_RENDER_SIZE = (360, 480)  # pixels, (height, width)
_VIEW_X = (-400.0, 1800.0)  # mm shown from top (beyond the post) to bottom (the start)
_POST_COLOUR = (200, 40, 40)
_ROBOT_COLOUR = (40, 90, 200)
_TRAIL_COLOUR = (120, 120, 120)
_BAND_COLOUR = (236, 236, 226)


class ObstacleAvoidanceEnv(gym.Env[NDArray[np.float32], np.int64]):
    """A small humanoid walks past a post, sidestepping it left or right.

    .. rubric:: Description

    The domain of Chernova & Veloso (IROS 2008), section III: a Sony QRIO humanoid is taught to
    navigate around a coloured post in its path. Each action moves the robot about 10 cm; the
    robot knows its position relative to the post only through a noisy vision estimate. When the
    robot is right in front of the post, left and right are equally good ways round it; once it has
    sidestepped one way it must keep to that side, so as not to oscillate.

    Coordinates are millimetres relative to the post, which stands at the origin: ``x`` is the
    distance still ahead of the post (it falls as the robot walks), ``y`` the lateral offset,
    positive to the left. The domain's constants live in :mod:`choicelfd.envs.domain`, each with its
    unit and physical reason: step 100 mm, post radius 50 mm, QRIO half-width 135 mm and half-depth
    95 mm, so contact when ``|x| < 145`` and ``|y| < 185``; a teacher passes at ``|y| >= 235``.

    .. rubric:: Action Space

    ``Discrete(3)``, named by :class:`~choicelfd.envs.Action`:

    ===  ======  =================
    Num  Action  Displacement (mm)
    ===  ======  =================
    0    F       ``x -= 100``
    1    L       ``y += 100``
    2    R       ``y -= 100``
    ===  ======  =================

    Each displacement gets Gaussian actuation noise, ``actuation_noise x 100`` mm standard
    deviation both along and across the step.

    .. rubric:: Observation Space

    ``Box(-10000, 10000, (2,), float32)``: the noisy estimate of ``(x, y)`` in mm. The noise is
    Gaussian, independent per coordinate, with standard deviation ``SENSOR_NOISE_FLOOR +
    sensor_noise x distance`` (10 mm + 3 % of the distance to the post by default).

    ``info`` holds what the robot cannot see: ``"true_state"`` (float64 ``(x, y)``),
    ``"valid_actions"`` (the oracle's ``frozenset`` of :class:`Action` at the true state and the
    committed side, :func:`~choicelfd.envs.valid_actions`), ``"committed_side"`` (``Action.L``,
    ``Action.R`` or ``None``), ``"passed"`` and ``"collided"``.

    .. rubric:: Rewards

    +1 on the step that passes the post, -1 on a collision, 0 otherwise. The task is binary
    (success without collision), so the return is the success indicator; the interactive learner
    does not use the reward at all.

    .. rubric:: Starting State

    ``x`` uniform in [1200, 1600] mm, ``y`` uniform in [-50, 50] mm (ALGORITHM.md section 7): the
    robot is put down "in front of" the post, 2-6 steps before the avoidance band.

    .. rubric:: Episode End

    Terminated when the robot is past the post (``x < -145`` mm, its whole body beyond the post's
    far edge) or collides (``|x| < 145`` and ``|y| < 185`` mm). Truncated by the registered time
    limit, 60 steps: three times a teacher's 17-22 steps, so a learner's detours fit, while an
    oscillating policy is stopped.

    .. rubric:: Arguments

    .. code-block:: python

        import gymnasium as gym
        import choicelfd.envs

        env = gym.make("choicelfd/ObstacleAvoidance-v0", sensor_noise=0.03, actuation_noise=0.1,
                       render_mode="rgb_array")

    * ``sensor_noise``: vision noise per unit of distance (default 0.03); 0 with a zero floor gives
      a noise-free observation (``sensor_noise_floor=0``).
    * ``sensor_noise_floor``: vision noise at zero distance, in mm (default 10).
    * ``actuation_noise``: step noise as a fraction of the step (default 0.1).
    * ``render_mode``: ``None`` or ``"rgb_array"`` (post, robot and trajectory, drawn with numpy).

    .. rubric:: Version History

    * v0: initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        sensor_noise: float = DEFAULT_SENSOR_NOISE,
        actuation_noise: float = DEFAULT_ACTUATION_NOISE,
        sensor_noise_floor: float = SENSOR_NOISE_FLOOR,
        render_mode: str | None = None,
    ) -> None:
        for name, value in (
            ("sensor_noise", sensor_noise),
            ("actuation_noise", actuation_noise),
            ("sensor_noise_floor", sensor_noise_floor),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.sensor_noise = float(sensor_noise)
        self.actuation_noise = float(actuation_noise)
        self.sensor_noise_floor = float(sensor_noise_floor)
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(len(Action))
        self.observation_space = spaces.Box(
            -OBSERVATION_BOUND, OBSERVATION_BOUND, shape=(2,), dtype=np.float32
        )
        self._true = np.zeros(2)
        self._trajectory: list[NDArray[np.float64]] = []
        self._actions: list[Action] = []
        self._side: Action | None = None
        self._done = False

    # -- what the teacher and the oracle may read -------------------------------------------------

    @property
    def true_state(self) -> NDArray[np.float64]:
        """The robot's true ``(x, y)`` in mm (a copy)."""
        return self._true.copy()

    @property
    def committed_side(self) -> Action | None:
        """The side of the first sidestep of this episode, ``None`` before any."""
        return self._side

    @property
    def trajectory(self) -> NDArray[np.float64]:
        """The true positions visited this episode, shape ``(n_steps + 1, 2)``."""
        return np.array(self._trajectory).reshape(-1, 2)

    def valid_actions(self) -> frozenset[Action]:
        """The oracle's valid actions at the current true state and committed side."""
        return valid_actions(self._true, self._side)

    # -- the Gymnasium API -------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start a trial at a random position in front of the post.

        ``options={"state": (x, y)}`` starts at the given true position instead.
        """
        super().reset(seed=seed)
        start = None if options is None else options.get("state")
        if start is None:
            self._true = np.array(
                [self.np_random.uniform(*START_X), self.np_random.uniform(*START_Y)]
            )
        else:
            arr = np.asarray(start, dtype=float)
            if arr.shape != (2,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"options['state'] must be a finite (x, y) in mm, got {start!r}")
            self._true = arr.copy()
        self._trajectory = [self._true.copy()]
        self._actions = []
        self._side = None
        self._done = False
        return self._observe(), self._info(passed=False, collided=False)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Move one step with noise; terminate on passing the post or on a collision."""
        if not _is_int(action) or not 0 <= int(action) < len(Action):
            raise ValueError(f"action must be an int in 0-2 (0=F, 1=L, 2=R), got {action!r}")
        if self._done:
            logger.warning("step() called after the episode ended; call reset() first")
        act = Action(int(action))
        noise = self.np_random.normal(0.0, self.actuation_noise * STEP, size=2)
        if act is Action.F:
            delta = np.array([-STEP, 0.0])
        else:
            delta = np.array([0.0, STEP if act is Action.L else -STEP])
        self._true = self._true + delta + noise
        self._trajectory.append(self._true.copy())
        self._actions.append(act)
        if self._side is None and act is not Action.F:
            self._side = act
        collided = collides(self._true)
        passed = not collided and self._true[0] < -CONTACT_X
        self._done = collided or passed
        reward = 1.0 if passed else (-1.0 if collided else 0.0)
        return self._observe(), reward, self._done, False, self._info(passed, collided)

    def render(self) -> NDArray[np.uint8] | None:
        """Return a top-down RGB image of the post, the robot and its trajectory."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return _draw(self.trajectory, self._true)

    # -- helpers -----------------------------------------------------------------------------------

    def _observe(self) -> NDArray[np.float32]:
        sd = self.sensor_noise_floor + self.sensor_noise * float(np.hypot(*self._true))
        obs = self._true + self.np_random.normal(0.0, sd, size=2) if sd > 0 else self._true
        return np.clip(obs, -OBSERVATION_BOUND, OBSERVATION_BOUND).astype(np.float32)

    def _info(self, passed: bool, collided: bool) -> dict[str, Any]:
        return {
            "true_state": self._true.copy(),
            "valid_actions": valid_actions(self._true, self._side),
            "committed_side": self._side,
            "passed": bool(passed),
            "collided": bool(collided),
        }


def _is_int(action: Any) -> bool:
    return isinstance(action, (int, np.integer)) and not isinstance(action, bool)


def _draw(trajectory: NDArray[np.float64], robot: NDArray[np.float64]) -> NDArray[np.uint8]:
    """Draw the scene with numpy: rows are x (the post near the top), columns y (left at left)."""
    h, w = _RENDER_SIZE
    scale = (h - 1) / (_VIEW_X[1] - _VIEW_X[0])  # pixels per mm
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    rows, cols = np.mgrid[0:h, 0:w]
    # world coordinates of every pixel centre
    px = _VIEW_X[0] + rows / scale
    py = (w / 2 - cols) / scale
    # the corridor the robot's body sweeps when it walks straight at the post
    img[(np.abs(py) < CLEARANCE) & (px > -CONTACT_X)] = _BAND_COLOUR

    def to_px(p: NDArray[np.float64]) -> tuple[float, float]:
        return (p[0] - _VIEW_X[0]) * scale, w / 2 - p[1] * scale

    def disk(
        centre: NDArray[np.float64], rx: float, colour: tuple[int, int, int], ry: float = 0.0
    ) -> None:
        ry = ry or rx
        mask = ((px - centre[0]) / rx) ** 2 + ((py - centre[1]) / ry) ** 2 <= 1.0
        img[mask] = colour

    disk(np.zeros(2), POST_RADIUS, _POST_COLOUR)
    for a, b in itertools.pairwise(trajectory):
        (r0, c0), (r1, c1) = to_px(a), to_px(b)
        n = int(max(abs(r1 - r0), abs(c1 - c0))) + 2
        rr = np.clip(np.round(np.linspace(r0, r1, n)).astype(int), 0, h - 1)
        cc = np.clip(np.round(np.linspace(c0, c1, n)).astype(int), 0, w - 1)
        img[rr, cc] = _TRAIL_COLOUR
    for p in trajectory:
        disk(p, 12.0, _TRAIL_COLOUR)
    disk(robot, ROBOT_HALF_DEPTH, _ROBOT_COLOUR, ROBOT_HALF_WIDTH)
    return img
