"""The stated risk against the measured one, on held-out teacher trials."""

from __future__ import annotations

import json

from choicelfd.experiments.calibration import (
    calibration_markdown,
    rows_from_json,
    rows_to_json,
    run_calibration,
    write_calibration,
)


def test_the_stated_risk_holds_and_a_larger_one_acts_alone_more() -> None:
    rows = run_calibration(
        "obstacle", (3,), risks=(0.05, 0.2), first=(3,), trials=12, heldout_episodes=6
    )
    assert {(r.trials, r.risk) for r in rows} == {(3, 0.05), (3, 0.2), (12, 0.05), (12, 0.2)}
    for r in rows:
        assert r.holds, r
        assert 0 <= r.wrong <= r.alone <= r.steps
    for n in (3, 12):
        low, high = (next(r for r in rows if r.trials == n and r.risk == k) for k in (0.05, 0.2))
        assert high.alone >= low.alone
    assert rows_from_json(json.loads(json.dumps(rows_to_json(rows)))) == rows
    assert calibration_markdown(rows).count("\n") == len(rows) + 2


def test_reproduce_writes_the_calibration_files(tmp_path) -> None:
    paths = write_calibration(
        tmp_path, seeds=(4,), figure=True, risks=(0.1,), first=(), trials=6, heldout_episodes=3
    )
    assert {p.name for p in paths} == {"calibration.json", "calibration.md", "calibration.png"}
    assert all(p.stat().st_size > 0 for p in paths)
