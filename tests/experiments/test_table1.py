"""The Table I reproduction end to end: the command, its JSON, its figures, its backends."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from choicelfd.cli import main
from choicelfd.envs import Action
from choicelfd.experiments import (
    Table1Config,
    is_oscillation,
    paired_tests,
    run_closed_loop,
    run_sweep,
    run_table1,
)
from choicelfd.experiments.sweep import SWEEP_COLUMNS, write_csv
from choicelfd.experiments.table1 import FIDELITY
from choicelfd.policy import ConfidencePolicy
from choicelfd.presets import LIBRARY_PARTS

SMALL = Table1Config(seed=3, evaluations=2, trials=4, closed_loop_episodes=2)

COUNT_KEYS = ("total", "ce", "cd", "or")
ARM_KEYS = {
    "complete_rate",
    "behavioural_complete_rate",
    "total",
    "ce",
    "cd",
    "or",
    "final_autonomy",
    "final_wrong",
    "closed_loop_success",
}


@pytest.mark.slow
def test_reproduce_command_writes_a_consistent_table(tmp_path: Path, capsys) -> None:
    out = tmp_path / "results"
    status = main(
        [
            "reproduce",
            "--evaluations", "3",
            "--trials", "6",
            "--jobs", "1",
            "--closed-loop-episodes", "2",
            "--out", str(out),
            "--no-progress",
        ]
    )  # fmt: skip
    assert status == 0
    printed = capsys.readouterr().out
    assert "| CE | paper | 20%" in printed and "| CE-Opt | ours |" in printed

    doc = json.loads((out / "table1.json").read_text())
    assert set(doc) == {"method", "method_description", "config", "paper", "arms"} | {
        "evaluations",
        "tests",
    }
    assert doc["method"] == "paper"
    assert doc["config"]["evaluations"] == 3 and doc["config"]["trials"] == 6
    assert doc["paper"]["CE-Opt"]["complete_rate"] == pytest.approx(0.9)
    for arm in ("CE", "CE-Opt"):
        summary = doc["arms"][arm]
        assert set(summary) >= ARM_KEYS
        assert 0.0 <= summary["complete_rate"] <= 1.0
        for key in ARM_KEYS - {"complete_rate", "behavioural_complete_rate"}:
            assert set(summary[key]) == {"mean", "std"}

    rows = doc["evaluations"]
    assert len(rows) == 2 * 3
    for row in rows:
        for key in COUNT_KEYS:
            assert isinstance(row[key], int) and row[key] >= 0
        assert row["total"] == row["ce"] + row["cd"]
        assert row["or"] <= row["total"]
        assert sorted(row["order"]) == list(range(6))
        assert isinstance(row["complete"], bool)
        assert 0.0 <= row["final_wrong"] <= 1.0
    by_eval: dict[int, dict[str, dict]] = {}
    for row in rows:
        by_eval.setdefault(row["evaluation"], {})[row["arm"]] = row
    for pair in by_eval.values():  # a paired design: the same orders for both arms
        assert pair["CE"]["order"] == pair["CE-Opt"]["order"]
        assert pair["CE"]["order_seed"] == pair["CE-Opt"]["order_seed"]
    assert len({tuple(p["CE"]["order"]) for p in by_eval.values()}) > 1
    # the means in "arms" are those of the rows
    ce_totals = [r["total"] for r in rows if r["arm"] == "CE"]
    assert doc["arms"]["CE"]["total"]["mean"] == pytest.approx(np.mean(ce_totals))
    for name in ("complete", "total", "or"):
        assert 0.0 <= doc["tests"][name]["p_value"] <= 1.0

    assert (out / "table1.md").read_text().splitlines()[2].startswith("| arm | source |")
    for name in (
        "fig3_policy_maps.png",
        "fig4_option_map.png",
        "fig5_library.png",
        "fig6_option_maps.png",
        "learning_curves.png",
    ):
        assert (out / name).stat().st_size > 10_000, name


def _rows(result) -> list[dict]:
    return [e.row() for e in result.evaluations]


@pytest.mark.slow
def test_same_seed_same_numbers_locally_in_processes_and_on_dask() -> None:
    distributed = pytest.importorskip("distributed")
    library = SMALL.record()
    local = run_table1(SMALL, library=library, jobs=1, progress=False)
    pooled = run_table1(SMALL, library=library, jobs=2, progress=False)
    assert _rows(pooled) == _rows(local)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        remote = run_table1(
            SMALL,
            library=library,
            backend="dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert _rows(remote) == _rows(local)


def test_another_seed_gives_other_orders() -> None:
    a = run_table1(replace(SMALL, evaluations=1, closed_loop_episodes=0), arms=("CE",))
    b = run_table1(replace(SMALL, seed=4, evaluations=1, closed_loop_episodes=0), arms=("CE",))
    assert a.evaluations[0].order_seed != b.evaluations[0].order_seed
    assert a.evaluations[0].closed_loop_success is None


def test_oscillation_is_reversing_a_committed_sidestep() -> None:
    F, L, R = Action.F, Action.L, Action.R
    assert not is_oscillation([F, F, L, L, F, L, F])
    assert not is_oscillation([F, F, F])
    assert is_oscillation([F, R, F, F, L])
    assert is_oscillation([L, R])


def test_closed_loop_counts_a_policy_that_walks_into_the_post() -> None:
    X = np.column_stack([np.linspace(-300, 1700, 40), np.zeros(40)])
    forward_only = ConfidencePolicy(options=None, random_state=0).fit(X, [Action.F] * 40)
    res = run_closed_loop(forward_only, episodes=3, seed=1)
    assert res.episodes == 3 and res.successes == 0
    assert res.collisions == 3 and res.success_rate == 0.0


def test_paired_tests_read_the_discordant_pairs() -> None:
    res = run_table1(replace(SMALL, evaluations=2, closed_loop_episodes=0))
    tests = paired_tests(res.evaluations)
    complete = [e.complete for e in res.evaluations]
    if not any(complete):
        assert tests["complete"]["p_value"] == 1.0
    assert tests["total"]["n_pairs"] == 2


def test_bad_configuration_is_refused_with_its_name() -> None:
    with pytest.raises(ValueError, match="evaluations"):
        Table1Config(evaluations=0)
    with pytest.raises(ValueError, match="strictness"):
        Table1Config(strictness="harsh")
    with pytest.raises(ValueError, match="option_scale"):
        Table1Config(option_scale=-1.0)
    with pytest.raises(ValueError, match="backend"):
        run_table1(SMALL, backend="spark")
    with pytest.raises(ValueError, match="scheduler"):
        run_table1(SMALL, backend="dask")


def test_sweep_writes_one_row_per_point_and_arm(tmp_path: Path) -> None:
    base = replace(SMALL, evaluations=1, trials=3, closed_loop_episodes=1)
    rows = run_sweep(base, {"option_scale": (1.5, 3.0), "strictness": ("strict",)}, progress=False)
    assert [(r["parameter"], r["value"], r["arm"]) for r in rows] == [
        ("option_scale", 1.5, "CE"),
        ("option_scale", 1.5, "CE-Opt"),
        ("option_scale", 3.0, "CE"),
        ("option_scale", 3.0, "CE-Opt"),
        ("strictness", "strict", "CE"),
        ("strictness", "strict", "CE-Opt"),
    ]
    path = write_csv(rows, tmp_path / "sweep.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header) == SWEEP_COLUMNS
    with pytest.raises(ValueError, match="not a sweepable"):
        run_sweep(base, {"colour": (1,)})


def test_reproduce_method_flags_name_the_policy_parts() -> None:
    import argparse

    from choicelfd import (
        Algorithm1Options,
        ClassifierAction,
        ClassShares,
        InseparableOptions,
        LocalPosterior,
        paper_policy,
    )
    from choicelfd.experiments.commands import _policy_params

    def ns(**kw: object) -> argparse.Namespace:
        base = {"method": "paper", "option_members": None, "option_weights": None}
        base |= {"option_split": None, "novel_action": None}
        return argparse.Namespace(**(base | kw))

    def policy(**kw: object) -> ConfidencePolicy:
        config = Table1Config(policy_params=_policy_params(ns(**kw)))
        return config.policy("CE-Opt", 0)

    assert _policy_params(ns()) == ()  # Table1Config's own: the paper's method
    lib = dict(_policy_params(ns(method="library")))
    defaults = ConfidencePolicy().get_params(deep=False)
    assert {k: repr(v) for k, v in lib.items()} == {k: repr(defaults[k]) for k in lib}
    assert set(lib) == set(LIBRARY_PARTS)
    assert isinstance(policy(method="library", novel_action="classifier").novel, ClassifierAction)
    local = policy(option_weights="local", option_split="no")
    assert isinstance(local.choice, LocalPosterior) and isinstance(local.options, Algorithm1Options)
    insep = policy(option_members="inseparable")
    assert isinstance(insep.options, InseparableOptions) and insep.options.split is False
    assert policy(method="library", option_split="no").options.split is False
    assert policy(method="library", option_members="inseparable").options.split is True
    conflict = policy(option_members="conflict", option_weights="class")
    assert conflict.options.members == "conflict" and isinstance(conflict.choice, ClassShares)
    # The paper's run is the paper's preset, whatever the library's defaults are.
    paper = Table1Config().policy("CE-Opt", 0)
    want = paper_policy(commitment__actions=paper.commitment.actions, random_state=0)
    assert repr(paper) == repr(want)
    assert Table1Config().policy("CE", 0).options is None


def test_final_policies_are_judged_on_heldout_trials() -> None:
    from dataclasses import replace

    library = SMALL.record()
    judged = run_table1(replace(SMALL, heldout_episodes=3), library=library, progress=False)
    skipped = run_table1(replace(SMALL, heldout_episodes=0), library=library, progress=False)
    for e in judged.evaluations:
        assert set(e.fidelity) == set(FIDELITY)
        assert all(v is None or 0.0 <= v <= 1.0 for v in e.fidelity.values())
    # a plain CE policy never offers a choice: precision undefined, recall 0
    assert all(e.fidelity["recall"] == 0.0 for e in judged.arm("CE"))
    assert "precision vs tolerated" in judged.fidelity_markdown()
    assert skipped.fidelity_markdown() == "" and not skipped.evaluations[0].fidelity
    # judging changes nothing else
    strip = [{k: v for k, v in e.row().items() if k != "fidelity"} for e in judged.evaluations]
    assert strip == [
        {k: v for k, v in e.row().items() if k != "fidelity"} for e in skipped.evaluations
    ]
