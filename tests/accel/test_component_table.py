"""The component table (choicelfd.accel.components) classifies as its einsum twin does.

Labels and boundaries equal, confidences and posteriors to 1e-9, one state or blocks of many,
with either kind of confidence.
"""

from __future__ import annotations

import numpy as np
import pytest

from choicelfd import GMMClassifier
from choicelfd.datasets import make_random_band
from twins import classify_block


@pytest.fixture(scope="module")
def fitted() -> dict[str, GMMClassifier]:
    X, y, _ = make_random_band(150, 300, random_state=3)
    return {
        kind: GMMClassifier(random_state=0, confidence=kind).fit(X, y)
        for kind in ("posterior", "component")
    }


@pytest.mark.parametrize("kind", ["posterior", "component"])
def test_a_batch_over_several_blocks_is_the_twins(fitted, kind, rng):
    clf = fitted[kind]
    states = rng.uniform(-1, 11, size=(40_000, 2))  # more than one block of rows
    post, pred, conf, bnd = clf.classify_codes(states)
    want_post, want_pred, want_conf, want_bnd = classify_block(clf, states)
    np.testing.assert_array_equal(pred, want_pred)
    np.testing.assert_array_equal(bnd, want_bnd)
    np.testing.assert_allclose(conf, want_conf, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(post, want_post, rtol=1e-9, atol=1e-12)
    labels, confidence, boundary = clf.classify(states)
    np.testing.assert_array_equal(labels, clf.classes_[want_pred])
    np.testing.assert_array_equal(confidence, conf)
    np.testing.assert_array_equal(boundary, bnd)


@pytest.mark.parametrize("kind", ["posterior", "component"])
def test_one_state_is_the_twins(fitted, kind, rng):
    clf = fitted[kind]
    for x in rng.uniform(-1, 11, size=(200, 2)):
        _, pred, conf, bnd = classify_block(clf, x[None, :])
        code, c, b = clf.classify_one(x)
        assert (code, b) == (int(pred[0]), int(bnd[0]))
        assert c == pytest.approx(float(conf[0]), rel=1e-9, abs=1e-12)
