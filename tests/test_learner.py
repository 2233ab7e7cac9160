from __future__ import annotations

import numpy as np
import pytest

from choicelfd import CBALearner, ConfidencePolicy, PaperThresholds
from choicelfd.data.records import Source


class BandTeacher:
    """F for x < 4; beyond, L or R at random (a fresh coin per trial), committed within a trial."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.side = None
        self.n_resets = 0

    def reset(self) -> None:
        self.side = None
        self.n_resets += 1

    def demonstrate(self, state):
        if state[0] < 4:
            return "F"
        if self.side is None:
            self.side = str(self.rng.choice(["L", "R"]))
        return self.side

    def correct(self, state, action):
        if state[0] < 4:
            return None if action == "F" else "F"
        return None if action in ("L", "R") else self.demonstrate(state)


def run(learner: CBALearner, n_trials: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n_trials):
        learner.reset()
        for x in np.linspace(0, 10, 15):
            learner.step([x + rng.normal(0, 0.2), rng.normal(0, 0.5)])
    return learner


def test_first_step_asks_and_counters_match_records():
    learner = run(CBALearner(ConfidencePolicy(random_state=0), BandTeacher(), random_state=0))
    first = learner.records_[0]
    assert first.source is Source.CE and first.reason == "no_data" and first.policy_version == 0
    by_source = {s: sum(r.source is s for r in learner.records_) for s in Source}
    assert learner.n_ce_ == by_source[Source.CE] > 0
    assert learner.n_cd_ == by_source[Source.CD]
    assert learner.n_autonomous_ == by_source[Source.AUTONOMOUS] > 0
    assert learner.counts()["total"] == learner.n_demonstrations == len(learner.y_)
    assert learner.X_.shape == (learner.n_demonstrations, 2)
    assert learner.policy_version_ == learner.n_demonstrations  # one retrain per demonstration
    # Each demonstration is stored with its decision-time state and its source.
    demos = [r for r in learner.records_ if r.demonstrated]
    np.testing.assert_array_equal(np.vstack([r.state for r in demos]), learner.X_)
    assert [r.action for r in demos] == learner.y_
    assert [r.source for r in demos] == learner.sources_
    assert learner.records_[-1].trial == 11 and learner.teacher.n_resets == 12


def test_learner_gets_autonomous_with_practice():
    learner = run(CBALearner(ConfidencePolicy(random_state=0), BandTeacher(), random_state=0), 20)
    per_trial = np.bincount([r.trial for r in learner.records_ if r.demonstrated], minlength=20)
    assert per_trial[:3].sum() > per_trial[-3:].sum()


def test_correction_replaces_the_action_and_is_stored():
    class Contrarian(BandTeacher):
        def correct(self, state, action):
            return "R" if action != "R" else None

    # the paper's threshold rule acts after two demonstrations (the calibrated one would ask)
    policy = ConfidencePolicy(thresholds=PaperThresholds(), random_state=0)
    learner = CBALearner(policy, Contrarian(), random_state=0)
    learner.demonstrate([0.0, 0.0], "F")
    learner.demonstrate([0.1, 0.0], "F")
    rec = learner.step([0.05, 0.0])
    assert rec.source is Source.CD and rec.action == "R" and rec.policy_action == "F"
    assert learner.y_[-1] == "R" and learner.sources_[-1] is Source.CD
    # the rejected action goes to every retrain: evidence against an option holding both
    assert learner.corrects_ == [None, None, "F"]


def test_a_correction_names_what_it_corrected_and_nothing_else_does() -> None:
    learner = CBALearner(ConfidencePolicy(), actions=["F", "L", "R"])
    learner.demonstrate([0.0, 0.0], "F")
    learner.demonstrate([0.5, 0.0], "L", "cd", corrects="F")
    assert learner.corrects_ == [None, "F"]
    before = (learner.X_.copy(), learner.y_, learner.corrects_, learner.policy_version_)
    with pytest.raises(ValueError, match="source must be 'cd', got 'ce'"):
        learner.demonstrate([1.0, 0.0], "L", "ce", corrects="F")
    with pytest.raises(ValueError, match="corrects 'B' is not one of the allowed actions"):
        learner.demonstrate([1.0, 0.0], "L", "cd", corrects="B")
    np.testing.assert_array_equal(learner.X_, before[0])
    assert (learner.y_, learner.corrects_, learner.policy_version_) == before[1:]


def test_same_seed_same_records():
    a = run(CBALearner(ConfidencePolicy(random_state=3), BandTeacher(5), random_state=3), 6)
    b = run(CBALearner(ConfidencePolicy(random_state=3), BandTeacher(5), random_state=3), 6)
    assert [(r.action, r.source, r.label) for r in a.records_] == [
        (r.action, r.source, r.label) for r in b.records_
    ]


def test_unknown_action_is_refused_and_nothing_is_lost():
    learner = CBALearner(ConfidencePolicy(), actions=["F", "L", "R"])
    learner.demonstrate([0.0, 0.0], "F")
    before = (learner.X_.copy(), learner.y_, learner.policy_version_)
    with pytest.raises(ValueError, match="'B' is not one of the allowed actions"):
        learner.demonstrate([1.0, 0.0], "B", "cd")
    with pytest.raises(ValueError, match="3 coordinates"):
        learner.demonstrate([1.0, 0.0, 2.0], "F")
    with pytest.raises(ValueError, match="NaN"):
        learner.demonstrate([np.nan, 0.0], "F")
    with pytest.raises(ValueError, match="autonomous"):
        learner.demonstrate([1.0, 0.0], "F", "autonomous")
    np.testing.assert_array_equal(learner.X_, before[0])
    assert learner.y_ == before[1] and learner.policy_version_ == before[2]

    class Wrong(BandTeacher):
        def demonstrate(self, state):
            return "Backwards"

    bad = CBALearner(ConfidencePolicy(), Wrong(), actions=["F", "L", "R"])
    with pytest.raises(ValueError, match="teacher's demonstration"):
        bad.step([0.0, 0.0])
    assert bad.n_demonstrations == 0 and bad.records_ == []


def test_bad_arguments():
    with pytest.raises(TypeError, match="teacher"):
        CBALearner(teacher=object())
    with pytest.raises(TypeError, match="ConfidencePolicy"):
        CBALearner(policy="gmm")
    with pytest.raises(ValueError, match="needs a teacher"):
        CBALearner().step([0.0, 0.0])
    learner = CBALearner()
    with pytest.raises(ValueError, match="X must have shape"):
        learner.add_demonstrations([[0.0, 0.0]], ["F", "L"])
    learner.add_demonstrations([[0.0, 0.0], [1.0, 0.0]], ["F", "L"])
    assert learner.policy_version_ == 1 and learner.n_demonstrations == 2


def test_counts_include_demonstrations_given_directly() -> None:
    learner = CBALearner(ConfidencePolicy(random_state=0))
    learner.demonstrate([0.0, 0.0], "F")
    learner.demonstrate([1.0, 0.0], "L", Source.CD)
    learner.add_demonstrations([[2.0, 1.0], [3.0, 1.0]], ["F", "L"])
    assert learner.counts() == {"ce": 3, "cd": 1, "autonomous": 0, "total": 4}


def test_knn_classifier_from_the_readme_learns_from_the_first_demonstrations() -> None:
    from sklearn.neighbors import KNeighborsClassifier

    learner = CBALearner(ConfidencePolicy(classifier=KNeighborsClassifier(15), random_state=0))
    for i, a in enumerate(["F", "L", "L"]):
        learner.demonstrate([float(i), 0.0], a)  # crashed at the second: n_neighbors > n_samples
    assert learner.decide([1.2, 0.0]).action == "L"
    assert learner.policy_.classifier_.estimator_.n_neighbors == 3


def test_a_run_that_keeps_asking_logs_a_warning_once(caplog) -> None:
    import logging

    class Stubborn:
        """Demonstrates a different action at every state: the policy never becomes confident."""

        def __init__(self) -> None:
            self.n = 0

        def demonstrate(self, state):
            self.n += 1
            return "LR"[self.n % 2]

        def correct(self, state, action):
            return None

    learner = CBALearner(ConfidencePolicy(options=None, random_state=0), teacher=Stubborn())
    with caplog.at_level(logging.WARNING, logger="choicelfd.learner"):
        for i in range(230):
            learner.step([float(i) ** 2, 0.0])  # each farther from the rest: novel, asks
    asked = [r for r in caplog.records if "asked the teacher" in r.getMessage()]
    assert len(asked) == 1


def test_a_seeded_learner_seeds_a_policy_that_has_no_seed_of_its_own() -> None:
    # An unseeded policy drew fresh entropy at every fit, so a seeded run did not repeat.
    learners = [
        CBALearner(ConfidencePolicy(options=None), BandTeacher(5), random_state=3) for _ in range(2)
    ]
    a, b = (run(learner, 6) for learner in learners)
    assert a.policy_.random_state == 3
    assert [(r.action, r.source, r.confidence) for r in a.records_] == [
        (r.action, r.source, r.confidence) for r in b.records_
    ]
    own = run(CBALearner(ConfidencePolicy(random_state=7), BandTeacher(5), random_state=3), 2)
    assert own.policy_.random_state == 7


def test_reset_starts_a_new_trial_for_a_caller_that_only_demonstrates() -> None:
    """The teaching console executes actions itself and reports only demonstrations."""
    learner = CBALearner(ConfidencePolicy(random_state=0), actions=["F", "L"])
    learner.reset()
    assert learner.trial_ == 0  # nothing happened in trial 0: it is still trial 0
    learner.demonstrate([0.0, 0.0], "F")
    learner.reset()
    learner.demonstrate([1.0, 0.0], "L")
    learner.reset()
    learner.reset()
    assert learner.trials_ == [0, 1] and learner.trial_ == 2


def test_add_demonstrations_takes_trials_and_corrections() -> None:
    learner = CBALearner(ConfidencePolicy(random_state=0), actions=["F", "L"])
    X = [[0.0, 0.0], [0.1, 0.0], [1.0, 0.0], [1.1, 0.0]]
    learner.add_demonstrations(
        X, ["F", "F", "L", "L"], [3, 3, 5, 5], corrects=[None, None, "F", None]
    )
    assert learner.trials_ == [3, 3, 5, 5] and learner.trial_ == 6  # goes on after them
    assert learner.corrects_ == [None, None, "F", None]
    assert [s.value for s in learner.sources_] == ["ce", "ce", "cd", "ce"]
    assert (learner.n_ce_, learner.n_cd_) == (3, 1)
    assert learner.policy_.corrects_.tolist() == [-1, -1, 0, -1]
    for corrects, match in (
        (["F"], "corrects must have one entry per demonstration"),
        ([None, "Jump"], "corrects\\[1\\] 'Jump' is not one of the allowed actions"),
    ):
        with pytest.raises(ValueError, match=match):
            learner.add_demonstrations([[2.0, 0.0], [2.1, 0.0]], ["F", "L"], corrects=corrects)
        assert learner.n_demonstrations == 4 and learner.corrects_[-1] is None  # nothing stored
