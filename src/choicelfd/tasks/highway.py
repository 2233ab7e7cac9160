"""Driving on highway-env (Farama) as a :class:`~choicelfd.tasks.Task`: lane choice on a highway.

The ego car starts in the middle lane and drives for ``duration`` policy steps (one a second) on
a straight three-lane highway
with highway-env's discrete meta-actions (:class:`DriveAction`). The other cars drive at constant
speeds (16-21 m/s by default, each in its own lane) below the ego car's 25 m/s, so the ego car
keeps catching up with a slower car and has to overtake it; from the middle lane, overtaking on
the left and on the right are the equivalent choice.

**The teacher** (:class:`DriveTeacher`) reads the true state and picks uniformly at random among
the actions it considers right there (the oracle's valid set, :func:`valid_drive_actions`):

- a car less than ``block_gap`` ahead in its lane: the safe lane changes (at least
  ``clear_gap`` free ahead and ``rear_gap`` free behind in the target lane), if any; else
  ``SLOWER`` while it is closing in (``IDLE`` when it is not, or at the lowest speed);
- otherwise ``FASTER`` below the top speed with more than ``free_gap`` ahead, else ``IDLE``.

It never crashes where a crash is avoidable: its success rate (:func:`~choicelfd.tasks.run_teacher`)
is the reference for a learned policy.

**State features** (raw, unscaled; metres and metres per second), from highway-env's Kinematics
observation (``presence, x, y, vx, vy`` of the ego car and, relative to it, of the nearest cars):

===  ======================  ==========================================================
 0   ``y``                    lateral position of the ego car (lane ``i`` is at ``4 i`` m,
                              lane 0 the leftmost)
 1   ``speed``                the ego car's speed
 2   ``gap_ahead``            distance to the nearest car ahead in the ego car's lane
 3   ``dv_ahead``             that car's speed minus the ego car's
 4   ``left_gap_ahead``       the same in the lane to the left ...
 5   ``left_dv_ahead``
 6   ``left_gap_behind``      ... and the distance to the nearest car behind there
 7   ``right_gap_ahead``      the same for the lane to the right
 8   ``right_dv_ahead``
 9   ``right_gap_behind``
===  ======================  ==========================================================

Distances are centre to centre along the road, capped at ``sensing_range`` when no car is seen
(speed difference 0 then); a lane that does not exist has gaps 0 (no room). A car beside the ego
car counts as behind (gap 0 to a few metres). The ego car's lane is the nearest to its ``y``.

Needs the ``domains`` extra (``pip install 'choicelfd[domains]'``).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from enum import IntEnum
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from choicelfd._extras import require
from choicelfd.tasks.base import Task

__all__ = [
    "FEATURE_NAMES",
    "DriveAction",
    "DriveTeacher",
    "drive_features",
    "highway_task",
    "valid_drive_actions",
]

#: Names of the state features (module docstring).
FEATURE_NAMES: tuple[str, ...] = (
    "y",
    "speed",
    "gap_ahead",
    "dv_ahead",
    "left_gap_ahead",
    "left_dv_ahead",
    "left_gap_behind",
    "right_gap_ahead",
    "right_dv_ahead",
    "right_gap_behind",
)

LANE_WIDTH = 4.0


class DriveAction(IntEnum):
    """highway-env's discrete meta-actions, in its order (``int(a)`` goes to ``env.step``)."""

    LANE_LEFT = 0
    IDLE = 1
    LANE_RIGHT = 2
    FASTER = 3
    SLOWER = 4


def _lane_view(
    ego_x: float,
    ego_speed: float,
    ego_lane: int,
    others: Sequence[tuple[float, int, float]],
    lanes: int,
    sensing_range: float,
) -> NDArray[np.float64]:
    """Gaps and speed differences per lane (features 2-9) from ``(x, lane, speed)`` of others."""
    out = np.empty(8)
    slots = ((0, False), (-1, True), (1, True))  # (lane offset, report the gap behind)
    col = 0
    for offset, want_behind in slots:
        lane = ego_lane + offset
        exists = 0 <= lane < lanes
        ahead, dv, behind = sensing_range, 0.0, sensing_range
        if exists:
            for x, other_lane, speed in others:
                if other_lane != lane:
                    continue
                dx = x - ego_x
                if 0 < dx < ahead:
                    ahead, dv = dx, speed - ego_speed
                elif dx <= 0 and -dx < behind:
                    behind = -dx
        else:
            ahead = behind = 0.0
        out[col : col + 2] = ahead, dv
        col += 2
        if want_behind:
            out[col] = behind
            col += 1
    return out


def drive_features(
    observation: Any, lanes: int = 3, sensing_range: float = 100.0
) -> NDArray[np.float64]:
    """The state vector (module docstring) of a Kinematics observation.

    ``observation`` has rows ``presence, x, y, vx, vy``: the ego car's absolute, the others'
    relative to it (highway-env's ``absolute=False, normalize=False``).
    """
    obs = np.asarray(observation, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != 5:
        raise ValueError(
            "expected a Kinematics observation with rows (presence, x, y, vx, vy); got shape "
            f"{obs.shape}"
        )
    ego = obs[0]
    y, speed = float(ego[2]), float(ego[3])
    ego_lane = int(np.clip(np.rint(y / LANE_WIDTH), 0, lanes - 1))
    others = [
        (float(r[1]), int(np.rint((y + r[2]) / LANE_WIDTH)), speed + float(r[3]))
        for r in obs[1:]
        if r[0] > 0.5
    ]
    view = _lane_view(0.0, speed, ego_lane, others, lanes, sensing_range)
    return np.concatenate([[y, speed], view])


def _env_classes() -> tuple[type, type]:
    """The environment and its observation (built on first use: importing stays cheap)."""
    require("highway_env", "the highway task")
    from highway_env.envs.common.observation import KinematicObservation
    from highway_env.envs.highway_env import HighwayEnvFast
    from highway_env.vehicle.kinematics import Vehicle

    class FastKinematics(KinematicObservation):
        """highway-env's Kinematics rows (presence, x, y, vx, vy), computed without pandas."""

        def observe(self) -> np.ndarray:
            rows = np.zeros((self.vehicles_count, 5), dtype=np.float64)
            if not self.env.road:
                return rows.astype(self.space().dtype)
            ego = self.observer_vehicle
            ex, ey = ego.position
            evx, evy = ego.velocity
            rows[0] = 1.0, ex, ey, evx, evy
            close = self.env.road.close_objects_to(
                ego,
                self.env.PERCEPTION_DISTANCE,
                count=self.vehicles_count - 1,
                see_behind=self.see_behind,
                sort=self.order == "sorted",
                vehicles_only=True,
            )
            for i, v in enumerate(close[: self.vehicles_count - 1], start=1):
                rows[i] = (
                    1.0,
                    v.position[0] - ex,
                    v.position[1] - ey,
                    v.velocity[0] - evx,
                    (v.velocity[1] - evy),
                )
            return rows.astype(self.space().dtype)

    class SlowTrafficHighway(HighwayEnvFast):
        """highway-fast-v0 with constant-speed traffic that keeps its lane."""

        def define_spaces(self) -> None:
            super().define_spaces()
            cfg = self.config["observation"]
            self.observation_type = FastKinematics(
                self,
                features=["presence", "x", "y", "vx", "vy"],
                vehicles_count=cfg["vehicles_count"],
                absolute=False,
                normalize=False,
                see_behind=True,
                order="sorted",
                clip=False,
            )
            self.observation_space = self.observation_type.space()

        def _create_vehicles(self) -> None:
            super()._create_vehicles()
            low, high = self.config["traffic_speed"]
            ego = self.vehicle
            traffic = [ego]
            for v in self.road.vehicles:
                if v is ego:
                    continue
                car = Vehicle(
                    self.road, v.position, v.heading, float(self.np_random.uniform(low, high))
                )
                car.check_collisions = False
                traffic.append(car)
            self.road.vehicles = traffic

    return SlowTrafficHighway, FastKinematics


def _true_view(env: gym.Env, sensing_range: float) -> tuple[Any, int, NDArray[np.float64]]:
    base = env.unwrapped
    ego = base.vehicle  # type: ignore[attr-defined]
    lanes = int(base.config["lanes_count"])  # type: ignore[attr-defined]
    lane = int(ego.target_lane_index[2])
    others = [
        (float(v.position[0]), int(v.lane_index[2]), float(v.speed))
        for v in base.road.vehicles  # type: ignore[attr-defined]
        if v is not ego
    ]
    view = _lane_view(float(ego.position[0]), float(ego.speed), lane, others, lanes, sensing_range)
    return ego, lane, view


def valid_drive_actions(
    env: gym.Env,
    *,
    block_gap: float = 35.0,
    clear_gap: float = 40.0,
    rear_gap: float = 12.0,
    free_gap: float = 60.0,
    sensing_range: float = 100.0,
) -> frozenset[Hashable]:
    """The actions the teacher considers right at ``env``'s true state (module docstring).

    The ego car's lane is its target lane (where a lane change in progress is taking it).
    """
    ego, _, v = _true_view(env, sensing_range)
    gap, dv = v[0], v[1]
    index, top = int(ego.speed_index), len(ego.target_speeds) - 1
    if gap < block_gap:
        safe = set()
        if v[2] >= clear_gap and v[4] >= rear_gap:
            safe.add(DriveAction.LANE_LEFT)
        if v[5] >= clear_gap and v[7] >= rear_gap:
            safe.add(DriveAction.LANE_RIGHT)
        if safe:
            return frozenset(safe)
        if dv < 0 and index > 0:
            return frozenset({DriveAction.SLOWER})
        return frozenset({DriveAction.IDLE})
    if index < top and gap >= free_gap:
        return frozenset({DriveAction.FASTER})
    return frozenset({DriveAction.IDLE})


def _tolerated(valid: frozenset[Hashable], ego: Any) -> frozenset[Hashable]:
    """Add the no-op speed changes (FASTER at the top speed, SLOWER at the lowest) to IDLE."""
    if DriveAction.IDLE not in valid:
        return valid
    extra = set()
    if int(ego.speed_index) == len(ego.target_speeds) - 1:
        extra.add(DriveAction.FASTER)
    if int(ego.speed_index) == 0:
        extra.add(DriveAction.SLOWER)
    return valid | extra


class DriveTeacher:
    """Picks uniformly at random among :func:`valid_drive_actions` at ``env``'s true state."""

    def __init__(self, env: gym.Env, rng: np.random.Generator, **rule: float) -> None:
        self.env = env
        self.rng = rng
        self.rule = rule

    def reset(self) -> None:
        """Nothing to forget between episodes."""

    def demonstrate(self, state: Any) -> DriveAction:
        """One of the right actions, uniformly at random."""
        best = sorted(DriveAction(int(a)) for a in valid_drive_actions(self.env, **self.rule))  # type: ignore[call-overload]
        return best[int(self.rng.integers(len(best)))]

    def correct(self, state: Any, action: Hashable) -> DriveAction | None:
        """``None`` if ``action`` is right here, else one of the right actions."""
        if action in valid_drive_actions(self.env, **self.rule):
            return None
        return self.demonstrate(state)


def highway_task(
    *,
    duration: int = 30,
    vehicles: int = 10,
    density: float = 0.5,
    traffic_speed: tuple[float, float] = (16.0, 21.0),
    target_speeds: Sequence[float] = (15.0, 20.0, 25.0),
    simulation_frequency: int = 5,
    sensing_range: float = 100.0,
    render_mode: str | None = None,
    **rule: float,
) -> Task:
    """Lane choice on a three-lane highway with a scripted teacher (module docstring).

    Parameters
    ----------
    duration : int, default 30
        Policy steps (seconds) per episode.
    vehicles : int, default 10
        Other cars, placed ahead of the ego car.
    density : float, default 0.5
        highway-env's ``vehicles_density`` (lower: longer gaps between the cars).
    traffic_speed : (float, float), default (16, 21)
        Range of the other cars' constant speeds (m/s).
    target_speeds : sequence of float, default (15, 20, 25)
        The ego car's speeds for FASTER / SLOWER; it starts at 25 m/s.
    simulation_frequency : int, default 5
        Simulation steps per second (highway-fast-v0's setting).
    sensing_range : float, default 100
        Gap reported when no car is seen in a lane (m).
    render_mode : str, optional
        ``"rgb_array"`` for frames; rendering is off by default.
    **rule : float
        The teacher's distances, passed to :func:`valid_drive_actions` (``block_gap``,
        ``clear_gap``, ``rear_gap``, ``free_gap``).

    Returns
    -------
    Task
    """
    require("highway_env", "the highway task")
    for name in ("duration", "vehicles", "simulation_frequency"):
        value = locals()[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int; got {value!r}")
    low, high = (float(v) for v in traffic_speed)
    if not 0 <= low <= high:
        raise ValueError(
            f"traffic_speed must be (low, high) with 0 <= low <= high; got {traffic_speed!r}"
        )
    if not density > 0:
        raise ValueError(f"density must be > 0; got {density!r}")
    unknown = set(rule) - {"block_gap", "clear_gap", "rear_gap", "free_gap"}
    if unknown:
        raise TypeError(f"unknown teacher distances {sorted(unknown)}")
    rule = {**rule, "sensing_range": float(sensing_range)}
    config = {
        "lanes_count": 3,
        "vehicles_count": vehicles,
        "vehicles_density": float(density),
        "initial_lane_id": 1,
        "duration": duration,
        "simulation_frequency": simulation_frequency,
        "policy_frequency": 1,
        "observation": {"type": "Kinematics", "vehicles_count": min(vehicles + 1, 10)},
        "action": {"type": "DiscreteMetaAction", "target_speeds": list(target_speeds)},
        "traffic_speed": (low, high),
        "offscreen_rendering": render_mode == "rgb_array",
    }

    def make_env() -> gym.Env:
        env_class, _ = _env_classes()
        return env_class(config=dict(config), render_mode=render_mode)

    def valid(env: gym.Env) -> frozenset[Hashable]:
        return valid_drive_actions(env, **rule)

    def tolerated(env: gym.Env) -> frozenset[Hashable]:
        return _tolerated(valid(env), env.unwrapped.vehicle)  # type: ignore[attr-defined]

    def features(observation: Any) -> NDArray[np.float64]:
        return drive_features(observation, 3, float(sensing_range))

    def make_teacher(env: gym.Env, rng: np.random.Generator) -> DriveTeacher:
        return DriveTeacher(env, rng, **rule)

    def success(
        observation: Any, reward: float, terminated: bool, truncated: bool, info: dict[str, Any]
    ) -> bool:
        return not bool(info.get("crashed"))

    return Task(
        name="highway",
        make_env=make_env,
        make_teacher=make_teacher,
        valid_actions=valid,
        success=success,
        actions=tuple(DriveAction),
        action_names=tuple(a.name for a in DriveAction),
        features=features,
        tolerated_actions=tolerated,
        binding_actions=frozenset({DriveAction.LANE_LEFT, DriveAction.LANE_RIGHT}),
        max_steps=duration,
        description="Three-lane highway: overtake slower cars on the left or on the right.",
    )
