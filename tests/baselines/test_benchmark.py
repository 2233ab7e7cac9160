"""The benchmark: same seeds, same table, whatever the number of workers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from choicelfd.baselines import run_benchmark
from choicelfd.baselines.benchmark import _paired_tests

SMALL = {"methods": "bc,ce-opt", "seeds": [0, 1], "episodes": 2, "eval_episodes": 2}


def test_same_seeds_same_table_whatever_jobs(tmp_path: Path) -> None:
    one = run_benchmark(out_dir=tmp_path / "one", jobs=1, plots=False, **SMALL)
    two = run_benchmark(out_dir=tmp_path / "two", jobs=2, plots=True, **SMALL)
    assert json.dumps(one) == json.dumps(two)
    assert (tmp_path / "one" / "benchmark.json").read_text() == (
        tmp_path / "two" / "benchmark.json"
    ).read_text()
    assert (tmp_path / "two" / "benchmark-obstacle.png").stat().st_size > 0
    md = (tmp_path / "one" / "benchmark.md").read_text()
    assert "| bc |" in md and "| ce-opt |" in md
    dom = one["domains"]["obstacle"]
    bc = dom["methods"]["bc"]["runs"]
    assert all(r["labels"] == r["steps"] for r in bc)  # cloning labels every step
    assert dom["tests"]["bc"]["pairs"] == 2


def test_bad_input_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    (tmp_path / "benchmark.json").write_text("kept")
    for kw, msg in [
        ({"domains": "obstacle,mars"}, "unknown domains"),
        ({"methods": "bc,dagger3"}, "unknown methods"),
        ({"seeds": []}, "seeds"),
        ({"episodes": 0}, "episodes"),
        ({"checkpoints": [0]}, "checkpoints"),
        ({"method_options": {"thrifty": {"target_rate": 2.0}}, "methods": "thrifty"}, "target"),
    ]:
        with pytest.raises(ValueError, match=msg):
            run_benchmark(out_dir=tmp_path, **{**SMALL, **kw})  # type: ignore[arg-type]
    assert (tmp_path / "benchmark.json").read_text() == "kept"


def _run(seed: int, labels: int, reach: int | None, successes: list[bool]) -> dict:
    return {
        "seed": seed,
        "labels": labels,
        "reached": reach is not None,
        "labels_to_reach": reach,
        "stayed": reach is not None,
        "labels_to_stay": reach,
        "successes": successes,
    }


def test_paired_tests_count_wins_and_discordant_pairs() -> None:
    ref = [_run(s, 10, 5, [True, True]) for s in range(6)]
    other = [_run(s, 50 + s, None if s < 3 else 20, [True, False]) for s in range(6)]
    t = _paired_tests(ref, other)
    assert t["pairs"] == 6
    assert t["reach_fewer_labels"] == {"reference": 6, "other": 0, "p": pytest.approx(0.03125)}
    assert t["stay_fewer_labels"]["reference"] == 6
    assert t["mcnemar"] == {"reference_only": 6, "other_only": 0}
    assert t["labels_wilcoxon_p"] == pytest.approx(0.03125)
    assert t["mcnemar_exact_p"] == pytest.approx(0.03125)


def test_the_command_runs_a_small_benchmark(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    import argparse

    from choicelfd.baselines.command import add_benchmark

    parser = argparse.ArgumentParser()
    runner = add_benchmark(parser.add_subparsers())
    args = parser.parse_args(
        ["benchmark", "--methods", "bc,ce-single", "--seeds", "3", "--episodes", "1",
         "--eval-episodes", "1", "--threshold", "0.8", "--no-plots", "--out", str(tmp_path)]
    )  # fmt: skip
    assert args.seeds == [3]
    assert runner(args) == 0
    table = json.loads((tmp_path / "benchmark.json").read_text())
    assert table["config"]["method_options"] == {"ce-single": {"threshold": 0.8}}
    assert "| ce-single |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        parser.parse_args(["benchmark", "--seeds", "a,b"])


def test_a_run_that_never_reached_wins_no_sign_test() -> None:
    # the other method gave 8 labels and never reached the goal: it needed more than 8, which
    # says nothing against a reference that needed 10; it loses to one that needed 5
    ref = [_run(0, 20, 10, [True]), _run(1, 20, 5, [True]), _run(2, 20, None, [False])]
    other = [_run(s, 8, None, [False]) for s in range(3)]
    t = _paired_tests(ref, other)
    assert t["reach_fewer_labels"]["reference"] == 1
    assert t["reach_fewer_labels"]["other"] == 0


def test_retabulate_rebuilds_the_tables_from_the_runs(tmp_path: Path) -> None:
    from choicelfd.baselines.benchmark import retabulate

    table = run_benchmark(out_dir=tmp_path / "run", jobs=1, plots=False, **SMALL)
    again = retabulate(tmp_path / "run" / "benchmark.json", tmp_path / "again")
    assert json.dumps(again) == json.dumps(table)
    assert (tmp_path / "again" / "benchmark.md").read_text() == (
        tmp_path / "run" / "benchmark.md"
    ).read_text()
