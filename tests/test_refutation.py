"""A correction refutes the action it rejected, at its place: no option class offers it there."""

from __future__ import annotations

import numpy as np

from choicelfd import ConfidencePolicy, paper_policy
from choicelfd.experiments._table1_replay import _evaluation_seeds
from choicelfd.experiments.table1 import Table1Config, evaluate_order
from choicelfd.presets import library_parts


def _band(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 10, size=(400, 2))
    y = np.where(X[:, 0] < 4, "F", rng.choice(["L", "R"], size=400))
    return X, y


def test_an_option_never_offers_a_corrected_action_at_the_correction():
    X, y = _band()
    inside = np.flatnonzero((X[:, 0] > 5) & (X[:, 0] < 9))[:3]
    corrects: list[str | None] = [None] * len(y)
    for i in inside:  # the teacher said L where the robot had taken R
        y[i], corrects[i] = "L", "R"
    policy = ConfidencePolicy(random_state=0).fit(X, y, corrects=corrects)
    assert any(o.actions == {"L", "R"} for o in policy.option_classes_)
    for i in inside:
        d = policy.decide(X[i])
        assert "R" not in d.choices and d.action == "L"
        near = X[i] + [0.5 * policy.place_radius_ * policy.scale_[0], 0.0]
        assert "R" not in policy.decide(near).choices
    far = np.array([7.0, 5.0])
    assert min(np.linalg.norm((X[inside] - far) / policy.scale_, axis=1)) > policy.place_radius_
    assert policy.decide(far).choices == {"L", "R"}


def test_the_papers_method_does_not_read_corrections_as_refutations():
    X, y = _band()
    i = int(np.flatnonzero((X[:, 0] > 5) & (X[:, 0] < 9))[0])
    corrects: list[str | None] = [None] * len(y)
    y[i], corrects[i] = "L", "R"
    policy = paper_policy(random_state=0).fit(X, y, corrects=corrects)
    assert policy._refute_tree is None


def test_no_final_policy_offers_what_the_teacher_corrected_there():
    config = Table1Config(
        seed=11,
        trials=30,
        evaluations=1,
        closed_loop_episodes=0,
        heldout_episodes=0,
        policy_params=library_parts(),
    )
    library = config.record()
    seeds = _evaluation_seeds(config.seed, 0, len(library))
    ev = evaluate_order(library, seeds["order"], "CE-Opt", config, policy_seed=seeds["policy_seed"])
    policy = ev.policy
    rows = np.flatnonzero(policy.corrects_ >= 0)
    assert rows.size  # the protocol's teacher corrected something
    for i in rows:
        x, rejected = ev.states[i], policy.classes_[policy.corrects_[i]]
        for commitment in (None, *config.actions):
            d = policy.decide(x, commitment=commitment if commitment != rejected else None)
            if len(d.choices) > 1:
                assert rejected not in d.choices
