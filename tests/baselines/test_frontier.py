"""The frontier sweep: its files, the same numbers whatever the number of workers."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from choicelfd.baselines import evaluate_deployed, make_method, teach
from choicelfd.baselines.frontier import SWEEPS, run_frontier, sweep_options
from choicelfd.tasks import obstacle_task

pytest.importorskip("mapie")

SMALL = {"methods": "conformal,thrifty,ce", "seeds": [0], "episodes": 2, "eval_episodes": 2}


def test_the_sweep_writes_its_files_and_does_not_depend_on_jobs(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from choicelfd.baselines.command import add_benchmark

    one = run_frontier(out_dir=tmp_path / "one", jobs=1, plots=False, **SMALL)  # type: ignore[arg-type]
    parser = argparse.ArgumentParser()
    runner = add_benchmark(parser.add_subparsers())
    args = parser.parse_args(
        ["benchmark", "--frontier", "--methods", "conformal,thrifty,ce", "--seeds", "0",
         "--episodes", "2", "--eval-episodes", "2", "--jobs", "2", "--no-progress",
         "--out", str(tmp_path / "two")]
    )  # fmt: skip
    assert runner(args) == 0
    two = json.loads((tmp_path / "two" / "frontier.json").read_text())
    assert two == json.loads(json.dumps(one))
    assert (tmp_path / "two" / "frontier-obstacle.png").stat().st_size > 0
    assert "conformal alpha=0.05" in capsys.readouterr().out

    rows = list(csv.DictReader((tmp_path / "one" / "frontier.csv").open()))
    methods = {m: SWEEPS[m] for m in ("conformal", "thrifty", "ce")}
    assert [(r["method"], float(r["value"])) for r in rows] == [
        (m, v) for m, (_, values) in methods.items() for v in values
    ]
    for m, entry in one["domains"]["obstacle"]["methods"].items():
        assert entry["parameter"] == SWEEPS[m][0]
        for point in entry["points"]:
            (run,) = point["runs"]
            assert point["labels"] == run["labels"] >= run["requests"] + run["corrections"]
            judged = run["deployed_judged"]
            assert run["deployed_autonomous"] >= judged
            if judged:
                assert point["wrong_rate"] == run["deployed_wrong"] / judged


def test_bad_input_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    (tmp_path / "frontier.json").write_text("kept")
    for kw, msg in [
        ({"methods": "conformal,bc"}, "unknown methods"),
        ({"domains": "mars"}, "unknown domains"),
        ({"seeds": [0, 0]}, "twice"),
        ({"sweeps": {"conformal": ("alpha", (0.1, 2.0))}}, "alpha"),
        ({"sweeps": {"ce": ("policy__no_such_parameter", (1.0,))}}, "no_such_parameter"),
    ]:
        with pytest.raises(ValueError, match=msg):
            run_frontier(out_dir=tmp_path, **{**SMALL, "methods": None, **kw})  # type: ignore[arg-type]
    assert (tmp_path / "frontier.json").read_text() == "kept"


def test_a_policy_parameter_reaches_confident_executions_policy() -> None:
    assert sweep_options("policy__distance_multiplier", 0.5) == {
        "policy_params": {"distance_multiplier": 0.5}
    }
    task = obstacle_task()
    method = make_method("ce-opt", **sweep_options("policy__distance_multiplier", 0.5))
    run = teach(task, method, episodes=1, seed=0)
    assert run.policy.distance_multiplier == 0.5


def test_a_gateless_policy_acts_alone_and_the_oracle_judges_every_step() -> None:
    task = obstacle_task()
    method = make_method("bc")
    teach(task, method, episodes=2, seed=0)
    d = evaluate_deployed(method, task, 0, 3)
    assert d["autonomous"] == d["judged"] == d["steps"] > 0
    assert d["wrong_rate"] == d["wrong"] / d["steps"]
    assert len(d["successes"]) == 3 and not np.isnan(d["wrong_rate"])
