"""The option-class study: its methods, its rows and the frontier plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from choicelfd.experiments.research import (
    CONFIRM_SEEDS,
    DEV_SEEDS,
    FRESH_SEEDS,
    METHODS,
    aggregate,
    load_rows,
    plot_frontier,
    run_study,
    save,
)
from choicelfd.experiments.table1 import Table1Config
from choicelfd.policy import ConfidencePolicy


def test_seed_sets_are_kept_apart() -> None:
    assert not set(DEV_SEEDS) & set(CONFIRM_SEEDS)
    assert not set(FRESH_SEEDS) & (set(DEV_SEEDS) | set(CONFIRM_SEEDS))


def test_the_split_method_is_the_library_default() -> None:
    """'split' names exactly what ConfidencePolicy() does, so the study reports the default."""
    policy = Table1Config(policy_params=METHODS["split"]).policy("CE-Opt", 0)
    defaults = ConfidencePolicy().get_params(deep=False)
    for name in ("options", "choice", "novel"):
        assert repr(getattr(policy, name)) == repr(defaults[name]), name
    assert type(policy.commitment) is type(defaults["commitment"])


def test_a_run_never_changes_a_method_object() -> None:
    before = {m: repr(p) for m, p in METHODS.items()}
    Table1Config(policy_params=METHODS["split"], option_scale=3.0).policy("CE-Opt", 0)
    assert {m: repr(p) for m, p in METHODS.items()} == before


def test_every_method_is_a_valid_configuration() -> None:
    for name, params in METHODS.items():
        Table1Config(policy_params=params)  # validates the policy parameters now
        assert name


@pytest.mark.slow
def test_study_rows_round_trip_and_plot(tmp_path: Path) -> None:
    results = run_study(["literal", "split"], [0], evaluations=1, closed_loop_episodes=2, jobs=1)
    assert [r.method for r in results] == ["literal", "split"]
    path = save(results, tmp_path / "rows.json")
    assert len(json.loads(path.read_text())) == 2
    rows = load_rows(path)
    assert rows == aggregate(results)
    png = plot_frontier({"seed 0": rows}, tmp_path / "frontier.png")
    assert png.stat().st_size > 10_000


def test_unknown_method_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="no such method"):
        run_study(["no such method"], [0], evaluations=1)
