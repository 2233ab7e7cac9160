"""The CE / CE-Opt comparison on a third-party domain: figures, report and figure files."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("minigrid")

from choicelfd.experiments.domains import (
    compare_on_task,
    default_arms,
    domain_task,
    load_runs,
    plot_choice_map,
    write_report,
)


def test_compare_writes_a_paired_report(tmp_path):
    task = domain_task("minigrid")
    arms = default_arms(task, forest=False)
    progress = tmp_path / "runs.jsonl"
    result = compare_on_task(
        task,
        seeds=[0],
        episodes=3,
        arms=arms,
        alone_episodes=2,
        heldout_episodes=1,
        progress=progress,
    )
    assert set(result["arms"]) == {"CE", "CE-Opt"}
    assert result["teacher_success"] == 1.0
    for entry in result["arms"].values():
        (run,) = entry["runs"]
        assert run["demonstrations"] == sum(run["demonstrations_per_episode"]) > 0
        assert 0.0 <= run["tail_request_share"] <= 1.0
        assert 0.0 <= run["success_alone"] <= 1.0
    assert result["arms"]["CE"]["summary"]["option_share"] == 0.0
    rebuilt = load_runs(progress, result)
    for key in ("demonstrations", "success_alone", "tail_request_share", "option_share"):
        assert rebuilt["arms"]["CE-Opt"]["summary"][key] == result["arms"]["CE-Opt"]["summary"][key]
    js, md = write_report(result, tmp_path)
    assert json.loads(js.read_text())["task"] == "minigrid"
    assert "| CE-Opt |" in md.read_text()


def test_choice_map_is_drawn(tmp_path):
    pytest.importorskip("matplotlib")
    from choicelfd.tasks import run_cba

    task = domain_task("minigrid")
    policy = run_cba(task, default_arms(task, forest=False)["CE-Opt"], episodes=2, seed=0).policy
    path = plot_choice_map(task, policy, tmp_path / "map.png")
    assert path.stat().st_size > 1000


def test_unknown_domain():
    with pytest.raises(ValueError, match="unknown domain"):
        domain_task("atari")
