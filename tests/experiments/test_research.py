"""The option-class study: its methods, its rows and the frontier plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from choicelfd.experiments.research import (
    CONFIRM_SEEDS,
    DEV_SEEDS,
    FIDELITY_KEYS,
    FRESH_SEEDS,
    METHODS,
    MethodResult,
    aggregate,
    load_rows,
    markdown,
    plot_fidelity,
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
    # the held-out trials ran (Table1Config's default): every row carries both arms' fidelity
    for r in json.loads(path.read_text()):
        for k in ("invalid", "heldout_wrong", "heldout_wrong_tolerated", "recall"):
            assert 0.0 <= r[f"ce_{k}"] <= 1.0 and 0.0 <= r[f"opt_{k}"] <= 1.0, k
        # a lenient teacher tolerates what is valid: more wrong by the strict count
        assert r["opt_heldout_wrong_tolerated"] <= r["opt_heldout_wrong"]
    png = plot_fidelity({"seed 0": rows}, tmp_path / "fidelity.png")
    assert png.stat().st_size > 10_000


def test_the_library_method_is_the_library_default() -> None:
    """'library' is ``reproduce --method library``: every default part but the commitment."""
    policy = Table1Config(policy_params=METHODS["library"]).policy("CE-Opt", 0)
    defaults = ConfidencePolicy().get_params(deep=False)
    for name in ("options", "choice", "novel", "classifier", "scale", "novelty_quantile"):
        assert repr(getattr(policy, name)) == repr(defaults[name]), name
    # each variant changes one part (the finder or the thresholds), and nothing else
    variants = {m: dict(p) for m, p in METHODS.items() if m.startswith("library, ")}
    assert variants
    base = dict(METHODS["library"])
    for m, parts in variants.items():
        changed = {k for k in parts if repr(parts[k]) != repr(base[k])}
        assert changed in ({"options"}, {"thresholds"}), m


def _row(method: str, seed: int, n: int, precision: float | None) -> MethodResult:
    fidelity = {"precision_tolerated": {"mean": precision}} if precision is not None else {}
    arm = {
        "n": n,
        "complete_rate": 1.0,
        "behavioural_complete_rate": 1.0,
        "total": {"mean": 20.0},
        "closed_loop_success": {"mean": 1.0},
        "final_wrong": {"mean": 0.0},
        "misclassified": 0.0,
        "options": {},
        "fidelity": fidelity,
    }
    return MethodResult(method, seed, "lenient", {"CE": arm, "CE-Opt": arm})


def test_fidelity_is_averaged_over_the_rows_that_have_it(tmp_path: Path) -> None:
    # seed 1 weighs 3 orders, seed 2 one; seed 3 offered no choice (precision undefined)
    results = [_row("m", 1, 3, 1.0), _row("m", 2, 1, 0.6), _row("m", 3, 4, None)]
    (row,) = aggregate(results)
    assert row["opt_precision_tolerated"] == pytest.approx(0.9)
    assert row["opt_recall"] is None  # no row measured it
    assert "0.90" in markdown([row]) and "recall (CE-Opt)" in markdown([row])
    # rows written before the study measured fidelity still load, and print without it
    raw = [r.row() for r in results]
    for r in raw:
        for k in FIDELITY_KEYS:
            del r[f"ce_{k}"], r[f"opt_{k}"]
    (tmp_path / "old.json").write_text(json.dumps(raw))
    (old,) = load_rows(tmp_path / "old.json")
    assert old["opt_precision_tolerated"] is None
    assert "recall" not in markdown([old])


def test_unknown_method_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="no such method"):
        run_study(["no such method"], [0], evaluations=1)


def test_whole_library_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every demonstration of a small library, each method's CE-Opt policy judged held out."""
    from functools import partial

    from choicelfd.experiments import research

    monkeypatch.setattr(research, "Table1Config", partial(Table1Config, trials=6))
    rows = research.run_whole_library(["literal", "library"], [1], heldout_episodes=2)
    assert [r["method"] for r in rows] == ["literal", "library"]
    lib = Table1Config(seed=1, trials=6).record()
    for r in rows:
        assert r["n"] == lib.n_steps and r["seed"] == 1 and r["inconsistency"] == 1.0
        assert r["option_share"] == pytest.approx(sum(r["options"].values()) / r["n"])
        assert r["steps"] > 0 and 0.0 <= r["invalid_offer_share"] <= 1.0
    text = research.whole_library_markdown(rows)
    assert text.count("\n") == 3 and "| library | 1 | 1 |" in text
    with pytest.raises(ValueError, match="heldout_episodes must be a positive int"):
        research.run_whole_library(["literal"], [1], heldout_episodes=0)
    with pytest.raises(ValueError, match="'nope' is unknown"):
        research.run_whole_library(["nope"], [1])
