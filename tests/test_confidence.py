from __future__ import annotations

import numpy as np

from choicelfd.confidence import (
    boundary_thresholds,
    compatibility_matrix,
    compatible,
    is_confident,
)

F, L, R = frozenset("F"), frozenset("L"), frozenset("R")
FL, LR = frozenset("FL"), frozenset("LR")


def test_compatibility_is_containment_either_way():
    assert compatible(F, F)
    assert compatible(F, FL) and compatible(FL, F)  # the paper's rule, both directions
    assert not compatible(F, L)
    assert not compatible(R, FL)
    assert not compatible(FL, LR)  # overlapping but neither contains the other
    m = compatibility_matrix([F, L, FL])
    assert m.tolist() == [[True, False, True], [False, True, True], [True, True, True]]


def test_threshold_is_mean_confidence_of_misclassified_points():
    conf = np.array([0.9, 0.6, 0.7, 0.55, 0.8, 0.95])
    bnd = np.array([0, 0, 0, 1, 1, 2])
    wrong = np.array([False, True, True, True, False, False])
    tau = boundary_thresholds(conf, bnd, wrong, n_boundaries=4)
    np.testing.assert_allclose(tau, [0.65, 0.55, 0.0, 0.0])  # 0 where nothing misclassified


def test_autonomy_is_strictly_above_threshold():
    tau = np.array([0.65, 0.0])
    ok = is_confident([0.65, 0.66, 0.01], [0, 0, 1], tau)
    assert ok.tolist() == [False, True, True]
