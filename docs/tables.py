"""The generated tables of the README and the docs, from the committed result files.

The README's results table comes from the two Table I runs ``choicelfd reproduce`` wrote into
docs/figures/table1.json (the paper's method) and docs/figures/library/table1.json
(``--method library``); the study tables of docs/research/option-methods.md from the rows in
docs/figures/frontier_*.json, fidelity_*.json and whole_library_*.json.

Run from the repository root: ``.venv/bin/python docs/tables.py`` prints every table; paste a
changed one into its page. ``tests/test_readme_figures.py`` checks that the README and the page
hold each table exactly as generated here, so every figure in a table has one source.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from choicelfd.experiments.research import load_rows
from choicelfd.experiments.table1 import PAPER

FIGURES = Path(__file__).resolve().parent / "figures"

#: The README's results table: a row label per committed Table I run (``table1.json``).
TABLE1_RUNS: dict[str, str] = {
    "the paper's method (`choicelfd reproduce`)": "table1.json",
    "the library's default (`--method library`)": "library/table1.json",
}

#: The seed sets, as the option-methods page heads them, and their rows.
SETS: dict[str, str] = {
    "1–3 (8)": "frontier_dev.json",
    "0 (20)": "frontier_seed0.json",
    "10–14 (6)": "frontier_confirm.json",
    "20–25 (20)": "frontier_fresh.json",
}

#: The ablation table: a row's label and the study methods its cells show.
ABLATIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("literal (paper)", ("literal",)),
    ("conflict (a differently labelled neighbour within the linking radius)", ("conflict",)),
    ("inseparable, class weights (the first new method)", ("inseparable",)),
    ("inseparable, all actions kept (no throughout test)", ("inseparable, all actions",)),
    ("inseparable, local weights (the previous default)", ("inseparable, local weights",)),
    ("**default**: inseparable, split, neighbours", ("split",)),
    ("default, not split", ("split, not split",)),
    ("default, local weights", ("split, local weights",)),
    ("default, class weights (the paper's)", ("split, class weights",)),
    ("default, novel states by the classifier", ("split, novel by classifier",)),
    ("default, k = 8 / k = 20 neighbours", ("split, k=8", "split, k=20")),
    ("default, α = 0.2", ("split, alpha=0.2",)),
    ("default, novelty 0.75 / 1.5", ("split, novelty 0.75", "split, novelty 1.5")),
    ("inseparable + `AdaptiveGMMClassifier`", ("inseparable + adaptive GMM",)),
)


#: The fidelity study's seed sets (``study-options`` rows with choice-set fidelity).
FIDELITY_SETS: dict[str, str] = {
    "1–3 (8)": "fidelity_dev.json",
    "0 (20)": "fidelity_seed0.json",
    "50–54 (4)": "fidelity_fresh.json",
    "60 (20)": "fidelity_fresh60.json",
}

#: The fidelity table: a row's label and its study method.
FIDELITY_ROWS: tuple[tuple[str, str], ...] = (
    ("literal Algorithm 1 (the paper's)", "literal"),
    ("inseparable, split, neighbours, on the paper's features", "split"),
    ("**library default** (`--method library`)", "library"),
    ("library, no confirmation (`confirm=None`)", "library, confirm=None"),
    ("library, the forest's test alone (`confirm='forest'`)", "library, forest only"),
    ("library, the same-place test alone (`confirm='coincide'`)", "library, same place only"),
    ("library, corrections not read (`corrections=False`)", "library, no corrections"),
    ("library, the local test alone", "library, local test alone"),
)

#: The whole-library rows (``study-options --whole-library``) and how the page heads them.
WHOLE_SETS: dict[str, str] = {
    "1–3": "whole_library_dev.json",
    "0": "whole_library_seed0.json",
    "50–54": "whole_library_fresh.json",
    "1–3, consistent": "whole_library_consistent_dev.json",
    "50–54, consistent": "whole_library_consistent_fresh.json",
}


def load_sets(figures: Path = FIGURES) -> dict[str, dict[str, dict[str, Any]]]:
    """Per seed set: the aggregated rows of each method (``research.load_rows``)."""
    return {
        label: {r["method"]: r for r in load_rows(figures / name)} for label, name in SETS.items()
    }


def _pct(x: float) -> str:
    return f"{x:.0%}"


def methods_table(sets: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> str:
    """The paper, the literal Algorithm 1 and the library default on every seed set."""
    ce, opt = PAPER["CE"], PAPER["CE-Opt"]
    lines = [
        "| method | seeds (orders each) | complete CE / CE-Opt | demonstrations CE / CE-Opt "
        "| closed loop CE / CE-Opt | wrong autonomous CE-Opt |",
        "|---|---|---|---|---|---|",
        f"| paper | – | {_pct(ce['complete_rate'])} / {_pct(opt['complete_rate'])} | "
        f"{ce['total']['mean']:.0f} / {opt['total']['mean']:.0f} | – | – |",
    ]
    for name, method, bold in (
        ("literal Algorithm 1 (`choicelfd reproduce`)", "literal", False),
        ("**library option classes** (inseparable, split, neighbours)", "split", True),
    ):
        for i, (label, rows) in enumerate(sets.items()):
            r = rows[method]

            def b(text: str, bold: bool = bold) -> str:
                return f"**{text}**" if bold else text

            lines.append(
                f"| {name if i == 0 else ''} | {label} | "
                f"{_pct(r['ce_complete'])} / {b(_pct(r['opt_complete']))} | "
                f"{r['ce_total']:.1f} / {r['opt_total']:.1f} | "
                f"{_pct(r['ce_success'])} / {b(_pct(r['opt_success']))} | "
                f"{r['opt_wrong']:.1%} |"
            )
    return "\n".join(lines).replace("|  |", "| |")


def ablation_table(sets: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> str:
    """Each cell: complete CE-Opt / closed loop CE-Opt, per method and seed set."""
    lines = ["| method | " + " | ".join(sets) + " |", "|---" * (len(sets) + 1) + "|"]
    for label, methods in ABLATIONS:
        bold = label.startswith("**")
        cells = []
        for rows in sets.values():
            if not all(m in rows for m in methods):
                cells.append("–")
                continue
            cell = ", ".join(
                f"{_pct(rows[m]['opt_complete'])} / {_pct(rows[m]['opt_success'])}" for m in methods
            )
            cells.append(f"**{cell}**" if bold else cell)
        if label.startswith("default, novelty"):
            label += f" ({_demos(sets, methods)} demonstrations)"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _demos(sets: Mapping[str, Mapping[str, Mapping[str, Any]]], methods: Sequence[str]) -> str:
    """The range of CE-Opt's demonstrations of each method over the sets that ran it."""
    parts = []
    for m in methods:
        totals = [rows[m]["opt_total"] for rows in sets.values() if m in rows]
        lo, hi = round(min(totals)), round(max(totals))
        parts.append(f"{lo}" if lo == hi else f"{lo}–{hi}")
    return " / ".join(parts)


def fidelity_table(figures: Path = FIGURES) -> str:
    """Per method and seed set: CE-Opt's held-out precision against the tolerated set, recall,
    strict completeness, success alone and demonstrations (Table I protocol)."""
    sets = {
        label: {r["method"]: r for r in load_rows(figures / name)}
        for label, name in FIDELITY_SETS.items()
    }
    lines = [
        "| method | " + " | ".join(sets) + " |",
        "|---" * (len(sets) + 1) + "|",
    ]
    for label, method in FIDELITY_ROWS:
        cells = []
        for rows in sets.values():
            r = rows.get(method)
            if r is None:
                cells.append("–")
                continue
            p = r["opt_precision_tolerated"]
            cells.append(
                f"{'–' if p is None else f'{p:.2f}'} / {r['opt_recall']:.2f} / "
                f"{_pct(r['opt_complete'])} / {_pct(r['opt_success'])} / {r['opt_total']:.1f}"
            )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    ce = [rows["library"] for rows in sets.values()]
    lines.append(
        "| CE with the library's parts (no option class) | "
        + " | ".join(
            f"– / {r['ce_recall']:.2f} / {_pct(r['ce_complete'])} / {_pct(r['ce_success'])} / "
            f"{r['ce_total']:.1f}"
            for r in ce
        )
        + " |"
    )
    return "\n".join(lines)


def whole_library_table(figures: Path = FIGURES) -> str:
    """Per method: the whole-library fits' precision against the valid / tolerated set,
    recall and share of the demonstrations in option classes, per seed set (seed means)."""
    import json

    sets = {label: json.loads((figures / name).read_text()) for label, name in WHOLE_SETS.items()}
    methods = list(dict.fromkeys(r["method"] for rows in sets.values() for r in rows))
    lines = ["| method | " + " | ".join(sets) + " |", "|---" * (len(sets) + 1) + "|"]
    for m in methods:
        cells = []
        for rows in sets.values():
            rs = [r for r in rows if r["method"] == m]

            def mean(key: str, rs: list[dict[str, Any]] = rs) -> str:
                vals = [r[key] for r in rs if r[key] is not None]
                return f"{sum(vals) / len(vals):.2f}" if vals else "–"

            share = sum(r["option_share"] for r in rs) / len(rs) if rs else None
            cells.append(
                "–"
                if not rs
                else f"{mean('precision')} / {mean('precision_tolerated')} / {mean('recall')} "
                f"/ {share:.0%}"
            )
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _mean_sd(d: Mapping[str, float], digits: int = 1) -> str:
    return f"{d['mean']:.{digits}f} ± {d['std']:.{digits}f}"


def results_table(figures: Path = FIGURES) -> str:
    """The README's one results table: the paper's Table I beside the two committed runs.

    Per arm: strictly complete, demonstrations (total, requests CE, corrections CD, in regions of
    equivalent choice OR), success alone, and on held-out trials the share of the steps it
    would take alone whose action is not valid and the recall of the choices, from each run's
    ``table1.json``.
    """
    import json

    lines = [
        "| | arm | strictly complete | demonstrations | requests (CE) | corrections (CD) "
        "| in choice regions (OR) | success alone | held-out wrong, alone | choices recalled |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for arm in ("CE", "CE-Opt"):
        paper = PAPER[arm]
        lines.append(
            f"| {'the paper (IROS 2008)' if arm == 'CE' else ''} | {arm} | "
            f"{_pct(paper['complete_rate'])} | {_mean_sd(paper['total'], 0)} | "
            f"{_mean_sd(paper['ce'], 0 if arm == 'CE' else 1)} | {_mean_sd(paper['cd'], 0)} | "
            f"{_mean_sd(paper['or'], 0)} | – | – | – |"
        )
    for label, name in TABLE1_RUNS.items():
        doc = json.loads((figures / name).read_text(encoding="utf-8"))
        for arm in ("CE", "CE-Opt"):
            a = doc["arms"][arm]
            alone = a["closed_loop_success"]
            fid = a.get("fidelity", {})
            wrong = fid.get("alone_wrong_share", {}).get("mean")
            recall = fid.get("recall", {}).get("mean")
            lines.append(
                f"| {label if arm == 'CE' else ''} | {arm} | {_pct(a['complete_rate'])} | "
                f"{_mean_sd(a['total'])} | {_mean_sd(a['ce'])} | {_mean_sd(a['cd'])} | "
                f"{_mean_sd(a['or'])} | {100 * alone['mean']:.0f}% ± {100 * alone['std']:.0f} | "
                f"{'–' if wrong is None else f'{100 * wrong:.1f}%'} | "
                f"{'–' if recall is None else f'{recall:.2f}'} |"
            )
    return "\n".join(lines).replace("|  |", "| |")


def tables(figures: Path = FIGURES) -> dict[str, str]:
    """Every generated table, by name."""
    sets = load_sets(figures)
    return {
        "results": results_table(figures),
        "methods": methods_table(sets),
        "ablations": ablation_table(sets),
        "fidelity": fidelity_table(figures),
        "whole library": whole_library_table(figures),
        "confidence": confidence_table(figures),
        "anchors": anchors_table(figures),
    }


#: The seeds of the honest-confidence page's Table I summary: the default seed and three fresh
#: ones (run once the default was fixed), each with the paper's method and the library's.
CONFIDENCE_SEEDS: tuple[int, ...] = (0, 7001, 7002, 7003)


def confidence_table(figures: Path = FIGURES) -> str:
    """The Table I protocol, 20 orders per seed, the paper's method against the library's.

    From ``calibration/table1/{paper,library}_<seed>.json`` (the ``arms`` and paired ``tests``
    of each run's ``table1.json``).
    """
    import json

    lines = [
        "| seed | method | arm | strictly complete | demonstrations | CE-Opt < CE (p) "
        "| success alone | held-out wrong, alone | choices recalled | precision vs tolerated "
        "| steps offering an invalid action |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for seed in CONFIDENCE_SEEDS:
        for method in ("paper", "library"):
            path = figures / "calibration" / "table1" / f"{method}_{seed}.json"
            doc = json.loads(path.read_text(encoding="utf-8"))
            p_total = doc["tests"]["total"]["p_value"]
            for arm in ("CE", "CE-Opt"):
                a = doc["arms"][arm]
                fid = a["fidelity"]

                def cell(key: str, pct: bool, fid: Mapping[str, Any] = fid) -> str:
                    value = fid.get(key, {}).get("mean")
                    if value is None or value != value:  # none, or NaN: nothing offered
                        return "–"
                    return f"{100 * value:.1f}%" if pct else f"{value:.2f}"

                alone = a["closed_loop_success"]
                test = "" if arm == "CE" else ("<0.001" if p_total < 0.001 else f"{p_total:.3f}")
                lines.append(
                    f"| {seed if method == 'paper' and arm == 'CE' else ''} "
                    f"| {method if arm == 'CE' else ''} | {arm} | {_pct(a['complete_rate'])} "
                    f"| {_mean_sd(a['total'])} | {test} "
                    f"| {100 * alone['mean']:.0f}% | {cell('alone_wrong_share', True)} "
                    f"| {cell('recall', False)} | {cell('precision_tolerated', False)} "
                    f"| {cell('invalid_offer_share', True)} |"
                )
    text = "\n".join(lines)
    while "|  |" in text:
        text = text.replace("|  |", "| |")
    return text + "\n"


#: The benchmark frontier's file, and the wrong rates at which the anchors table reads it.
FRONTIER = "benchmark/frontier/frontier.csv"
ANCHOR_LEVELS: tuple[float, ...] = (0.03, 0.10)
ANCHOR_METHODS: dict[str, str] = {
    "ce-opt": "CE-Opt (option classes)",
    "ce": "CE",
    "conformal": "conformal gate (KnowNo-style)",
    "thrifty": "ThriftyDAgger",
}


def anchors_table(figures: Path = FIGURES) -> str:
    """The README's method table: the fewest labels each method needed, in the benchmark's
    frontier, at a measured wrong rate of at most each of :data:`ANCHOR_LEVELS`.

    From ``benchmark/frontier/frontier.csv`` (``choicelfd benchmark --frontier``): each method
    swept over its own knob, the labels the teacher gave (demonstrations and corrections) against
    the share of held-out autonomous steps outside the valid set.
    """
    import csv

    rows = list(csv.DictReader((figures / FRONTIER).read_text(encoding="utf-8").splitlines()))
    domains = list(dict.fromkeys(r["domain"] for r in rows))
    head = " | ".join(
        f"{d}, wrong <= {100 * level:.0f}%" for d in domains for level in ANCHOR_LEVELS
    )
    lines = [f"| method | {head} |", "|---|" + "---|" * (len(domains) * len(ANCHOR_LEVELS))]
    for method, label in ANCHOR_METHODS.items():
        cells = []
        for d in domains:
            for level in ANCHOR_LEVELS:
                ok = [
                    float(r["labels"])
                    for r in rows
                    if r["domain"] == d
                    and r["method"] == method
                    and r["wrong_rate"] not in ("", "nan")
                    and float(r["wrong_rate"]) <= level
                ]
                cells.append(f"{min(ok):.0f}" if ok else "–")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    for name, text in tables().items():
        print(f"<!-- {name} -->\n{text}\n")
