"""The simulated teacher and the replay teacher."""

from __future__ import annotations

import numpy as np
import pytest

from choicelfd.envs import Action, ObstacleAvoidanceEnv, tolerated_actions, valid_actions
from choicelfd.envs.domain import AVOID_FAR, AVOID_NEAR
from choicelfd.teachers import ReplayTeacher, SimulatedTeacher, Teacher, record_library

F, L, R = Action.F, Action.L, Action.R


def run_trial(teacher: SimulatedTeacher, env: ObstacleAvoidanceEnv, seed: int) -> dict:
    teacher.reset(seed=seed)
    obs, info = env.reset(seed=seed)
    actions, invalid = [], 0
    while True:
        a = teacher.demonstrate(obs)
        invalid += a not in info["valid_actions"]
        actions.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated or len(actions) > 60:
            return {"actions": actions, "invalid": invalid, **info}


def test_implements_the_teacher_protocol() -> None:
    assert isinstance(SimulatedTeacher(), Teacher)
    lib = record_library(1, seed=0)
    assert isinstance(ReplayTeacher(lib[0]), Teacher)


def test_behaves_like_the_papers_teacher() -> None:
    env = ObstacleAvoidanceEnv()
    teacher = SimulatedTeacher(env)
    for seed in range(30):
        out = run_trial(teacher, env, seed)
        assert out["passed"] and not out["collided"] and out["invalid"] == 0
        assert AVOID_NEAR <= teacher.avoid_distance <= AVOID_FAR
        sides = {a for a in out["actions"] if a is not F}
        assert len(sides) == 1  # committed: never a sidestep the other way
        first = out["actions"].index(next(iter(sides)))
        assert all(a is F for a in out["actions"][:first])  # walks forward first


def test_avoidance_distance_drawn_anew_each_trial() -> None:
    teacher = SimulatedTeacher(seed=1)
    draws = set()
    for _ in range(10):
        teacher.reset()
        draws.add(teacher.avoid_distance)
    assert len(draws) == 10


def test_a_consistent_teacher_always_does_the_same() -> None:
    env = ObstacleAvoidanceEnv()
    teacher = SimulatedTeacher(env, inconsistency=0.0)
    for seed in range(10):
        out = run_trial(teacher, env, seed)
        assert teacher.avoid_distance == (AVOID_NEAR + AVOID_FAR) / 2
        assert out["committed_side"] is L


def test_unbound_teacher_takes_the_state_as_the_truth() -> None:
    teacher = SimulatedTeacher(seed=0)
    teacher.avoid_distance = 700.0
    assert teacher.demonstrate(np.array([1200.0, 0.0])) is F
    side = teacher.demonstrate(np.array([650.0, 0.0]))
    assert side in (L, R)
    assert teacher.demonstrate(np.array([650.0, 0.0])) is side  # committed


def test_bound_teacher_reads_the_env_not_the_noisy_state() -> None:
    env = ObstacleAvoidanceEnv()
    teacher = SimulatedTeacher(env, seed=0)
    teacher.avoid_distance = 700.0
    env.reset(seed=0, options={"state": (1300.0, 0.0)})
    # the robot's estimate says it is close; the teacher sees it is still far
    assert teacher.demonstrate(np.array([200.0, 0.0])) is F


def test_lenient_corrects_only_oracle_invalid_actions() -> None:
    teacher = SimulatedTeacher(seed=0, strictness="lenient")
    teacher.avoid_distance = 600.0
    assert teacher.correct(np.array([1400.0, 0.0]), L) is F  # sidestep far away: wrong
    assert teacher.correct(np.array([300.0, 0.0]), F) in (L, R)  # towards the post: wrong
    teacher.reset()
    assert teacher.correct(np.array([800.0, 0.0]), L) is None  # early sidestep: equivalent


def test_lenient_corrects_reversal_and_wandering() -> None:
    teacher = SimulatedTeacher(seed=0)
    teacher.avoid_distance = 600.0
    assert teacher.correct(np.array([500.0, 0.0]), L) is None  # the robot commits left
    assert teacher.correct(np.array([500.0, 100.0]), R) is L  # reversing the side
    assert teacher.correct(np.array([300.0, 300.0]), L) is None  # one harmless extra sidestep
    assert teacher.correct(np.array([300.0, 400.0]), L) is F  # wandering far past clearance


def test_strict_corrects_every_difference_from_its_plan() -> None:
    teacher = SimulatedTeacher(seed=0, strictness="strict")
    teacher.avoid_distance = 600.0
    assert teacher.correct(np.array([800.0, 0.0]), L) is F  # valid, but not what it would do
    assert teacher.correct(np.array([800.0, 0.0]), F) is None


def test_correct_never_returns_an_invalid_action() -> None:
    rng = np.random.default_rng(0)
    for strictness in ("lenient", "strict"):
        teacher = SimulatedTeacher(seed=1, strictness=strictness)
        for _ in range(300):
            teacher.reset()
            state = rng.uniform([-100, -300], [1600, 300])
            fixed = teacher.correct(state, Action(rng.integers(3)))
            assert fixed is None or fixed in valid_actions(state, teacher._side)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"strictness": "harsh"}, ValueError, "strictness"),
        ({"inconsistency": 1.5}, ValueError, "inconsistency"),
        ({"inconsistency": "high"}, TypeError, "inconsistency"),
        ({"sensor_noise": -1.0}, ValueError, "sensor_noise"),
        ({"preferred_side": Action.F}, ValueError, "preferred_side"),
        ({"seed": "x"}, TypeError, "seed"),
        ({"env": object()}, TypeError, "env"),
    ],
)
def test_bad_arguments(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        SimulatedTeacher(**kwargs)


def test_bad_action_to_correct() -> None:
    with pytest.raises(ValueError, match="action"):
        SimulatedTeacher().correct(np.array([1000.0, 0.0]), "jump")


# -- replay ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trial():
    return record_library(1, seed=4)[0]


def test_replay_demonstrates_the_recorded_actions(trial) -> None:
    teacher = ReplayTeacher(trial)
    assert [teacher.demonstrate(np.array(s.state)) for s in trial.steps] == [
        s.action for s in trial.steps
    ]
    assert teacher.cursor == len(trial) - 1
    teacher.reset()
    assert teacher.cursor == 0


def test_replay_corrects_only_invalid_actions(trial) -> None:
    teacher = ReplayTeacher(trial)
    for s in trial.steps:
        for a in Action:
            expected = None if a in tolerated_actions(s.true_state, s.valid_actions) else s.action
            assert teacher.correct(np.array(s.state), a) == expected


def test_replay_strict_corrects_any_other_action(trial) -> None:
    teacher = ReplayTeacher(trial, strictness="strict")
    for s in trial.steps:
        for a in Action:
            assert teacher.correct(np.array(s.state), a) == (None if a is s.action else s.action)


def test_replay_rejects_a_state_not_in_its_trial(trial) -> None:
    with pytest.raises(ValueError, match="not one of the"):
        ReplayTeacher(trial).demonstrate(np.array([1.0, 2.0]))


def test_replay_bad_arguments(trial) -> None:
    with pytest.raises(TypeError, match="trial"):
        ReplayTeacher("trial.jsonl")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="strictness"):
        ReplayTeacher(trial, strictness="harsh")  # type: ignore[arg-type]
