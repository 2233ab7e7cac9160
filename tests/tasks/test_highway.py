"""The highway task: features, a teacher that never crashes, equivalent overtakes, CBA."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")

from choicelfd import ConfidencePolicy
from choicelfd.tasks import run_cba, run_teacher
from choicelfd.tasks.highway import (
    FEATURE_NAMES,
    DriveAction,
    drive_features,
    highway_task,
)


@pytest.fixture(scope="module")
def task():
    return highway_task()


def _place(env, cars):
    """Put the ego car in the middle lane and ``cars`` (dx, lane, speed) around it."""
    from highway_env.vehicle.kinematics import Vehicle

    base = env.unwrapped
    ego = base.vehicle
    road = base.road
    road.vehicles = [ego]
    for dx, lane, speed in cars:
        pos = road.network.get_lane(("0", "1", lane)).position(ego.position[0] + dx, 0)
        road.vehicles.append(Vehicle(road, pos, 0.0, speed))
    for v in road.vehicles:
        v.lane_index = road.network.get_closest_lane_index(v.position, v.heading)
    return base.observation_type.observe()


def test_observation_matches_highway_envs_own(task):
    from highway_env.envs.common.observation import KinematicObservation

    env = task.make_env()
    env.reset(seed=0)
    own = KinematicObservation(
        env.unwrapped,
        features=["presence", "x", "y", "vx", "vy"],
        vehicles_count=env.unwrapped.observation_type.vehicles_count,
        absolute=False,
        normalize=False,
        see_behind=True,
        clip=False,
    )
    for _ in range(3):
        obs, *_ = env.step(int(DriveAction.IDLE))
        np.testing.assert_allclose(obs, own.observe(), rtol=1e-5, atol=1e-4)


def test_features_are_documented_and_raw(task):
    env = task.make_env()
    env.reset(seed=0)
    obs = _place(env, [(30.0, 1, 18.0), (-20.0, 2, 18.0)])
    x = task.features(obs)
    assert x.shape == (len(FEATURE_NAMES),)
    f = dict(zip(FEATURE_NAMES, x, strict=True))
    assert f["y"] == pytest.approx(4.0)
    assert f["gap_ahead"] == pytest.approx(30.0, abs=0.5)
    assert f["dv_ahead"] == pytest.approx(18.0 - f["speed"], abs=0.1)
    assert f["left_gap_ahead"] == 100.0 and f["left_gap_behind"] == 100.0
    assert f["right_gap_behind"] == pytest.approx(20.0, abs=0.5)
    # a lane that does not exist has no room
    left_lane = drive_features(np.array([[1, 0, 0.0, 25, 0]] + [[0] * 5] * 3))
    assert left_lane[4] == 0.0 and left_lane[6] == 0.0
    with pytest.raises(ValueError, match="Kinematics"):
        drive_features(np.zeros(5))


def test_oracle_offers_both_overtakes_and_the_teacher_takes_both(task):
    env = task.make_env()
    env.reset(seed=0)
    _place(env, [(25.0, 1, 17.0)])
    both = frozenset({DriveAction.LANE_LEFT, DriveAction.LANE_RIGHT})
    assert task.valid_actions(env) == both
    teacher = task.make_teacher(env, np.random.default_rng(0))
    assert {teacher.demonstrate(None) for _ in range(30)} == both
    # a car beside on the left: only the right lane is safe
    _place(env, [(25.0, 1, 17.0), (-3.0, 0, 20.0)])
    assert task.valid_actions(env) == frozenset({DriveAction.LANE_RIGHT})
    # no room either side: brake
    _place(env, [(25.0, 1, 17.0), (20.0, 0, 17.0), (20.0, 2, 17.0)])
    assert task.valid_actions(env) == frozenset({DriveAction.SLOWER})


def test_teacher_never_crashes(task):
    result = run_teacher(task, episodes=4, seed=0)
    assert result.success_rate == 1.0
    assert result.fidelity.wrong_share == 0.0  # its actions are always in the oracle's set


def test_a_short_cba_run_learns_with_readable_names(task):
    run = run_cba(task, ConfidencePolicy(random_state=0), episodes=3, seed=0)
    demos = [e.demonstrations for e in run.episodes]
    assert demos[0] > demos[-1]
    for option in run.policy.option_classes_:
        assert option.name.startswith("O-") and "|" in option.name
    assert set(run.policy.classes_) <= set(DriveAction)


def test_bad_arguments():
    with pytest.raises(ValueError, match="duration"):
        highway_task(duration=0)
    with pytest.raises(TypeError, match="unknown teacher distances"):
        highway_task(block=3.0)
