"""How many labels buys how few wrong actions? Each gated method, swept over its risk or threshold.

:func:`run_frontier` teaches each domain by each gated method at each value of the parameter
that sets how much it asks (:data:`SWEEPS`), for each seed, in the benchmark's harness
(:func:`~choicelfd.baselines.teach`). It then puts each final policy to work with its own gate on
the held-out starts (:func:`~choicelfd.baselines.evaluate_deployed`: the robot acts alone where
its gate lets it, the teacher acts where it asks) and lets the oracle judge the steps the robot
took alone. One point per method and value:

- *labels*: the teacher's effort while teaching (demonstrations and corrections, counted as
  :mod:`choicelfd.baselines.effort` counts them), mean over seeds;
- *wrong rate*: the share of the autonomous held-out steps whose action the oracle's valid set
  does not hold, pooled over seeds.

It writes ``frontier.json`` (every run and the points), ``frontier.csv`` (the points) and
``frontier-<domain>.png`` (labels against wrong rate, one curve per method, and labels against
the share of held-out steps taken alone).
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from choicelfd.baselines.benchmark import (
    DOMAINS,
    _check_names,
    _check_seeds,
    _jsonable,
    _positive_int,
    _write_atomic,
    load_domain,
)
from choicelfd.baselines.methods import evaluate_deployed, make_method, teach

__all__ = ["SWEEPS", "run_frontier", "sweep_options"]

#: Method -> (parameter, values): what the frontier sweeps for each method. A parameter is a
#: keyword of the method (:data:`~choicelfd.baselines.METHODS`), or ``policy__<name>`` for
#: Confident Execution's :class:`~choicelfd.ConfidencePolicy` (set with ``set_params(<name>=v)``).
SWEEPS: dict[str, tuple[str, tuple[float, ...]]] = {
    "conformal": ("alpha", (0.05, 0.1, 0.15, 0.2, 0.3)),
    "thrifty": ("target_rate", (0.01, 0.02, 0.05, 0.1, 0.2)),
    "ce": ("policy__thresholds__risk", (0.01, 0.02, 0.05, 0.1, 0.2)),
    "ce-opt": ("policy__thresholds__risk", (0.01, 0.02, 0.05, 0.1, 0.2)),
}

_POLICY = "policy__"


def sweep_options(parameter: str, value: Any) -> dict[str, Any]:
    """The method options that set ``parameter`` to ``value`` (see :data:`SWEEPS`).

    Examples
    --------
    >>> sweep_options("alpha", 0.1)
    {'alpha': 0.1}
    >>> sweep_options("policy__thresholds__risk", 0.05)
    {'policy_params': {'thresholds__risk': 0.05}}
    """
    if parameter.startswith(_POLICY):
        return {"policy_params": {parameter[len(_POLICY) :]: value}}
    return {parameter: value}


@dataclass(frozen=True)
class _Point:
    domain: str
    method: str
    parameter: str
    value: float
    seed: int
    episodes: int
    eval_episodes: int


def _run_point(job: _Point) -> dict[str, Any]:
    """One (domain, method, value, seed): a module-level function, so workers can run it."""
    task = load_domain(job.domain)
    method = make_method(job.method, **sweep_options(job.parameter, job.value))
    run = teach(task, method, episodes=job.episodes, seed=job.seed, eval_episodes=job.eval_episodes)
    deployed = evaluate_deployed(method, task, job.seed, job.eval_episodes)
    return {
        "domain": job.domain,
        "method": job.method,
        "parameter": job.parameter,
        "value": job.value,
        "seed": job.seed,
        **run.effort.to_dict(),
        "success_alone": run.checkpoints[-1].success_rate,
        **{f"deployed_{k}": v for k, v in deployed.items() if k != "successes"},
        "deployed_success_rate": float(np.mean(deployed["successes"])),
    }


def _point(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One curve point from the runs of one (domain, method, value), over seeds."""

    def mean_sd(key: str) -> tuple[float, float]:
        v = np.asarray([r[key] for r in runs], dtype=float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return float("nan"), float("nan")
        return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0

    judged = sum(r["deployed_judged"] for r in runs)
    steps = sum(r["deployed_steps"] for r in runs)
    out: dict[str, Any] = {"seeds": len(runs)}
    for key in ("labels", "requests", "corrections", "context_switches", "success_alone"):
        out[key], out[key + "_sd"] = mean_sd(key)
    out["wrong_rate"] = sum(r["deployed_wrong"] for r in runs) / judged if judged else None
    out["wrong_rate_tolerated"] = (
        sum(r["deployed_wrong_tolerated"] for r in runs) / judged if judged else None
    )
    out["wrong_rate_seed_mean"], out["wrong_rate_seed_sd"] = mean_sd("deployed_wrong_rate")
    out["autonomous_share"] = sum(r["deployed_autonomous"] for r in runs) / steps if steps else None
    out["judged_steps"] = judged
    out["deployed_success_rate"], _ = mean_sd("deployed_success_rate")
    return out


def _tabulate(config: dict[str, Any], results: list[dict[str, Any]]) -> dict[str, Any]:
    table: dict[str, Any] = {"config": config, "domains": {}}
    for d in config["domains"]:
        methods: dict[str, Any] = {}
        for m in config["methods"]:
            parameter, values = config["sweeps"][m]
            points = []
            for v in values:
                runs = [
                    r for r in results if r["domain"] == d and r["method"] == m and r["value"] == v
                ]
                points.append({"value": v, **_point(runs), "runs": runs})
            methods[m] = {"parameter": parameter, "points": points}
        table["domains"][d] = {"methods": methods}
    return dict(_jsonable(table))


_CSV_FIELDS = (
    "domain",
    "method",
    "parameter",
    "value",
    "seeds",
    "labels",
    "labels_sd",
    "requests",
    "corrections",
    "wrong_rate",
    "wrong_rate_tolerated",
    "wrong_rate_seed_mean",
    "wrong_rate_seed_sd",
    "autonomous_share",
    "judged_steps",
    "deployed_success_rate",
    "success_alone",
)


def _csv(table: dict[str, Any]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(_CSV_FIELDS)
    for d, dom in table["domains"].items():
        for m, entry in dom["methods"].items():
            for p in entry["points"]:
                row = {"domain": d, "method": m, "parameter": entry["parameter"], **p}
                writer.writerow(["" if row[f] is None else row[f] for f in _CSV_FIELDS])
    return buf.getvalue()


def _plot(name: str, dom: dict[str, Any], config: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for m, entry in dom["methods"].items():
        pts = [p for p in entry["points"] if p["wrong_rate"] is not None]
        short = entry["parameter"].removeprefix("policy__")
        for ax, key in zip(axes, ("wrong_rate", "autonomous_share"), strict=True):
            x = [p["labels"] for p in pts]
            y = [100 * p[key] for p in pts]
            (line,) = ax.plot(x, y, marker="o", ms=4, label=f"{m} ({short})")
            for p, xi, yi in zip(pts, x, y, strict=True):
                ax.annotate(
                    f"{p['value']:g}",
                    (xi, yi),
                    textcoords="offset points",
                    xytext=(3, 3),
                    fontsize=6,
                    color=line.get_color(),
                )
    for ax, ylabel in zip(
        axes,
        ("wrong actions among autonomous steps (%)", "held-out steps taken alone (%)"),
        strict=True,
    ):
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("labels while teaching (mean over seeds)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"{name}: teacher labels against wrong autonomous actions on held-out starts "
        f"({len(config['seeds'])} seeds, {config['episodes']} episodes, "
        f"{config['eval_episodes']} held-out starts each)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_frontier(
    domains: Sequence[str] | str = ("obstacle",),
    methods: Sequence[str] | str | None = None,
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    out_dir: str | os.PathLike[str] = "frontier-results",
    jobs: int | None = 1,
    *,
    episodes: int = 20,
    eval_episodes: int = 20,
    sweeps: Mapping[str, tuple[str, Sequence[float]]] | None = None,
    plots: bool = True,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Sweep each method's risk or threshold and measure labels against the wrong rate.

    Parameters
    ----------
    domains : sequence of str or comma-separated str, default ("obstacle",)
        Names in :data:`~choicelfd.baselines.DOMAINS`.
    methods : sequence of str or comma-separated str, optional
        Methods of ``sweeps``; default all of them.
    seeds : sequence of int, default (0, 1, 2, 3, 4)
        One run per seed, method and value; a seed fixes the training and held-out starts.
    out_dir : path, default "frontier-results"
        Where ``frontier.json``, ``frontier.csv`` and the plots go (created if needed).
    jobs : int or None, default 1
        Worker processes (``-1``: every core); the results do not depend on it.
    episodes : int, default 20
        Training episodes per run.
    eval_episodes : int, default 20
        Held-out starts each final policy works on.
    sweeps : mapping, optional
        Method -> (parameter, values); default :data:`SWEEPS`.
    backend, scheduler
        As for :func:`choicelfd.experiments.runner.run_tasks`.
    plots : bool, default True
        Write one PNG per domain (needs matplotlib).
    progress : bool or None, default False
        Report progress (``None``: a bar on a terminal only), as ``run_tasks`` does.

    Returns
    -------
    dict
        What ``frontier.json`` holds.
    """
    table_of = {k: (p, tuple(v)) for k, (p, v) in (SWEEPS if sweeps is None else sweeps).items()}
    domains = _check_names("domains", domains, DOMAINS)
    methods = _check_names("methods", list(table_of) if methods is None else methods, table_of)
    seeds = _check_seeds(seeds)
    episodes = _positive_int("episodes", episodes)
    eval_episodes = _positive_int("eval_episodes", eval_episodes)
    for m in methods:  # fail here, not in a worker, on a bad parameter or value
        parameter, values = table_of[m]
        if not values:
            raise ValueError(f"sweeps[{m!r}] has no values")
        for v in values:
            make_method(m, **sweep_options(parameter, v))
    for d in domains:
        load_domain(d)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    jobs_list = [
        _Point(d, m, table_of[m][0], v, int(s), episodes, eval_episodes)
        for d in domains
        for m in methods
        for v in table_of[m][1]
        for s in seeds
    ]
    from choicelfd.experiments.runner import run_tasks

    results = run_tasks(
        _run_point,
        jobs_list,
        jobs=jobs,
        backend=backend,
        scheduler=scheduler,
        progress=progress,
        desc="frontier",
    )
    config = {
        "domains": domains,
        "methods": methods,
        "seeds": [int(s) for s in seeds],
        "episodes": episodes,
        "eval_episodes": eval_episodes,
        "sweeps": {m: [table_of[m][0], list(table_of[m][1])] for m in methods},
    }
    table = _tabulate(config, results)
    _write_atomic(out / "frontier.json", json.dumps(table, indent=1) + "\n")
    _write_atomic(out / "frontier.csv", _csv(table))
    if plots:
        for d, dom in table["domains"].items():
            _plot(d, dom, config, out / f"frontier-{d}.png")
    return table
