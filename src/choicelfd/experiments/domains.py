"""CE against CE-Opt on a third-party domain: demonstrations, success alone, choice-set fidelity.

:func:`compare_on_task` teaches a :class:`~choicelfd.tasks.Task` by Confidence-Based Autonomy
with several policies ("arms"), one run per seed, and judges every final policy three ways:

- the training itself: demonstrations (requests + corrections), and the share of steps that were
  requests (all, and novel-state ones) in the last 20% of the training episodes;
- alone (:func:`~choicelfd.tasks.run_alone`, fresh starts): success, wrong actions;
- on held-out teacher trials (:func:`~choicelfd.tasks.run_on_teacher`, another seed): choice-set
  precision and recall against the oracle's valid actions;

plus the share of the demonstrations inside option classes and the classes' names and sizes. The
teacher's own success on the same starts is the reference. :func:`write_report` writes
``<task>.json`` and ``<task>.md``; :func:`plot_choice_map` the figure of where the option
classes are against the oracle's multi-valid states.

The oracle is read only here, to judge: the policies never see it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from collections.abc import Callable, Hashable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.base import clone

from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks import Task, run_alone, run_cba, run_on_teacher, run_teacher

__all__ = [
    "add_arguments",
    "compare_on_task",
    "default_arms",
    "domain_task",
    "load_runs",
    "main",
    "plot_choice_map",
    "write_report",
]

#: Training episodes per domain, chosen where CE's demonstrations per episode level off.
DEFAULT_EPISODES: dict[str, int] = {"highway": 25, "minigrid": 60, "minigrid-empty": 40}


def domain_task(name: str, *, render_mode: str | None = None) -> Task:
    """The task of a domain by name: ``"highway"``, ``"minigrid"`` or ``"minigrid-empty"``.

    ``render_mode`` is passed to the environment (``"rgb_array"`` for frames).
    """
    if name == "highway":
        from choicelfd.tasks.highway import highway_task

        return highway_task(render_mode=render_mode)
    if name in ("minigrid", "minigrid-empty"):
        from choicelfd.tasks.minigrid import minigrid_task

        return minigrid_task("wall" if name == "minigrid" else "empty", render_mode=render_mode)
    raise ValueError(f"unknown domain {name!r}; expected 'highway', 'minigrid' or 'minigrid-empty'")


def default_arms(task: Task, forest: bool = True) -> dict[str, ConfidencePolicy]:
    """CE and CE-Opt with the library's defaults, and (``forest``) the same on a random forest."""
    arms = {
        "CE": task.with_commitment(ConfidencePolicy(options=None)),
        "CE-Opt": task.with_commitment(ConfidencePolicy()),
    }
    if forest:
        from sklearn.ensemble import RandomForestClassifier

        rf = RandomForestClassifier(n_estimators=50, min_samples_leaf=1, random_state=0)
        arms["CE (forest)"] = task.with_commitment(ConfidencePolicy(options=None, classifier=rf))
        arms["CE-Opt (forest)"] = task.with_commitment(ConfidencePolicy(classifier=rf))
    return arms


def _mean(values: Sequence[float]) -> float:
    vals = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    return float(np.mean(vals)) if vals else float("nan")


def _one_run(
    task: Task, policy: ConfidencePolicy, seed: int, episodes: int, alone: int, heldout: int
) -> dict[str, Any]:
    start = time.perf_counter()
    run = run_cba(task, clone(policy), episodes=episodes, seed=seed)
    final = run.policy
    tail = max(1, math.ceil(0.2 * episodes))
    tail_logs = run.episodes[-tail:]
    tail_steps = sum(e.steps for e in tail_logs)
    first_tail_trial = len(run.episodes) - tail
    records = run.learner.records_
    trials = sorted({r.trial for r in records})
    tail_trials = set(trials[first_tail_trial:])
    reasons = Counter(
        r.reason for r in records if r.trial in tail_trials and r.source.value == "ce"
    )
    out: dict[str, Any] = {
        "seed": seed,
        "demonstrations": run.demonstrations,
        "ce": sum(e.ce for e in run.episodes),
        "cd": sum(e.cd for e in run.episodes),
        "demonstrations_per_episode": [e.demonstrations for e in run.episodes],
        "training_success": _mean([float(e.success) for e in run.episodes]),
        "tail_request_share": sum(e.ce for e in tail_logs) / tail_steps if tail_steps else 0.0,
        "tail_novel_request_share": reasons.get("novel", 0) / tail_steps if tail_steps else 0.0,
        "tail_correction_share": sum(e.cd for e in tail_logs) / tail_steps if tail_steps else 0.0,
    }
    if final is None:
        out.update(success_alone=0.0, option_share=0.0, option_classes=[])
        return out
    solo = run_alone(final, task, episodes=alone, seed=10_000 + seed)
    _, fid = run_on_teacher(final, task, episodes=heldout, seed=20_000 + seed)
    n = len(final.train_labels_)
    in_options = sum(len(o.indices) for o in final.option_classes_)
    novelty = final.novelty_
    out.update(
        success_alone=solo.success_rate,
        alone_wrong_share=solo.fidelity.wrong_share,
        alone_asked_share=solo.fidelity.asked_share,
        option_share=in_options / n if n else 0.0,
        option_classes=[{"name": o.name, "points": len(o.indices)} for o in final.option_classes_],
        complete=bool(final.is_complete_),
        novelty_threshold=None if novelty is None else float(novelty.threshold),
        heldout=None if fid is None else fid.to_dict(),
        seconds=time.perf_counter() - start,
    )
    return out


def compare_on_task(
    task: Task,
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    episodes: int = 40,
    *,
    arms: Mapping[str, ConfidencePolicy] | None = None,
    alone_episodes: int = 20,
    heldout_episodes: int = 10,
    log: Callable[[str], None] | None = None,
    progress: str | Path | None = None,
) -> dict[str, Any]:
    """Teach ``task`` with every arm over ``seeds`` and judge the final policies (module doc).

    Parameters
    ----------
    task : Task
    seeds : sequence of int, default (0, 1, 2, 3, 4)
        One CBA run per seed and arm; arms share the seeds (paired).
    episodes : int, default 40
        Training episodes per run.
    arms : mapping of str to ConfidencePolicy, optional
        Default :func:`default_arms`.
    alone_episodes, heldout_episodes : int
        Episodes run alone and held-out teacher trials per final policy.
    log : callable, optional
        Called with a line of progress per run.
    progress : path, optional
        A JSON Lines file that every finished run is appended to (``{"arm", ...run}``), so
        that a long comparison can be read before it ends.

    Returns
    -------
    dict
        ``{"task", "episodes", "seeds", "teacher", "arms": {name: {"runs": [...], "summary"}}}``.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    for name, value in (("episodes", episodes), ("alone_episodes", alone_episodes)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int; got {value!r}")
    arms = default_arms(task) if arms is None else dict(arms)
    teacher = [run_teacher(task, alone_episodes, seed=10_000 + s).success_rate for s in seeds]
    result: dict[str, Any] = {
        "task": task.name,
        "description": task.description,
        "episodes": episodes,
        "seeds": seeds,
        "alone_episodes": alone_episodes,
        "heldout_episodes": heldout_episodes,
        "teacher_success": _mean(teacher),
        "arms": {},
    }
    for arm, policy in arms.items():
        runs = []
        for seed in seeds:
            r = _one_run(task, policy, seed, episodes, alone_episodes, heldout_episodes)
            runs.append(r)
            if progress is not None:
                with Path(progress).open("a") as fh:
                    fh.write(json.dumps({"arm": arm, **r}, default=str) + "\n")
            if log is not None:
                log(
                    f"{task.name} {arm} seed {seed}: {r['demonstrations']} demonstrations, "
                    f"alone {r['success_alone']:.0%}, tail requests {r['tail_request_share']:.1%}"
                )
        result["arms"][arm] = {"runs": runs, "summary": _summary(runs)}
    return result


def load_runs(path: str | Path, base: Mapping[str, Any]) -> dict[str, Any]:
    """A comparison rebuilt from a progress file (``progress=``) of one or several processes.

    ``base`` gives the fields the runs do not carry (``task``, ``description``, ``episodes``,
    ``alone_episodes``, ``heldout_episodes``, ``teacher_success``), e.g. one process's result.
    Runs of the same arm and seed are kept once (the first).
    """
    by_arm: dict[str, dict[int, dict[str, Any]]] = {}
    for line in Path(path).read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            by_arm.setdefault(row.pop("arm"), {}).setdefault(int(row["seed"]), row)
    keys = ("task", "description", "episodes", "alone_episodes", "heldout_episodes")
    result: dict[str, Any] = {k: base[k] for k in keys}
    result["teacher_success"] = base.get("teacher_success", float("nan"))
    result["seeds"] = sorted({s for runs in by_arm.values() for s in runs})
    result["arms"] = {}
    for arm, runs in by_arm.items():
        ordered = [runs[s] for s in sorted(runs)]
        result["arms"][arm] = {"runs": ordered, "summary": _summary(ordered)}
    return result


def _summary(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    def col(key: str) -> list[float]:
        return [float(r[key]) for r in runs if r.get(key) is not None]

    def held(key: str) -> list[float]:
        return [float(r["heldout"][key]) for r in runs if r.get("heldout")]

    curve = np.array([r["demonstrations_per_episode"] for r in runs], dtype=float)
    names = Counter(c["name"] for r in runs for c in r.get("option_classes", []))
    return {
        "demonstrations": _mean(col("demonstrations")),
        "demonstrations_sd": float(np.std(col("demonstrations"))),
        "success_alone": _mean(col("success_alone")),
        "alone_wrong_share": _mean(col("alone_wrong_share")),
        "tail_request_share": _mean(col("tail_request_share")),
        "tail_novel_request_share": _mean(col("tail_novel_request_share")),
        "tail_correction_share": _mean(col("tail_correction_share")),
        "option_share": _mean(col("option_share")),
        "precision": _mean(held("precision")),
        "precision_tolerated": _mean(held("precision_tolerated")),
        "recall": _mean(held("recall")),
        "invalid_offer_share": _mean(held("invalid_offer_share")),
        "heldout_wrong_share": _mean(held("wrong_share")),
        "complete": _mean([float(r.get("complete", False)) for r in runs]),
        "mean_curve": curve.mean(axis=0).tolist(),
        "option_class_names": dict(names),
    }


def _seed_counts(result: Mapping[str, Any]) -> str:
    counts = {len(e["runs"]) for e in result["arms"].values()}
    if len(counts) == 1:
        return f"{counts.pop()} seeds per arm"
    return "seeds per arm: " + ", ".join(f"{k} {len(e['runs'])}" for k, e in result["arms"].items())


def _fmt(value: float, pct: bool = False) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.0%}" if pct else f"{value:.2f}"


def _curve_blocks(curve: Sequence[float], blocks: int = 5) -> str:
    parts = np.array_split(np.asarray(curve, dtype=float), min(blocks, len(curve)))
    return " / ".join(f"{p.mean():.1f}" for p in parts)


def to_markdown(result: Mapping[str, Any]) -> str:
    """The comparison as a Markdown table (one row per arm) with the learning curves."""
    lines = [
        f"# {result['task']}: CE against CE-Opt",
        "",
        f"{result['description']}  ",
        f"{_seed_counts(result)}, {result['episodes']} training episodes, "
        f"{result['alone_episodes']} episodes alone, {result['heldout_episodes']} held-out teacher "
        f"trials per final policy. Teacher's own success: {_fmt(result['teacher_success'], True)}.",
        "",
        "| arm | demonstrations | success alone | requests, last 20% | novel requests, last 20% "
        "| corrections, last 20% | precision | precision (tolerated) | recall | offering invalid "
        "| demos in option classes | option classes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for arm, entry in result["arms"].items():
        s = entry["summary"]
        names = ", ".join(f"{k} x{v}" for k, v in sorted(s["option_class_names"].items()))
        names = names.replace("|", "\\|") or "-"
        lines.append(
            f"| {arm} | {s['demonstrations']:.0f} ± {s['demonstrations_sd']:.0f} "
            f"| {_fmt(s['success_alone'], True)} | {s['tail_request_share']:.1%} "
            f"| {s['tail_novel_request_share']:.1%} | {s['tail_correction_share']:.1%} "
            f"| {_fmt(s['precision'])} | {_fmt(s['precision_tolerated'])} | {_fmt(s['recall'])} "
            f"| {_fmt(s['invalid_offer_share'], True)} | {_fmt(s['option_share'], True)} "
            f"| {names} |"
        )
    lines += [
        "",
        "Demonstrations per episode, mean over seeds, in five blocks of the training episodes:",
        "",
    ]
    for arm, entry in result["arms"].items():
        lines.append(f"- {arm}: {_curve_blocks(entry['summary']['mean_curve'])}")
    return "\n".join(lines) + "\n"


def write_report(
    result: Mapping[str, Any], out_dir: str | Path, stem: str | None = None
) -> list[Path]:
    """Write ``<stem>.json`` and ``<stem>.md`` (default stem: the task) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = str(result["task"]) if stem is None else stem
    js = out / f"{stem}.json"
    md = out / f"{stem}.md"
    js.write_text(json.dumps(result, indent=1, default=str))
    md.write_text(to_markdown(result))
    return [js, md]


def _short(names: Sequence[str]) -> str:
    abbrev = {"LANE_LEFT": "L", "LANE_RIGHT": "R", "IDLE": "I", "FASTER": "F", "SLOWER": "S"}
    abbrev |= {"LEFT": "l", "RIGHT": "r", "FORWARD": "f"}
    return "".join(abbrev.get(n, n[:1]) for n in names)


def _sorted_names(task: Task, actions: frozenset[Hashable]) -> list[str]:
    order = {a: i for i, a in enumerate(task.actions)}
    return [task.name_of(a) for a in sorted(actions, key=lambda a: order.get(a, 99))]


def _oracle(task: Task) -> Callable[[Any], frozenset[Hashable]]:
    if task.valid_actions is None:
        raise ValueError(f"task {task.name!r} has no oracle of valid actions to draw against")
    return task.valid_actions


def plot_choice_map(
    task: Task, policy: ConfidencePolicy, path: str | Path, *, episodes: int = 20, seed: int = 0
) -> Path:
    """Where a policy offers choices against where the oracle has several valid actions.

    MiniGrid: one panel per heading, every free cell coloured by agreement (the policy's offered
    set written in it, the oracle's below). Highway: teacher-driven states over (gap ahead,
    lateral position), the oracle's multi-valid states ringed, the policy's option states coloured
    by class.
    """
    from choicelfd.plotting import _pyplot

    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if task.name.startswith("minigrid"):
        fig = _minigrid_map(plt, task, policy, seed)
    else:
        fig = _highway_map(plt, task, policy, episodes, seed)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _minigrid_map(plt: Any, task: Task, policy: ConfidencePolicy, seed: int) -> Any:
    env = task.make_env()
    env.reset(seed=seed)
    base = env.unwrapped
    w, h = base.width, base.height  # type: ignore[attr-defined]
    colours = {
        "wall": "#222222",
        "agree": "#DDDDDD",
        "recalled": "#009E73",
        "missed": "#F0E442",
        "invalid": "#D55E00",
    }
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.6))
    headings = ("east", "south", "west", "north")
    for d, ax in enumerate(axes):
        for x in range(w):
            for y in range(h):
                cell = base.grid.get(x, y)  # type: ignore[attr-defined]
                if cell is not None and cell.type == "wall":
                    ax.add_patch(plt.Rectangle((x, y), 1, 1, color=colours["wall"]))
                    continue
                if cell is not None and cell.type == "goal":
                    ax.add_patch(plt.Rectangle((x, y), 1, 1, color="#56B4E9"))
                    ax.text(x + 0.5, y + 0.5, "goal", ha="center", va="center", fontsize=7)
                    continue
                base.agent_pos, base.agent_dir = (x, y), d  # type: ignore[attr-defined]
                valid = _oracle(task)(env)
                dec = policy.decide(np.array([x, y, d], dtype=float))
                offered = dec.choices
                if not offered <= valid:
                    kind = "invalid"
                elif len(valid) > 1:
                    kind = "recalled" if len(offered & valid) > 1 else "missed"
                else:
                    kind = "agree"
                ax.add_patch(plt.Rectangle((x, y), 1, 1, color=colours[kind], ec="white"))
                ax.text(
                    x + 0.5,
                    y + 0.38,
                    _short(_sorted_names(task, offered)),
                    ha="center",
                    va="center",
                    fontsize=8,
                    weight="bold",
                )
                ax.text(
                    x + 0.5,
                    y + 0.72,
                    _short(_sorted_names(task, valid)),
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="#444444",
                )
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"heading {headings[d]}")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for k, c in colours.items() if k != "wall"]
    fig.legend(
        handles,
        [
            "one valid action, offered alone",
            "several valid, several offered",
            "several valid, one offered",
            "offers an invalid action",
        ],
        loc="lower center",
        ncol=4,
        frameon=False,
    )
    fig.suptitle(f"{task.name}: offered set (bold; l/r/f) over the oracle's valid set (below)")
    env.close()
    return fig


def _highway_map(plt: Any, task: Task, policy: ConfidencePolicy, episodes: int, seed: int) -> Any:
    env = task.make_env()
    teacher = task.make_teacher(env, np.random.default_rng(seed))
    rng = np.random.default_rng(seed + 1)
    points = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=30_000 + seed * 1000 + ep)
        teacher.reset()
        done, n = False, 0
        while not done and n < task.max_steps:
            x = task.features(obs)
            valid = _oracle(task)(env)
            dec = policy.decide(x)
            points.append((x, valid, dec.choices))
            obs, _, te, tr, _ = env.step(task.to_env(teacher.demonstrate(x)))
            done, n = te or tr, n + 1
    env.close()
    X = np.array([p[0] for p in points])
    jitter = rng.uniform(-0.6, 0.6, len(X))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.scatter(X[:, 2], X[:, 0] + jitter, s=6, color="#BBBBBB", label="one action offered")
    names = sorted({"|".join(_sorted_names(task, p[2])) for p in points if len(p[2]) > 1})
    palette = [
        "#CC79A7",
        "#E69F00",
        "#0072B2",
        "#009E73",
        "#D55E00",
        "#F0E442",
        "#56B4E9",
        "#882255",
        "#117733",
        "#332288",
        "#AA4499",
        "#999933",
    ]
    for i, name in enumerate(names):
        idx = [j for j, p in enumerate(points) if "|".join(_sorted_names(task, p[2])) == name]
        ax.scatter(
            X[idx, 2],
            X[idx, 0] + jitter[idx],
            s=14,
            color=palette[i % len(palette)],
            label=f"offers O-{name}",
        )
    multi = [j for j, p in enumerate(points) if len(p[1]) > 1]
    if multi:
        ax.scatter(
            X[multi, 2],
            X[multi, 0] + jitter[multi],
            s=80,
            facecolors="none",
            edgecolors="black",
            label="oracle: several valid",
        )
    ax.set_xlabel("gap ahead in own lane (m)")
    ax.set_ylabel("lateral position y (m; lanes at 0, 4, 8)")
    ax.invert_yaxis()
    ax.legend(fontsize=7, loc="upper right", frameon=False)
    ax.set_title(f"{task.name}: option-class states on held-out teacher trials")
    return fig


def add_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, *, out: bool = True
) -> None:
    """The options of ``reproduce --domain`` (also this module's own command line).

    ``out=False`` leaves out ``--out`` for a parser that has its own.
    """
    from choicelfd._cli_options import add_seeds

    parser.add_argument(
        "--domain",
        choices=["highway", "minigrid", "minigrid-empty"],
        default=None,
        help="compare CE and CE-Opt on a third-party domain (needs the domains extra)",
    )
    add_seeds(parser, "0-4", "seeds, one run per arm each")
    parser.add_argument(
        "--episodes", type=int, default=None, help="training episodes per run (default: per domain)"
    )
    parser.add_argument("--alone", type=int, default=20, help="episodes alone per final policy")
    parser.add_argument(
        "--heldout", type=int, default=10, help="held-out teacher trials per final policy"
    )
    parser.add_argument(
        "--arm",
        default=None,
        help="only this arm (e.g. CE-Opt), to split a comparison over processes",
    )
    parser.add_argument(
        "--arms",
        choices=["all", "default", "forest"],
        default="all",
        help="CE and CE-Opt with the default classifier, with a random forest, or both",
    )
    if out:
        parser.add_argument("--out", default="results/domains", help="output directory")


def main(args: argparse.Namespace) -> dict[str, Any]:
    """Run :func:`compare_on_task` for ``args.domain`` and write the report and the figure."""
    if args.domain is None:
        raise ValueError("--domain is required: highway, minigrid or minigrid-empty")
    task = domain_task(args.domain)
    episodes = args.episodes or DEFAULT_EPISODES[task.name]
    Path(args.out).mkdir(parents=True, exist_ok=True)
    arms = default_arms(task, forest=args.arms != "default")
    if args.arms == "forest":
        arms = {k: v for k, v in arms.items() if "forest" in k}
    if getattr(args, "arm", None):
        if args.arm not in arms:
            raise ValueError(f"unknown arm {args.arm!r}; expected one of {sorted(arms)}")
        arms = {args.arm: arms[args.arm]}
    seeds = list(args.seeds)
    result = compare_on_task(
        task,
        seeds=seeds,
        episodes=episodes,
        arms=arms,
        alone_episodes=args.alone,
        heldout_episodes=args.heldout,
        log=lambda line: print(line, flush=True),
        progress=Path(args.out) / f"{task.name}-runs.jsonl",
    )
    stem = task.name if args.arms == "all" else f"{task.name}-{args.arms}"
    if getattr(args, "arm", None):
        stem += "-" + "".join(c if c.isalnum() else "_" for c in args.arm)
        stem += "-" + "_".join(str(s) for s in seeds)
    paths = write_report(result, args.out, stem=stem)
    final = None
    if (
        args.arms != "forest"
        and not getattr(args, "arm", None)
        and not getattr(args, "no_figures", False)
    ):
        final = run_cba(task, default_arms(task, False)["CE-Opt"], episodes=episodes, seed=0).policy
    if final is not None:
        try:
            paths.append(plot_choice_map(task, final, Path(args.out) / f"{task.name}_choices.png"))
        except ImportError as exc:  # pragma: no cover - without matplotlib
            print(f"no figure: {exc}")
    for p in paths:
        print(f"wrote {p}")
    return result


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    main(parser.parse_args())
