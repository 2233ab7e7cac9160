"""Which option-class method covers the conflict and nothing else, on the Table I protocol.

Every method is a set of parts of :func:`~choicelfd.paper_policy` passed to *both* arms through
:attr:`~choicelfd.experiments.Table1Config.policy_params` (so a classifier switch such as
:class:`~choicelfd.classifiers.adaptive.AdaptiveGMMClassifier` changes CE too, and CE stays an
honest baseline). For each method and library seed the study runs the Table I protocol and keeps,
per arm: the strict complete rate, the behavioural complete rate, the demonstrations, the final
pass's wrong autonomous share, the closed-loop success and the choice-set fidelity on held-out
teacher trials (precision of the offered choices against the oracle's valid and tolerated
actions, recall, invalid offers, held-out wrong actions: :data:`FIDELITY_KEYS`).
:func:`plot_frontier` draws complete rate against closed-loop success
(``docs/figures/frontier.png``), :func:`plot_fidelity` precision against both
(``docs/figures/fidelity_frontier.png``).

Development seeds and confirmation seeds are kept apart (:data:`DEV_SEEDS`, :data:`CONFIRM_SEEDS`,
:data:`FRESH_SEEDS`): methods and their parameters were chosen on the first and only reported on
the others; the fresh seeds were first run once the library's default was fixed.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from choicelfd.choice import (
    ClassifierAction,
    ClassShares,
    LocalPosterior,
    NearestDemonstrations,
    NeighbourShares,
)
from choicelfd.classifiers.adaptive import AdaptiveGMMClassifier
from choicelfd.data.library import TrialLibrary
from choicelfd.experiments.runner import progress_bar
from choicelfd.experiments.table1 import Table1Config, run_table1
from choicelfd.options import Algorithm1Options, ChoiceOptions, InseparableOptions
from choicelfd.presets import library_parts
from choicelfd.thresholds import PaperThresholds

__all__ = [
    "CONFIRM_SEEDS",
    "DEV_SEEDS",
    "FIDELITY_KEYS",
    "FRESH_SEEDS",
    "METHODS",
    "MethodResult",
    "plot_fidelity",
    "plot_frontier",
    "run_study",
    "run_whole_library",
]

logger = logging.getLogger(__name__)

#: Library seeds the methods were developed on.
DEV_SEEDS: tuple[int, ...] = (1, 2, 3)
#: Library seeds held out for confirmation: the default seed and five more.
CONFIRM_SEEDS: tuple[int, ...] = (0, 10, 11, 12, 13, 14)
#: Library seeds first run once the library's default method was fixed (nothing changed after).
FRESH_SEEDS: tuple[int, ...] = (20, 21, 22, 23, 24, 25)

Params = tuple[tuple[str, Any], ...]

#: Algorithm 1's finder replaced by the inseparable test, the rest as the paper.
_INSEP: Params = (("options", InseparableOptions(split=False)),)
_ADAPT: Params = (("classifier", AdaptiveGMMClassifier()),)


def _split(k: int = 12, **options: Any) -> Params:
    """The library's default parts (``ConfidencePolicy()``), with neighbourhoods of ``k``."""
    return (
        ("options", InseparableOptions(k, **options)),
        ("choice", NeighbourShares(k)),
        ("novel", NearestDemonstrations(k)),
    )


def _with(params: Params, **parts: Any) -> Params:
    return (*(p for p in params if p[0] not in parts), *parts.items())


#: The methods compared: name -> set_params arguments of the paper's policy (both arms).
METHODS: dict[str, Params] = {
    "literal": (),
    "conflict": (("options__members", "conflict"),),
    "both+grow": (("options", Algorithm1Options(members="both", growth=True, passes=3)),),
    "inseparable": _INSEP,
    "inseparable, no ring": (("options", InseparableOptions(split=False, ring=False)),),
    "inseparable, all actions": (("options", InseparableOptions(throughout=None, split=False)),),
    "inseparable, no absorb": (("options", InseparableOptions(split=False, absorb=False)),),
    "inseparable, 2 passes": (("options", InseparableOptions(split=False, passes=2)),),
    "inseparable, alpha=0.2": (("options", InseparableOptions(alpha=0.2, split=False)),),
    "inseparable, k=8": (("options", InseparableOptions(8, split=False)),),
    "inseparable, k=20": (("options", InseparableOptions(20, split=False)),),
    "inseparable, local weights": _with(_INSEP, choice=LocalPosterior()),
    "inseparable, local, novel by neighbours": _with(
        _INSEP, choice=LocalPosterior(), novel=NearestDemonstrations()
    ),
    "split": _split(),
    "split, not split": _split(split=False),
    "split, local weights": _with(_split(), choice=LocalPosterior()),
    "split, class weights": _with(_split(), choice=ClassShares()),
    "split, novel by classifier": _with(_split(), novel=ClassifierAction()),
    "split, k=8": _split(8),
    "split, k=20": _split(20),
    "split, alpha=0.2": _split(alpha=0.2),
    "split, novelty 0.75": (*_split(), ("distance_multiplier", 0.75)),
    "split, novelty 1.5": (*_split(), ("distance_multiplier", 1.5)),
    "literal + adaptive GMM": _ADAPT,
    "inseparable + adaptive GMM": (*_INSEP, *_ADAPT),
    # The library's whole default (``reproduce --method library``: scaled features, the classifier
    # chosen by cross-validation, the between-trial novelty radius), then its option finder with
    # one piece of evidence changed at a time.
    "library": library_parts(),
    "library, confirm=None": library_parts(confirm=None),
    "library, forest only": library_parts(confirm="forest"),
    "library, same place only": library_parts(confirm="coincide"),
    "library, no corrections": library_parts(corrections=False),
    "library, local test alone": library_parts(confirm=None, corrections=False),
    "library, not split": library_parts(split=False),
    # The thresholds of the paper (in sample) under the library's other parts, and the
    # region-gradient finder in place of the inseparable regions.
    "library, in-sample thresholds": _with(library_parts(), thresholds=PaperThresholds()),
    "library, choice finder": _with(library_parts(), options=ChoiceOptions()),
}

#: The choice-set fidelity figures a row carries per arm, from
#: :data:`~choicelfd.experiments.table1.FIDELITY` (``None`` when the run skipped the held-out
#: trials, or no final policy offered a choice: precision has no denominator).
FIDELITY_KEYS: dict[str, str] = {
    "precision": "precision",
    "precision_tolerated": "precision_tolerated",
    "recall": "recall",
    "invalid": "invalid_offer_share",
    "heldout_wrong": "wrong_share",
    "heldout_wrong_tolerated": "wrong_share_tolerated",
}


def _fidelity(arm: Mapping[str, Any], key: str) -> float | None:
    value = arm.get("fidelity", {}).get(FIDELITY_KEYS[key], {}).get("mean")
    return None if value is None or not np.isfinite(value) else float(value)


@dataclass(frozen=True)
class MethodResult:
    """One method on one library seed: the two arms' summaries (see :func:`summarize`)."""

    method: str
    seed: int
    strictness: str
    arms: Mapping[str, Mapping[str, Any]]

    def row(self) -> dict[str, Any]:
        """A flat JSON-ready row."""
        ce, opt = self.arms["CE"], self.arms["CE-Opt"]
        return {
            "method": self.method,
            "seed": self.seed,
            "strictness": self.strictness,
            "n": opt["n"],
            "ce_complete": ce["complete_rate"],
            "opt_complete": opt["complete_rate"],
            "ce_behavioural": ce["behavioural_complete_rate"],
            "opt_behavioural": opt["behavioural_complete_rate"],
            "ce_total": ce["total"]["mean"],
            "opt_total": opt["total"]["mean"],
            "ce_success": ce["closed_loop_success"]["mean"],
            "opt_success": opt["closed_loop_success"]["mean"],
            "ce_wrong": ce["final_wrong"]["mean"],
            "opt_wrong": opt["final_wrong"]["mean"],
            "opt_misclassified": opt["misclassified"],
            "opt_options": opt["options"],
            **{
                f"{p}_{k}": _fidelity(a, k)
                for p, a in (("ce", ce), ("opt", opt))
                for k in FIDELITY_KEYS
            },
        }


def _summ(res: Any) -> dict[str, dict[str, Any]]:
    arms = {k: dict(v) for k, v in res.arms.items()}
    for arm in arms:
        evs = res.arm(arm)
        arms[arm]["misclassified"] = float(np.mean([e.misclassified for e in evs]))
        names: dict[str, int] = {}
        for e in evs:
            for o in e.option_classes:
                names[o] = names.get(o, 0) + 1
        arms[arm]["options"] = names
    return arms


def _method_names(methods: Sequence[str] | None) -> list[str]:
    """``methods`` (all of :data:`METHODS` for ``None``), each checked to be one of them."""
    names = list(METHODS) if methods is None else list(methods)
    for m in names:
        if m not in METHODS:
            raise ValueError(f"method {m!r} is unknown; expected one of {list(METHODS)}")
    return names


def run_study(
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEV_SEEDS,
    *,
    evaluations: int = 10,
    strictness: str = "lenient",
    closed_loop_episodes: int = 20,
    jobs: int = 2,
    progress: bool | None = None,
    inconsistency: float = 1.0,
) -> list[MethodResult]:
    """Run the Table I protocol for each method and library seed.

    Parameters
    ----------
    methods : sequence of str, optional
        Keys of :data:`METHODS`; all by default.
    seeds : sequence of int, default DEV_SEEDS
    evaluations : int, default 10
        Trial orders per arm and seed (the paper: 20).
    strictness : {"lenient", "strict"}
    closed_loop_episodes : int, default 20
    jobs : int, default 2
    progress : bool or None, default None
        Report the runs done on standard error (see
        :func:`~choicelfd.experiments.runner.progress_bar`).
    inconsistency : float, default 1.0
        The recording teacher's (0: a consistent teacher, with no choice of its own).

    Returns
    -------
    list of MethodResult
    """
    names = _method_names(methods)
    out = []
    bar = progress_bar(len(seeds) * len(names), "study-options (method x seed)", progress)
    for seed in seeds:
        library = None
        for m in names:
            cfg = Table1Config(
                seed=int(seed),
                evaluations=evaluations,
                strictness=strictness,
                closed_loop_episodes=closed_loop_episodes,
                inconsistency=inconsistency,
                policy_params=METHODS[m],
            )
            library = cfg.record() if library is None else library
            res = run_table1(cfg, library=library, jobs=jobs, progress=False)
            out.append(MethodResult(m, int(seed), strictness, _summ(res)))
            logger.info("%s seed %d: %s", m, seed, out[-1].row())
            bar.update()
    bar.close()
    return out


def run_whole_library(
    methods: Sequence[str] | None = None,
    seeds: Sequence[int] = DEV_SEEDS,
    *,
    inconsistency: float = 1.0,
    heldout_episodes: int = 20,
) -> list[dict[str, Any]]:
    """Each method's option classes with every demonstration the teacher gave: no CE protocol.

    The CE-Opt policy of each method is fitted on the whole recorded library of each seed
    (every step of every trial, the trials as ``groups``, no corrections: a recording has
    none) and judged on the same held-out trials as the Table I protocol's final policies.
    What it finds there is what the method makes of the evidence; the Table I protocol's
    final policies hold only the demonstrations the robot asked for.

    Parameters
    ----------
    methods : sequence of str, optional
        Keys of :data:`METHODS`; all by default.
    seeds : sequence of int, default DEV_SEEDS
    inconsistency : float, default 1.0
        The recording teacher's (0: a consistent teacher, with no choice of its own).
    heldout_episodes : int, default 20

    Returns
    -------
    list of dict
        Per method and seed: ``method``, ``seed``, ``inconsistency``, ``n`` (demonstrations),
        ``option_share`` (of the demonstrations in an option class), ``options`` (name: points)
        and the :class:`~choicelfd.tasks.ChoiceFidelity` figures.
    """
    from choicelfd.tasks import run_on_teacher

    names = _method_names(methods)
    _check_count(heldout_episodes, "heldout_episodes")
    rows = []
    for seed in seeds:
        base = Table1Config(seed=int(seed), inconsistency=inconsistency)
        library = base.record()
        assert isinstance(library, TrialLibrary)  # the paper's domain records the one library
        X, trials = library.states, library.trial_indices
        y = [s.action for t in library for s in t.steps]
        task = base.heldout_task(library)
        for m in names:
            cfg = Table1Config(
                seed=int(seed), inconsistency=inconsistency, policy_params=METHODS[m]
            )
            policy = cfg.policy("CE-Opt", int(seed)).fit(X, y, groups=trials)
            _, fidelity = run_on_teacher(policy, task, heldout_episodes, cfg.heldout_seed())
            assert fidelity is not None  # a policy was given
            options = {o.name: len(o.indices) for o in policy.option_classes_}
            rows.append(
                {
                    "method": m,
                    "seed": int(seed),
                    "inconsistency": float(inconsistency),
                    "n": len(y),
                    "option_share": sum(options.values()) / len(y),
                    "options": options,
                    **{k: _finite(v) for k, v in fidelity.to_dict().items()},
                }
            )
            logger.info("whole library, %s seed %d: %s", m, seed, rows[-1])
    return rows


def _check_count(value: Any, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive int; got {value!r}")


def _finite(value: Any) -> Any:
    return None if isinstance(value, float) and not np.isfinite(value) else value


def whole_library_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """:func:`run_whole_library`'s rows as a Markdown table, one line per method and seed."""
    lines = [
        "| method | seed | teacher inconsistency | demonstrations | in option classes "
        "| precision vs valid / tolerated | recall | steps offering an invalid action "
        "| held-out wrong, strict / lenient |",
        "|" + "---|" * 9,
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['seed']} | {r['inconsistency']:g} | {r['n']} | "
            f"{r['option_share']:.1%} | {_num(r['precision'], '.2f')} / "
            f"{_num(r['precision_tolerated'], '.2f')} | {_num(r['recall'], '.2f')} | "
            f"{_num(r['invalid_offer_share'], '.1%')} | {_num(r['wrong_share'], '.1%')} / "
            f"{_num(r['wrong_share_tolerated'], '.1%')} |"
        )
    return "\n".join(lines)


def aggregate(results: Sequence[MethodResult]) -> list[dict[str, Any]]:
    """Per method: the rows' means over seeds (each seed weighted by its evaluations)."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        by.setdefault(r.method, []).append(r.row())
    rows = []
    keys = (
        "ce_complete",
        "opt_complete",
        "ce_behavioural",
        "opt_behavioural",
        "ce_total",
        "opt_total",
        "ce_success",
        "opt_success",
        "ce_wrong",
        "opt_wrong",
        "opt_misclassified",
    )
    for m, rs in by.items():
        w = np.array([r["n"] for r in rs], dtype=float)
        row: dict[str, Any] = {"method": m, "seeds": [r["seed"] for r in rs], "n": int(w.sum())}
        for k in keys:
            row[k] = float(np.average([r[k] for r in rs], weights=w))
        for k in (f"{p}_{f}" for p in ("ce", "opt") for f in FIDELITY_KEYS):
            # Rows written before the study measured fidelity, or runs that skipped it, lack it.
            have = [(r[k], n) for r, n in zip(rs, w, strict=True) if r.get(k) is not None]
            row[k] = (
                float(np.average([v for v, _ in have], weights=[n for _, n in have]))
                if have
                else None
            )
        rows.append(row)
    return rows


def _num(value: float | None, fmt: str) -> str:
    return "–" if value is None else format(value, fmt)


def markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The aggregated rows as a Markdown table (fidelity columns where the rows have them)."""
    fidelity = any(r.get("opt_precision_tolerated") is not None for r in rows)
    head = (
        "| method | complete CE | complete CE-Opt | behavioural CE / CE-Opt | demos CE / CE-Opt "
        "| closed-loop CE / CE-Opt | wrong autonomous CE / CE-Opt | misclassified (CE-Opt) |"
    )
    if fidelity:
        head += (
            " precision vs valid / tolerated (CE-Opt) | recall (CE-Opt) "
            "| steps offering an invalid action (CE-Opt) "
            "| held-out wrong, strict / lenient (CE-Opt) |"
        )
    lines = [head, "|" + "---|" * (12 if fidelity else 8)]
    for r in rows:
        line = (
            f"| {r['method']} | {r['ce_complete']:.0%} | {r['opt_complete']:.0%} | "
            f"{r['ce_behavioural']:.0%} / {r['opt_behavioural']:.0%} | "
            f"{r['ce_total']:.1f} / {r['opt_total']:.1f} | "
            f"{r['ce_success']:.0%} / {r['opt_success']:.0%} | "
            f"{r['ce_wrong']:.1%} / {r['opt_wrong']:.1%} | {r['opt_misclassified']:.1f} |"
        )
        if fidelity:
            line += (
                f" {_num(r.get('opt_precision'), '.2f')} / "
                f"{_num(r.get('opt_precision_tolerated'), '.2f')} | "
                f"{_num(r.get('opt_recall'), '.2f')} | {_num(r.get('opt_invalid'), '.1%')} | "
                f"{_num(r.get('opt_heldout_wrong'), '.1%')} / "
                f"{_num(r.get('opt_heldout_wrong_tolerated'), '.1%')} |"
            )
        lines.append(line)
    return "\n".join(lines)


#: The methods :func:`plot_frontier` names; the others are drawn unlabelled.
HIGHLIGHT: tuple[str, ...] = ("literal", "inseparable", "inseparable, local weights", "split")


def plot_frontier(
    rows_by_set: Mapping[str, Sequence[Mapping[str, Any]]],
    path: str | Path,
    highlight: Sequence[str] = HIGHLIGHT,
) -> Path:
    """Complete rate (CE-Opt, strict) against closed-loop success, one point per method and set.

    The methods in ``highlight`` are drawn large and named; every other method and parameter
    setting is a small unlabelled point of its set (their numbers are in the rows). CE appears
    once per set, from the ``"literal"`` rows (its arm does not depend on the option method).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6))
    markers = ("o", "s", "^", "D", "v", "P")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    xs_all: list[float] = []
    for n, ((label, rows), mk) in enumerate(zip(rows_by_set.items(), markers, strict=False)):
        colour = colours[n % len(colours)]
        rest = [r for r in rows if r["method"] not in highlight]
        ax.scatter(
            [r["opt_success"] for r in rest],
            [r["opt_complete"] for r in rest],
            marker=mk,
            s=18,
            color=colour,
            alpha=0.45,
            label=f"CE-Opt, {label}: other methods and parameters",
        )
        for r in rows:
            if r["method"] not in highlight:
                continue
            x, y = r["opt_success"], r["opt_complete"]
            ax.scatter([x], [y], marker=mk, s=70, color=colour, edgecolors="k")
            ax.annotate(r["method"], (x, y), fontsize=7, xytext=(4, 3), textcoords="offset points")
        ce = [r for r in rows if r["method"] == "literal"]
        ax.scatter(
            [r["ce_success"] for r in ce],
            [r["ce_complete"] for r in ce],
            marker=mk,
            s=50,
            facecolors="none",
            edgecolors=colour,
            label=f"CE (no option classes), {label}",
        )
        xs_all += [r["opt_success"] for r in rows] + [r["ce_success"] for r in ce]
    ax.axhline(0.8, ls=":", c="g")
    ax.axvline(0.9, ls=":", c="g")
    ax.set_xlabel("closed-loop success of the final policies")
    ax.set_ylabel("strictly complete (every threshold 0)")
    lo = min(xs_all, default=0.0)
    ax.set_xlim(max(0.0, lo - 0.03), 1.0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("Completeness against safety (dotted: the targets; large points named)")
    ax.legend(fontsize=7, loc="center left")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


#: The methods :func:`plot_fidelity` names; the others are drawn unlabelled.
FIDELITY_HIGHLIGHT: tuple[str, ...] = (
    "literal",
    "split",
    "library",
    "library, confirm=None",
    "library, local test alone",
)

#: :func:`plot_fidelity`'s panels: the figure against precision, its axis label and target.
_FIDELITY_PANELS: tuple[tuple[str, str, float], ...] = (
    ("opt_complete", "strictly complete (every threshold 0)", 0.8),
    ("opt_success", "closed-loop success of the final policies", 0.95),
    ("opt_recall", "recall (several valid: several offered)", 0.8),
)


def plot_fidelity(
    rows_by_set: Mapping[str, Sequence[Mapping[str, Any]]],
    path: str | Path,
    highlight: Sequence[str] = FIDELITY_HIGHLIGHT,
) -> Path:
    """Choice-set precision (CE-Opt, against the tolerated set) against completeness,
    closed-loop success and recall: one point per method and seed set.

    The methods in ``highlight`` each have a colour; every other method and setting is a small
    grey point. The marker is the seed set. Rows without fidelity (written before the study
    measured it, or run without held-out trials) and methods whose final policies never offered
    a choice (precision undefined) are left out. Dotted lines: the targets (precision 0.9;
    complete 0.8, alone 0.95, recall 0.8).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(1, len(_FIDELITY_PANELS), figsize=(15, 5.4))
    markers = ("o", "s", "^", "D", "v", "P")
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = {m: cycle[i % len(cycle)] for i, m in enumerate(highlight)}
    kept = [
        [r for r in rows if r.get("opt_precision_tolerated") is not None]
        for rows in rows_by_set.values()
    ]
    for rows, mk in zip(kept, markers, strict=False):
        for r in rows:
            named = r["method"] in colours
            for ax, (key, _, _) in zip(axes, _FIDELITY_PANELS, strict=True):
                ax.scatter(
                    [r["opt_precision_tolerated"]],
                    [r[key]],
                    marker=mk,
                    s=70 if named else 22,
                    color=colours.get(r["method"], "#999999"),
                    edgecolors="k" if named else "none",
                    alpha=1.0 if named else 0.6,
                    zorder=3 if named else 2,
                )
    points = [r for rows in kept for r in rows]
    lo = min((r["opt_precision_tolerated"] for r in points), default=0.0)
    for n, (ax, (key, ylabel, target)) in enumerate(zip(axes, _FIDELITY_PANELS, strict=True)):
        ax.axvline(0.9, ls=":", c="g")
        ax.axhline(target, ls=":", c="g")
        ax.set_xlabel("precision of the offered choices (CE-Opt, against the tolerated set)")
        ax.set_ylabel(ylabel)
        ax.set_xlim(max(0.0, lo - 0.05), 1.01)
        ys = [r[key] for r in points]
        ax.set_ylim(max(0.0, min(ys, default=0.0) - 0.05) if n == 1 else -0.02, 1.02)
        ax.grid(alpha=0.3)
    method_handles = [
        Line2D([], [], marker="o", ls="", color=c, markeredgecolor="k", label=m)
        for m, c in colours.items()
    ]
    method_handles.append(
        Line2D([], [], marker="o", ls="", color="#999999", label="other settings")
    )
    set_handles = [
        Line2D([], [], marker=mk, ls="", color="white", markeredgecolor="k", label=label)
        for label, mk in zip(rows_by_set, markers, strict=False)
    ]
    axes[0].legend(handles=method_handles, fontsize=7, loc="lower left", title="method")
    axes[2].legend(handles=set_handles, fontsize=7, loc="upper left", title="seed set")
    fig.suptitle(
        "Option classes against the task's valid actions (CE-Opt final policies, Table I "
        "protocol, held-out teacher trials; dotted: the targets)"
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def load_rows(path: str | Path) -> list[dict[str, Any]]:
    """Read the per-seed rows :func:`save` wrote and aggregate them by method."""
    raw = json.loads(Path(path).read_text())
    results = [MethodResult(r["method"], r["seed"], r["strictness"], _arms_of_row(r)) for r in raw]
    return aggregate(results)


def _arms_of_row(r: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    def arm(prefix: str) -> dict[str, Any]:
        return {
            "n": r["n"],
            "complete_rate": r[f"{prefix}_complete"],
            "behavioural_complete_rate": r[f"{prefix}_behavioural"],
            "total": {"mean": r[f"{prefix}_total"]},
            "closed_loop_success": {"mean": r[f"{prefix}_success"]},
            "final_wrong": {"mean": r[f"{prefix}_wrong"]},
            "misclassified": r["opt_misclassified"],
            "options": r["opt_options"] if prefix == "opt" else {},
            "fidelity": {
                name: {"mean": r.get(f"{prefix}_{key}")} for key, name in FIDELITY_KEYS.items()
            },
        }

    return {"CE": arm("ce"), "CE-Opt": arm("opt")}


def save(results: Sequence[MethodResult], path: str | Path) -> Path:
    """Write the per-seed rows as JSON."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([r.row() for r in results], indent=1, default=str))
    return path


def add_study_options(sub: Any) -> Any:
    """The ``choicelfd study-options`` subcommand: this study, from the command line."""
    from choicelfd._cli_options import add_jobs, add_seeds

    p = sub.add_parser(
        "study-options",
        help="compare option-class methods on the Table I protocol and plot the "
        "completeness/safety frontier",
        description="Run the Table I protocol for each option-class method (both arms get the "
        "method's policy parameters) on each library seed, print the aggregated rows as "
        "Markdown, and optionally save the per-seed rows and the frontier plot. With --from, "
        "aggregate and plot saved rows instead of running.",
    )
    p.add_argument(
        "--methods",
        default=None,
        help="';'-separated method names (default: all of " + "; ".join(METHODS) + ")",
    )
    add_seeds(
        p,
        ",".join(map(str, DEV_SEEDS)),
        "library seeds, by default the development seeds (the confirmation seeds are "
        f"{','.join(map(str, CONFIRM_SEEDS))} and {','.join(map(str, FRESH_SEEDS))})",
    )
    p.add_argument("--evaluations", type=int, default=10, help="random trial orders per seed")
    p.add_argument(
        "--closed-loop-episodes",
        type=int,
        default=20,
        help="episodes each final policy walks alone (0 skips)",
    )
    p.add_argument(
        "--strictness",
        choices=("lenient", "strict"),
        default="lenient",
        help="what the replaying teacher corrects",
    )
    add_jobs(p)
    p.add_argument("--out", default=None, help="write the per-seed rows to this JSON file")
    p.add_argument(
        "--plot", default=None, help="save the frontier plot to this PNG (needs matplotlib)"
    )
    p.add_argument(
        "--whole-library",
        action="store_true",
        help="instead of the Table I protocol, fit each method's CE-Opt policy on every "
        "demonstration of each seed's library and judge it on the held-out trials",
    )
    p.add_argument(
        "--inconsistency",
        type=float,
        default=1.0,
        help="the recording teacher's inconsistency (1: the paper's teacher, 0: consistent)",
    )
    p.add_argument(
        "--fidelity-plot",
        default=None,
        help="save the precision frontier (precision against completeness, closed-loop success "
        "and recall) to this PNG (needs matplotlib)",
    )
    p.add_argument(
        "--from",
        dest="from_json",
        action="append",
        default=None,
        metavar="LABEL=FILE",
        help="no new runs: aggregate and plot saved rows (repeat for several seed sets)",
    )
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress report (otherwise a bar on a terminal, a line every 20 s elsewhere)",
    )
    return _run_study_options


def _run_study_options(args: Any) -> int:
    for flag, value in (("--plot", args.plot), ("--fidelity-plot", args.fidelity_plot)):
        if value:
            from choicelfd._extras import require

            require("matplotlib", flag)  # before the runs, not after them
    if args.from_json:
        sets = {}
        for item in args.from_json:
            label, _, file = item.partition("=")
            if not file:
                raise ValueError(f"--from expects LABEL=FILE; got {item!r}")
            sets[label] = load_rows(file)
            print(f"## {label}\n\n{markdown(sets[label])}\n")
        if args.plot:
            print(f"wrote {plot_frontier(sets, args.plot)}")
        if args.fidelity_plot:
            print(f"wrote {plot_fidelity(sets, args.fidelity_plot)}")
        return 0
    methods = None if args.methods is None else [m.strip() for m in args.methods.split(";")]
    seeds = list(args.seeds)
    if args.whole_library:
        rows_w = run_whole_library(methods, seeds, inconsistency=args.inconsistency)
        print(whole_library_markdown(rows_w))
        if args.out:
            path = Path(args.out)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(rows_w, indent=1))
            print(f"wrote {path}")
        return 0
    results = run_study(
        methods,
        seeds,
        evaluations=args.evaluations,
        strictness=args.strictness,
        closed_loop_episodes=args.closed_loop_episodes,
        jobs=args.jobs,
        progress=not args.no_progress,
        inconsistency=args.inconsistency,
    )
    rows = aggregate(results)
    print(markdown(rows))
    if args.out:
        print(f"wrote {save(results, args.out)}")
    if args.plot:
        print(f"wrote {plot_frontier({args.strictness: rows}, args.plot)}")
    if args.fidelity_plot:
        print(f"wrote {plot_fidelity({args.strictness: rows}, args.fidelity_plot)}")
    return 0
