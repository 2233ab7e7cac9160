"""The Fig. 5-like library figure."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest

from choicelfd.plotting import plot_library
from choicelfd.teachers import record_library

matplotlib.use("Agg")


def test_plot_library_draws_points_and_regions(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    lib = record_library(n_trials=20, seed=0)
    ax = plot_library(lib)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(lab.startswith("F (") for lab in labels)
    assert any(lab.startswith("O-FLR") for lab in labels)
    assert sum(len(c.get_offsets()) for c in ax.collections) == lib.n_steps
    ax.figure.savefig(tmp_path / "fig5.png")
    assert (tmp_path / "fig5.png").stat().st_size > 1000
    _fig, existing = plt.subplots()
    assert plot_library(lib, ax=existing, true_states=True, regions=False) is existing
    plt.close("all")


def test_plot_library_bad_input() -> None:
    with pytest.raises(TypeError, match="TrialLibrary"):
        plot_library([1, 2, 3])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="min_region_points"):
        plot_library(record_library(1, seed=0), min_region_points=1)
