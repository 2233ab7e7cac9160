"""The obstacle-avoidance Gymnasium environment."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import choicelfd.envs as envs
from choicelfd.envs import ENV_ID, Action, ObstacleAvoidanceEnv


def test_registered_with_string_entry_point_and_time_limit() -> None:
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "choicelfd.envs.obstacle:ObstacleAvoidanceEnv"
    assert spec.max_episode_steps == envs.MAX_EPISODE_STEPS


def test_double_import_does_not_re_register() -> None:
    import importlib

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(envs)


def test_check_env_passes_with_warnings_as_errors() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_action_enum() -> None:
    assert [(a.name, int(a)) for a in Action] == [("F", 0), ("L", 1), ("R", 2)]


def test_reset_info_and_observation() -> None:
    env = ObstacleAvoidanceEnv()
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (2,)
    x, y = info["true_state"]
    assert 1200 <= x <= 1600 and -50 <= y <= 50
    assert info["valid_actions"] == {Action.F}
    assert info["committed_side"] is None
    assert not info["passed"] and not info["collided"]


def test_same_seed_same_episode() -> None:
    def run(seed: int) -> list[np.ndarray]:
        env = ObstacleAvoidanceEnv()
        out = [env.reset(seed=seed)[0]]
        for a in [0, 0, 1, 1, 0]:
            out.append(env.step(a)[0])
        return out

    assert all(np.array_equal(a, b) for a, b in zip(run(5), run(5), strict=True))


def test_noise_grows_with_distance() -> None:
    env = ObstacleAvoidanceEnv(actuation_noise=0.0)
    errs = {}
    for x in (300.0, 1500.0):
        e = []
        for s in range(200):
            obs, info = env.reset(seed=s, options={"state": (x, 0.0)})
            e.append(obs - info["true_state"])
        errs[x] = np.std(e)
    assert errs[1500.0] > 2 * errs[300.0]


def test_noise_free_when_asked() -> None:
    env = ObstacleAvoidanceEnv(sensor_noise=0.0, sensor_noise_floor=0.0, actuation_noise=0.0)
    obs, _info = env.reset(seed=0, options={"state": (1000.0, 0.0)})
    np.testing.assert_allclose(obs, [1000.0, 0.0])
    obs, *_ = env.step(Action.L)
    np.testing.assert_allclose(obs, [1000.0, 100.0])


def test_walking_straight_collides_with_negative_reward() -> None:
    env = ObstacleAvoidanceEnv(actuation_noise=0.0)
    env.reset(seed=0, options={"state": (1000.0, 0.0)})
    for _ in range(20):
        _, reward, terminated, _truncated, info = env.step(Action.F)
        if terminated:
            break
    assert terminated and info["collided"] and not info["passed"] and reward == -1.0


def test_sidestepping_then_walking_passes_with_reward() -> None:
    env = ObstacleAvoidanceEnv(actuation_noise=0.0)
    env.reset(seed=0, options={"state": (800.0, 0.0)})
    for _ in range(3):
        _, _, _, _, info = env.step(Action.R)
    assert info["committed_side"] is Action.R
    assert info["valid_actions"] == {Action.F}
    total = 0.0
    for _ in range(20):
        _, reward, terminated, _, info = env.step(Action.F)
        total += reward
        if terminated:
            break
    assert info["passed"] and not info["collided"] and total == 1.0


def test_commitment_tracked_from_the_trajectory() -> None:
    env = ObstacleAvoidanceEnv(actuation_noise=0.0)
    env.reset(seed=0, options={"state": (800.0, 0.0)})
    env.step(Action.L)
    _, _, _, _, info = env.step(Action.R)  # a reversal does not change the commitment
    assert info["committed_side"] is Action.L
    assert Action.R not in info["valid_actions"]


def test_time_limit_from_registration() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0, options={"state": (1000.0, 0.0)})
    truncated = False
    for n in range(1, 200):  # L, R, L, R... oscillates in front of the post forever
        _, _, terminated, truncated, _ = env.step(n % 2 + 1)
        if terminated or truncated:
            break
    assert truncated and n == envs.MAX_EPISODE_STEPS


def test_render_draws_post_robot_and_trajectory() -> None:
    env = ObstacleAvoidanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    blank = env.render()
    for a in [0, 0, 0, 1, 1]:
        env.step(a)
    img = env.render()
    assert img is not None and blank is not None
    assert img.dtype == np.uint8 and img.shape == (360, 480, 3)
    assert (img == (200, 40, 40)).all(axis=-1).any()  # post
    assert (img == (40, 90, 200)).all(axis=-1).any()  # robot
    assert (img == (120, 120, 120)).all(axis=-1).sum() > (blank == (120, 120, 120)).all(-1).sum()


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"sensor_noise": -0.1}, ValueError, "sensor_noise"),
        ({"actuation_noise": float("inf")}, ValueError, "actuation_noise"),
        ({"sensor_noise": "high"}, TypeError, "sensor_noise"),
        ({"render_mode": "human"}, ValueError, "render_mode"),
    ],
)
def test_bad_constructor_arguments(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        ObstacleAvoidanceEnv(**kwargs)


@pytest.mark.parametrize("action", [3, -1, 1.5, "F", True])
def test_bad_action(action: object) -> None:
    env = ObstacleAvoidanceEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be"):
        env.step(action)


def test_bad_start_state() -> None:
    env = ObstacleAvoidanceEnv()
    with pytest.raises(ValueError, match="options"):
        env.reset(seed=0, options={"state": (1.0, 2.0, 3.0)})
