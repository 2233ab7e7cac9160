"""Which method should a user pick? Teacher effort against success alone, on every domain.

:func:`run_benchmark` teaches each domain by each method (:data:`~choicelfd.baselines.METHODS`)
for each seed, in one harness (:func:`~choicelfd.baselines.teach`), and writes:

- ``benchmark.json``: every run (effort, learning curve, held-out outcomes) and the summaries;
- ``benchmark.md``: one table per domain and the paired tests;
- ``benchmark-<domain>.png``: success alone against cumulative labels and context switches.

Runs with the same seed meet the same training starts and are judged on the same held-out
starts, so methods are compared pairwise: Wilcoxon signed-rank on the labels given and on the
labels needed to reach the teacher's own success rate (a run that never reaches it counts as
needing more than it gave), a sign test on who reached it with fewer, and McNemar's exact test
on the held-out successes of the final policies.
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from choicelfd._files import write_in_place
from choicelfd.baselines.methods import (
    METHODS,
    eval_seeds,
    make_method,
    teach,
    teacher_reference,
)
from choicelfd.tasks.base import Task

__all__ = ["DEFAULT_CHECKPOINTS", "DOMAINS", "load_domain", "retabulate", "run_benchmark"]

#: Domain name -> ``"module:function"`` returning its :class:`~choicelfd.tasks.Task`.
#: Extend with one line; the module is imported only when the domain is asked for.
DOMAINS: dict[str, str] = {
    "obstacle": "choicelfd.tasks.obstacle:obstacle_task",
    "highway": "choicelfd.tasks.highway:highway_task",
    "minigrid": "choicelfd.tasks.minigrid:minigrid_task",
}

#: Training episodes after which the policy is judged (those up to ``episodes``).
DEFAULT_CHECKPOINTS: tuple[int, ...] = (1, 2, 3, 5, 8, 12, 16, 20, 30, 40)

# Summary figures per method, in table order.
_FIGURES = (
    "labels",
    "requests",
    "corrections",
    "context_switches",
    "monitored",
    "success_rate",
    "wrong_share",
    "rohe",
)


def load_domain(name: str) -> Task:
    """The task registered as ``name`` in :data:`DOMAINS`."""
    if name not in DOMAINS:
        raise ValueError(f"unknown domain {name!r}; choose from {sorted(DOMAINS)}")
    module, _, attr = DOMAINS[name].partition(":")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(
            f"domain {name!r} needs {DOMAINS[name]}, which could not be loaded ({exc})"
        ) from exc
    task = factory()
    if not isinstance(task, Task):
        raise TypeError(f"{DOMAINS[name]} returned {type(task).__name__}, not a Task")
    return task


@dataclass(frozen=True)
class _Job:
    domain: str
    method: str
    seed: int
    episodes: int
    checkpoints: tuple[int, ...]
    eval_episodes: int
    classifier: Any = None
    options: Mapping[str, Any] = field(default_factory=dict)


def _run_job(job: _Job) -> dict[str, Any]:
    """One (domain, method, seed): a module-level function, so workers can run it."""
    task = load_domain(job.domain)
    method = make_method(job.method, job.classifier, **dict(job.options))
    run = teach(
        task,
        method,
        episodes=job.episodes,
        seed=job.seed,
        checkpoints=job.checkpoints,
        eval_episodes=job.eval_episodes,
    )
    reference = teacher_reference(task, eval_seeds(job.seed, job.eval_episodes))
    final = run.checkpoints[-1]
    target = sum(reference) / len(reference)
    reach = next((c for c in run.checkpoints if c.success_rate >= target), None)
    # the first checkpoint from which every later one matches the teacher too
    stay = None
    for c in reversed(run.checkpoints):
        if c.success_rate < target:
            break
        stay = c
    effort = run.effort
    return {
        "domain": job.domain,
        "method": job.method,
        "seed": job.seed,
        **effort.to_dict(),
        "training_successes": sum(e.success for e in run.episodes),
        "rohe": run.rohe,
        "success_rate": final.success_rate,
        "successes": [bool(s) for s in final.successes],
        "wrong_share": final.wrong_share,
        "wrong_share_tolerated": final.wrong_share_tolerated,
        "asked_share": final.asked_share,
        "teacher_successes": [bool(s) for s in reference],
        "teacher_success_rate": target,
        "reached": reach is not None,
        "labels_to_reach": None if reach is None else reach.effort.labels,
        "context_switches_to_reach": None if reach is None else reach.effort.context_switches,
        "episodes_to_reach": None if reach is None else reach.episode,
        "stayed": stay is not None,
        "labels_to_stay": None if stay is None else stay.effort.labels,
        "context_switches_to_stay": None if stay is None else stay.effort.context_switches,
        "curve": [c.to_dict() for c in run.checkpoints],
        "extra": _jsonable(run.extra),
    }


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# -- statistics --------------------------------------------------------------------------------


def _mean_sd(values: Sequence[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"seeds": len(runs)}
    for f in _FIGURES:
        out[f], out[f + "_sd"] = _mean_sd([r[f] for r in runs])
    reached = [r["labels_to_reach"] for r in runs if r["reached"]]
    out["reached"] = len(reached)
    out["labels_to_reach_median"] = float(np.median(reached)) if reached else None
    switches = [r["context_switches_to_reach"] for r in runs if r["reached"]]
    out["context_switches_to_reach_median"] = float(np.median(switches)) if switches else None
    stayed = [r["labels_to_stay"] for r in runs if r["stayed"]]
    out["stayed"] = len(stayed)
    out["labels_to_stay_median"] = float(np.median(stayed)) if stayed else None
    switches = [r["context_switches_to_stay"] for r in runs if r["stayed"]]
    out["context_switches_to_stay_median"] = float(np.median(switches)) if switches else None
    if runs and "interventions" in runs[0]["extra"]:
        out["interventions"], _ = _mean_sd([r["extra"]["interventions"] for r in runs])
    return out


def _censored(r: dict[str, Any], goal: str) -> float:
    # a run that never reached (or kept) the teacher's rate needed more labels than it gave
    flag = "reached" if goal == "reach" else "stayed"
    return float(r[f"labels_to_{goal}"]) if r[flag] else r["labels"] + 0.5


def _wilcoxon(a: Sequence[float], b: Sequence[float]) -> float | None:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if d.size == 0:
        return None
    if np.all(d == 0):
        return 1.0
    return float(stats.wilcoxon(a, b, zero_method="wilcox").pvalue)


def _sign(pairs: list[tuple[dict[str, Any], dict[str, Any]]], goal: str) -> dict[str, Any]:
    """Who reached the goal with fewer labels: reference wins, other wins, sign-test p.

    A run that never reached it needed more than it gave: it loses to a run that reached it
    with fewer labels than that, and the pair is undecided otherwise (or if neither did).
    """
    flag = "reached" if goal == "reach" else "stayed"
    wins = losses = 0
    for r, o in pairs:
        a, b = _censored(r, goal), _censored(o, goal)
        if r[flag] and o[flag]:
            wins += a < b
            losses += b < a
        elif r[flag]:
            wins += a < b
        elif o[flag]:
            losses += b < a
    p = float(stats.binomtest(wins, wins + losses, 0.5).pvalue) if wins + losses else None
    return {"reference": wins, "other": losses, "p": p}


def _paired_tests(reference: list[dict[str, Any]], other: list[dict[str, Any]]) -> dict[str, Any]:
    """Paired tests of ``other`` against ``reference``, run by run on the same seeds."""
    by_seed = {r["seed"]: r for r in other}
    pairs = [(r, by_seed[r["seed"]]) for r in reference if r["seed"] in by_seed]
    b = c = 0  # held-out episodes the reference passed and the other failed, and vice versa
    for r, o in pairs:
        for sr, so in zip(r["successes"], o["successes"], strict=True):
            b += sr and not so
            c += so and not sr
    out: dict[str, Any] = {
        "pairs": len(pairs),
        "labels_wilcoxon_p": _wilcoxon(
            [r["labels"] for r, _ in pairs], [o["labels"] for _, o in pairs]
        ),
    }
    for goal in ("reach", "stay"):
        out[f"labels_to_{goal}_wilcoxon_p"] = _wilcoxon(
            [_censored(r, goal) for r, _ in pairs], [_censored(o, goal) for _, o in pairs]
        )
        out[f"{goal}_fewer_labels"] = _sign(pairs, goal)
    out["mcnemar"] = {"reference_only": int(b), "other_only": int(c)}
    out["mcnemar_exact_p"] = float(stats.binomtest(b, b + c, 0.5).pvalue) if b + c else None
    return out


def _least_effort(summaries: dict[str, dict[str, Any]], goal: str) -> dict[str, Any] | None:
    """The method that reaches (or keeps) the teacher's success most often, then with fewest
    labels (median over the runs that did)."""
    done = "reached" if goal == "reach" else "stayed"
    ranked = [
        (-s[done], s[f"labels_to_{goal}_median"], m) for m, s in summaries.items() if s[done] > 0
    ]
    if not ranked:
        return None
    _, labels, best = min(ranked)
    s = summaries[best]
    return {
        "method": best,
        done: s[done],
        "seeds": s["seeds"],
        f"labels_to_{goal}_median": labels,
        f"context_switches_to_{goal}_median": s[f"context_switches_to_{goal}_median"],
    }


# -- output ------------------------------------------------------------------------------------


def _fmt(mean: float, sd: float, digits: int = 0, pct: bool = False) -> str:
    if mean is None or not np.isfinite(mean):
        return "-"
    k = 100.0 if pct else 1.0
    return f"{mean * k:.{digits}f} ± {sd * k:.{digits}f}"


def _p(p: float | None) -> str:
    return "-" if p is None else f"{p:.3g}"


def _median(v: float | None) -> str:
    return "-" if v is None else f"{v:g}"


def _markdown(result: dict[str, Any]) -> str:
    cfg = result["config"]
    lines = [
        "# Teacher effort and success alone",
        "",
        f"Seeds {cfg['seeds']}; {cfg['episodes']} training episodes; policies judged alone on "
        f"{cfg['eval_episodes']} held-out starts per seed after episodes {cfg['checkpoints']}. "
        "Mean ± sd over seeds. *Labels*: states the teacher labelled (requests + corrections "
        "+ unasked labels); *context switches*: runs of consecutive teacher-involved steps; "
        "*monitored*: steps the teacher had to watch. *Reach*: median cumulative labels at the "
        "first checkpoint whose success alone matched the teacher's own on the same starts; "
        "*keep*: at the first checkpoint from which every later one matched it (runs that did "
        "/ seeds; context switches after the slash). ROHE: Fleet-DAgger's return on human "
        "effort, training successes / (1 + labels).",
        "",
    ]
    for name, dom in result["domains"].items():
        lines += [
            f"## {name}",
            "",
            f"Teacher's own success rate: {100 * dom['teacher_success_rate']:.1f}%.",
            "",
            "| method | labels | requests | corrections | context switches | monitored "
            "| success alone % | wrong actions % | reach: labels / switches (runs) "
            "| keep: labels / switches (runs) | ROHE |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for m, entry in dom["methods"].items():
            s = entry["summary"]
            lines.append(
                f"| {m} | {_fmt(s['labels'], s['labels_sd'])} "
                f"| {_fmt(s['requests'], s['requests_sd'])} "
                f"| {_fmt(s['corrections'], s['corrections_sd'])} "
                f"| {_fmt(s['context_switches'], s['context_switches_sd'])} "
                f"| {_fmt(s['monitored'], s['monitored_sd'])} "
                f"| {_fmt(s['success_rate'], s['success_rate_sd'], 1, True)} "
                f"| {_fmt(s['wrong_share'], s['wrong_share_sd'], 1, True)} "
                f"| {_median(s['labels_to_reach_median'])} / "
                f"{_median(s['context_switches_to_reach_median'])} ({s['reached']}/{s['seeds']}) "
                f"| {_median(s['labels_to_stay_median'])} / "
                f"{_median(s['context_switches_to_stay_median'])} ({s['stayed']}/{s['seeds']}) "
                f"| {_fmt(s['rohe'], s['rohe_sd'], 3)} |"
            )
        lines.append("")
        for goal, verb, done in (("stay", "keep", "stayed"), ("reach", "reach", "reached")):
            best = dom["least_effort"][goal]
            if best is None:
                lines += [f"No method came to {verb} the teacher's own success rate.", ""]
                continue
            lines.append(
                f"Least teacher effort to {verb} the teacher's success rate: "
                f"**{best['method']}** ({best[done]}/{best['seeds']} seeds, median "
                f"{_median(best[f'labels_to_{goal}_median'])} labels, "
                f"{_median(best[f'context_switches_to_{goal}_median'])} context switches)."
            )
            lines.append("")
        ref = dom["reference"]
        lines += [
            f"Paired tests against {ref} (same seeds, same starts): Wilcoxon signed-rank on the "
            "labels given and on the labels to reach / keep the teacher's rate (a run that never "
            "did counts as needing more than it gave); sign test on which did so with fewer "
            f"labels ({ref} wins / other wins); McNemar's exact test on the final policies' "
            f"held-out successes ({ref} only / other only). With {len(cfg['seeds'])} seeds no "
            f"two-sided Wilcoxon or sign-test p can be below {2 / 2 ** len(cfg['seeds']):.3g}.",
            "",
            "| method | labels p | reach p | reach fewer (sign p) | keep p "
            "| keep fewer (sign p) | McNemar | McNemar p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for m, t in dom["tests"].items():
            fr, fs, mc = t["reach_fewer_labels"], t["stay_fewer_labels"], t["mcnemar"]
            lines.append(
                f"| {m} | {_p(t['labels_wilcoxon_p'])} | {_p(t['labels_to_reach_wilcoxon_p'])} "
                f"| {fr['reference']} / {fr['other']} ({_p(fr['p'])}) "
                f"| {_p(t['labels_to_stay_wilcoxon_p'])} "
                f"| {fs['reference']} / {fs['other']} ({_p(fs['p'])}) "
                f"| {mc['reference_only']} / {mc['other_only']} | {_p(t['mcnemar_exact_p'])} |"
            )
        lines.append("")
    return "\n".join(lines)


def _plot(name: str, dom: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for m, entry in dom["methods"].items():
        curves = [r["curve"] for r in entry["runs"]]
        n = min(len(c) for c in curves)
        for ax, key in zip(axes, ("labels", "context_switches"), strict=True):
            x = [np.mean([c[i][key] for c in curves]) for i in range(n)]
            y = [100 * np.mean([c[i]["success_rate"] for c in curves]) for i in range(n)]
            ax.plot(x, y, marker="o", ms=3, label=m)
    for ax, xlabel in zip(axes, ("cumulative labels", "cumulative context switches"), strict=True):
        ax.axhline(100 * dom["teacher_success_rate"], color="k", ls="--", lw=1, label="teacher")
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())  # overlapping 2x10^1, 3x10^1, ...
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success alone (%)")
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{name}: success alone against teacher effort (mean over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _write_atomic(path: Path, text: str) -> None:
    write_in_place(path, lambda f: f.write(text.encode("utf-8")))


# -- the entry point ---------------------------------------------------------------------------


def _check_names(kind: str, names: Sequence[str] | str, known: Mapping[str, Any]) -> list[str]:
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = list(names)
    if not names:
        raise ValueError(f"{kind} must name at least one of {sorted(known)}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown {kind} {unknown}; choose from {sorted(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"{kind} lists a name twice: {names}")
    return names


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive int; got {value!r}")
    return int(value)


def _check_seeds(seeds: Sequence[int]) -> list[int]:
    """``seeds`` as a list, refused unless it holds distinct ints >= 0 (at least one)."""
    seeds = list(seeds)
    if not seeds or any(
        isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0 for s in seeds
    ):
        raise ValueError(f"seeds must be a non-empty list of ints >= 0; got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds lists a seed twice: {seeds}")
    return seeds


def run_benchmark(
    domains: Sequence[str] | str = ("obstacle",),
    methods: Sequence[str] | str | None = None,
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    out_dir: str | os.PathLike[str] = "benchmark-results",
    jobs: int | None = 1,
    *,
    episodes: int = 20,
    checkpoints: Sequence[int] | None = None,
    eval_episodes: int = 20,
    classifier: Any = None,
    method_options: Mapping[str, Mapping[str, Any]] | None = None,
    reference: str = "ce-opt",
    backend: str = "loky",
    scheduler: str | None = None,
    plots: bool = True,
    progress: bool | None = False,
) -> dict[str, Any]:
    """Teach every domain by every method for every seed and compare the teacher's effort.

    Parameters
    ----------
    domains : sequence of str or comma-separated str, default ("obstacle",)
        Names in :data:`DOMAINS`.
    methods : sequence of str or comma-separated str, optional
        Names in :data:`~choicelfd.baselines.METHODS`; default all.
    seeds : sequence of int, default (0, 1, 2, 3, 4)
        One run per seed and method; a seed fixes the training and held-out starts.
    out_dir : path, default "benchmark-results"
        Where ``benchmark.json``, ``benchmark.md`` and the plots go (created if needed).
    jobs : int or None, default 1
        Worker processes (``-1``: every core); the results do not depend on it.
    episodes : int, default 20
        Training episodes per run.
    checkpoints : sequence of int, optional
        Episodes after which the policy is judged (default :data:`DEFAULT_CHECKPOINTS` up to
        ``episodes``, and ``episodes`` itself).
    eval_episodes : int, default 20
        Held-out starts per judgement.
    classifier : estimator, optional
        The classifier every method fits (default :class:`~choicelfd.GMMClassifier`).
    method_options : mapping, optional
        Keyword options per method name, e.g. ``{"thrifty": {"target_rate": 0.1}}``.
    reference : str, default "ce-opt"
        The method the others are tested against (the first method if it is not run).
    backend, scheduler
        As for :func:`choicelfd.experiments.runner.run_tasks` (``"loky"`` or ``"dask"``).
    plots : bool, default True
        Write one PNG per domain (needs matplotlib).
    progress : bool or None, default False

    Returns
    -------
    dict
        What ``benchmark.json`` holds.
    """
    domains = _check_names("domains", domains, DOMAINS)
    methods = _check_names("methods", list(METHODS) if methods is None else methods, METHODS)
    seeds = _check_seeds(seeds)
    episodes = _positive_int("episodes", episodes)
    eval_episodes = _positive_int("eval_episodes", eval_episodes)
    if checkpoints is None:
        marks = sorted({c for c in DEFAULT_CHECKPOINTS if c <= episodes} | {episodes})
    else:
        marks = sorted({int(c) for c in checkpoints} | {episodes})
        if marks[0] < 1 or marks[-1] > episodes:
            raise ValueError(f"checkpoints must lie in 1..{episodes}; got {list(checkpoints)}")
    options = {k: dict(v) for k, v in (method_options or {}).items()}
    bad = [k for k in options if k not in METHODS]
    if bad:
        raise ValueError(f"method_options names unknown methods {bad}")
    for m in methods:  # fail here, not in a worker, on a bad option
        make_method(m, classifier, **options.get(m, {}))
    for d in domains:
        load_domain(d)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    jobs_list = [
        _Job(d, m, int(s), episodes, tuple(marks), eval_episodes, classifier, options.get(m, {}))
        for d in domains
        for m in methods
        for s in seeds
    ]
    from choicelfd.experiments.runner import run_tasks

    results = run_tasks(
        _run_job,
        jobs_list,
        jobs=jobs,
        backend=backend,
        scheduler=scheduler,
        progress=progress,
        desc="benchmark",
    )

    ref = reference if reference in methods else methods[0]
    config = {
        "domains": domains,
        "methods": methods,
        "seeds": [int(s) for s in seeds],
        "episodes": episodes,
        "checkpoints": marks,
        "eval_episodes": eval_episodes,
        "classifier": "GMMClassifier" if classifier is None else repr(classifier),
        "method_options": _jsonable(options),
        "reference": ref,
    }
    return _write(_tabulate(config, results), out, plots)


def _tabulate(config: dict[str, Any], results: list[dict[str, Any]]) -> dict[str, Any]:
    """The table of ``benchmark.json`` from the runs: summaries, least effort, paired tests."""
    domains, methods, ref = config["domains"], config["methods"], config["reference"]
    table: dict[str, Any] = {"config": config, "domains": {}}
    for d in domains:
        runs = {m: [r for r in results if r["domain"] == d and r["method"] == m] for m in methods}
        summaries = {m: _summary(rs) for m, rs in runs.items()}
        teacher = [r["teacher_success_rate"] for r in runs[methods[0]]]
        table["domains"][d] = {
            "teacher_success_rate": float(np.mean(teacher)),
            "methods": {m: {"summary": summaries[m], "runs": runs[m]} for m in methods},
            "least_effort": {g: _least_effort(summaries, g) for g in ("reach", "stay")},
            "reference": ref,
            "tests": {m: _paired_tests(runs[ref], runs[m]) for m in methods if m != ref},
        }
    return dict(_jsonable(table))


def _write(table: dict[str, Any], out: Path, plots: bool) -> dict[str, Any]:
    _write_atomic(out / "benchmark.json", json.dumps(table, indent=1, sort_keys=False) + "\n")
    _write_atomic(out / "benchmark.md", _markdown(table))
    if plots:
        for d, dom in table["domains"].items():
            _plot(d, dom, out / f"benchmark-{d}.png")
    return table


def retabulate(
    path: str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None
) -> dict[str, Any]:
    """Recompute the summaries and tests of a ``benchmark.json`` from its runs and rewrite it.

    The runs are kept as they are; ``benchmark.json``, ``benchmark.md`` and the plots are
    written into ``out_dir`` (default: beside ``path``).
    """
    source = Path(path)
    table = json.loads(source.read_text(encoding="utf-8"))
    config = dict(table["config"])
    config.setdefault("reference", next(iter(table["domains"].values()))["reference"])
    runs = [
        r for dom in table["domains"].values() for e in dom["methods"].values() for r in e["runs"]
    ]
    out = source.parent if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return _write(_tabulate(config, runs), out, plots=True)
