"""Step records of the learning loop: value equality, read-only state, pickle/deepcopy/joblib."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from choicelfd import CBALearner, ConfidencePolicy
from choicelfd.data import Source, StepRecord
from choicelfd.envs import Action
from choicelfd.teachers import ReplayTeacher, record_library


def _record(**changes: Any) -> StepRecord:
    state = np.array([812.5, -3.25])
    state.setflags(write=False)
    fields: dict[str, Any] = {
        "index": 3,
        "trial": 1,
        "state": state,
        "action": Action.L,
        "source": Source.CD,
        "policy_action": Action.F,
        "confidence": 0.75,
        "threshold": 0.5,
        "choices": frozenset({Action.F}),
        "label": "F",
        "reason": "confident",
        "policy_version": 2,
    }
    return StepRecord(**{**fields, **changes})


@pytest.fixture(scope="module")
def fitted_records() -> list[StepRecord]:
    # the records of a learner that replayed two recorded trials (CE and CD steps alike)
    lib = record_library(2, seed=0)
    learner = CBALearner(ConfidencePolicy(random_state=0), random_state=0)
    for trial in lib:
        learner.teacher = ReplayTeacher(trial)
        for step in trial.steps:
            learner.step(np.array(step.state))
        learner.reset()
    return list(learner.records_)


def test_records_compare_by_value() -> None:
    assert _record() == _record()
    assert _record() != _record(state=np.array([812.5, -3.0]))
    assert _record() != _record(source=Source.CE)
    with pytest.raises(TypeError, match="unhashable"):
        hash(_record())


def test_records_round_trip(round_trip: Any, fitted_records: list[StepRecord]) -> None:
    records = [_record(), *fitted_records]
    assert {r.source for r in fitted_records} >= {Source.CE}
    again = round_trip(records)
    assert again == records
    for a, b in zip(again, records, strict=True):
        assert a.source is b.source and a.demonstrated == b.demonstrated
        assert not a.state.flags.writeable  # still a read-only copy
        assert a.state is not b.state
