"""The statistics of Table I: per-arm means and deviations, and the paired tests between arms."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from choicelfd.experiments._table1_config import ARMS, COUNTS, FIDELITY
from choicelfd.experiments._table1_replay import Evaluation

__all__ = ["paired_tests", "summarize"]

_MEASURES = ("final_autonomy", "final_wrong", "closed_loop_success")


def _measures(evaluations: Sequence[Evaluation]) -> tuple[str, ...]:
    """The measures of ``evaluations``: the closed loop's wrong actions where a task has them."""
    if any(e.closed_loop_wrong is not None for e in evaluations):
        return (*_MEASURES, "closed_loop_wrong")
    return _MEASURES


def _mean_std(values: Sequence[float]) -> dict[str, float]:
    arr = np.asarray(values, dtype=np.float64)
    if arr.size == 0:
        return {"mean": math.nan, "std": math.nan}
    std = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std}


def summarize(evaluations: Sequence[Evaluation]) -> dict[str, dict[str, Any]]:
    """Per arm: the completeness rates and the mean and sample standard deviation of each count."""
    arms: dict[str, dict[str, Any]] = {}
    for arm in ARMS:
        rows = [e for e in evaluations if e.arm == arm]
        if not rows:
            continue
        out: dict[str, Any] = {
            "n": len(rows),
            "complete_rate": float(np.mean([e.complete for e in rows])),
            "behavioural_complete_rate": float(np.mean([e.behavioural_complete for e in rows])),
        }
        for name in COUNTS:
            out[name] = _mean_std([getattr(e, "or_" if name == "or" else name) for e in rows])
        for name in _measures(rows):
            vals = [getattr(e, name) for e in rows if getattr(e, name) is not None]
            out[name] = _mean_std(vals)
        out["option_class_rate"] = float(np.mean([bool(e.option_classes) for e in rows]))
        if all(e.fidelity for e in rows):
            # None where a policy offered no choice at all (precision undefined): left out
            out["fidelity"] = {
                k: _mean_std([v for e in rows if (v := e.fidelity[k]) is not None])
                for k in FIDELITY
            }
        arms[arm] = out
    return arms


def _pairs(evaluations: Sequence[Evaluation]) -> list[tuple[Evaluation, Evaluation]]:
    by = {(e.arm, e.evaluation): e for e in evaluations}
    idx = sorted({e.evaluation for e in evaluations})
    return [(by["CE", i], by["CE-Opt", i]) for i in idx if ("CE", i) in by and ("CE-Opt", i) in by]


def _mcnemar(a: Sequence[bool], b: Sequence[bool]) -> dict[str, Any]:
    from scipy.stats import binomtest

    only_a = int(sum(x and not y for x, y in zip(a, b, strict=True)))
    only_b = int(sum(y and not x for x, y in zip(a, b, strict=True)))
    n = only_a + only_b
    p = 1.0 if n == 0 else float(binomtest(only_a, n, 0.5).pvalue)
    return {
        "test": "McNemar exact (two-sided binomial on the discordant pairs)",
        "ce_only": only_a,
        "ce_opt_only": only_b,
        "p_value": p,
    }


def _wilcoxon(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    from scipy.stats import wilcoxon

    diff = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    out: dict[str, Any] = {
        "test": "Wilcoxon signed-rank (two-sided, CE-Opt - CE)",
        "median_difference": float(np.median(diff)) if diff.size else math.nan,
    }
    if diff.size == 0 or np.all(diff == 0):
        out.update(statistic=None, p_value=1.0)
        return out
    res = wilcoxon(a, b)
    out.update(statistic=float(res.statistic), p_value=float(res.pvalue))
    return out


def paired_tests(evaluations: Sequence[Evaluation]) -> dict[str, dict[str, Any]]:
    """Paired tests of CE against CE-Opt on the same orders, one per column of the table."""
    pairs = _pairs(evaluations)
    ce = [p[0] for p in pairs]
    opt = [p[1] for p in pairs]
    tests: dict[str, dict[str, Any]] = {
        "complete": _mcnemar([e.complete for e in ce], [e.complete for e in opt]),
        "behavioural_complete": _mcnemar(
            [e.behavioural_complete for e in ce], [e.behavioural_complete for e in opt]
        ),
    }
    for name in (*COUNTS, *_measures(evaluations)):
        attr = "or_" if name == "or" else name
        pa = [(getattr(x, attr), getattr(y, attr)) for x, y in pairs]
        pa = [(x, y) for x, y in pa if x is not None and y is not None]
        tests[name] = _wilcoxon([x for x, _ in pa], [y for _, y in pa])
    for t in tests.values():
        t["n_pairs"] = len(pairs)
    return tests
