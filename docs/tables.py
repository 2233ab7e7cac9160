"""The README's study tables, generated from the committed rows in docs/figures/frontier_*.json.

Run from the repository root: ``.venv/bin/python docs/tables.py`` prints every table; paste a
changed one into the README. ``tests/test_readme_figures.py`` checks that the README holds each
table exactly as generated here, and that its Table I tables are those of the committed
``table1.md`` files, so every figure in a table has one source.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from choicelfd.experiments.research import load_rows
from choicelfd.experiments.table1 import PAPER

FIGURES = Path(__file__).resolve().parent / "figures"

#: The seed sets, as the README heads them, and their rows.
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


def tables(figures: Path = FIGURES) -> dict[str, str]:
    """Every generated table, by name."""
    sets = load_sets(figures)
    return {"methods": methods_table(sets), "ablations": ablation_table(sets)}


if __name__ == "__main__":  # pragma: no cover
    for name, text in tables().items():
        print(f"<!-- {name} -->\n{text}\n")
