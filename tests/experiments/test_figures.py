"""The policy maps: the oracle's outlines show where the task itself has choices."""

from __future__ import annotations

import numpy as np
import pytest

from choicelfd import ConfidencePolicy
from choicelfd.envs.domain import AVOID_FAR, AVOID_NEAR, SAFE_CLEARANCE
from choicelfd.teachers import record_library

plt = pytest.importorskip("matplotlib.pyplot")


def test_oracle_outlines_follow_the_valid_actions() -> None:
    from choicelfd.experiments.figures import plot_policy_map

    library = record_library(n_trials=4, seed=0)
    X = np.vstack([t.states for t in library])
    y = [a for t in library for a in t.actions.tolist()]
    policy = ConfidencePolicy(random_state=0).fit(X, y)
    fig, ax = plt.subplots()
    try:
        plot_policy_map(policy, ax, oracle=True)
        labels = ax.get_legend_handles_labels()[1] + [t.get_text() for t in ax.get_legend().texts]
        assert "valid F, L or R (before a sidestep)" in labels
        assert "valid L or R (before a sidestep)" in labels
        assert "valid F or the committed side" in labels
        # the first outline drawn is the avoidance band: AVOID_NEAR..AVOID_FAR ahead, inside
        # the safe clearance on both sides (to within a grid cell)
        band = ax.collections[0].get_paths()[0].vertices  # (y, x) in the plot's axes
        cell = 2000 / 160
        assert band[:, 1].min() == pytest.approx(AVOID_NEAR, abs=2 * cell)
        assert band[:, 1].max() == pytest.approx(AVOID_FAR, abs=2 * cell)
        assert np.abs(band[:, 0]).max() <= SAFE_CLEARANCE + 2 * cell
        fig2, ax2 = plt.subplots()
        plot_policy_map(policy, ax2)  # off by default: no outline, no legend entry
        assert not any("valid" in t.get_text() for t in ax2.get_legend().texts)
        plt.close(fig2)
    finally:
        plt.close(fig)
