"""Shared fixtures: a seeded generator and synthetic demonstration sets."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

if os.environ.get("PYTEST_XDIST_WORKER"):
    # One BLAS thread per worker process (``make test`` also sets it for the servers the tests
    # start): two workers on two cores, not two workers of two busy threads each.
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _joblib_round_trip(obj: object) -> object:
    import io

    import joblib

    buf = io.BytesIO()
    joblib.dump(obj, buf)
    buf.seek(0)
    return joblib.load(buf)


@pytest.fixture(params=["pickle", "deepcopy", "joblib"])
def round_trip(request: pytest.FixtureRequest):
    """Save and load an object through pickle, copy.deepcopy or joblib."""
    import copy
    import pickle

    return {
        "pickle": lambda obj: pickle.loads(pickle.dumps(obj)),
        "deepcopy": copy.deepcopy,
        "joblib": _joblib_round_trip,
    }[request.param]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20081)


# The straightforward twins of the acceleration wing (tests/twins.py), importable from every test.
sys.path.insert(0, str(Path(__file__).resolve().parent))
