"""Does the stated risk hold? Policies fitted on recorded trials, judged on held-out ones.

:class:`~choicelfd.thresholds.RiskThresholds` sets the confidence thresholds so that, in states
like the demonstrated ones, at most a share ``risk`` of the robot's autonomous actions are ones
the teacher would not have given. :func:`run_calibration` checks that promise the way a user
would meet it: a library of teacher trials is recorded, the library's default policy is fitted
on its first few trials and on all of them at each risk, and each policy is then asked at every
state of held-out teacher trials (a seed of their own). Among the steps where it would have
acted alone, the share whose action the task's oracle rejects is the *measured* risk, with a
one-sided 95% binomial upper bound; the oracle only judges, no policy reads it.

The trials of a recording are exchangeable (each is drawn the same way), which is what the
thresholds rest on. Demonstrations gathered interactively, where the robot asked because it was
unsure, are not: there the out-of-sample errors are overstated and the robot asks more than the
risk alone would need (docs, "Honest confidence").
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import beta
from sklearn.base import clone

from choicelfd.policy import ConfidencePolicy
from choicelfd.tasks import Task, run_on_teacher

__all__ = [
    "RISKS",
    "CalibrationRow",
    "calibration_markdown",
    "plot_calibration",
    "run_calibration",
    "write_calibration",
]

logger = logging.getLogger(__name__)

#: The risks checked by default.
RISKS: tuple[float, ...] = (0.01, 0.02, 0.05, 0.10)


@dataclass(frozen=True)
class CalibrationRow:
    """One policy's stated risk against the risk measured on held-out trials.

    Attributes
    ----------
    domain : str
    seed : int
    trials : int
        Recorded trials the policy was fitted on (the first ones of the library).
    demonstrations : int
    risk : float
        The stated risk (``thresholds__risk``).
    steps, alone : int
        Held-out steps, and those at which the policy would have acted alone.
    wrong : int
        Of those, the steps whose action the oracle rejects.
    measured : float or None
        ``wrong / alone`` (``None`` when the policy never acts alone).
    upper : float or None
        Its one-sided 95% binomial (Clopper-Pearson) upper bound.
    option_classes : int
    """

    domain: str
    seed: int
    trials: int
    demonstrations: int
    risk: float
    steps: int
    alone: int
    wrong: int
    measured: float | None
    upper: float | None
    option_classes: int

    @property
    def holds(self) -> bool:
        """The measured risk is at most the stated one plus a point, beyond the binomial margin
        of the held-out count (no autonomous step: nothing to hold)."""
        if self.measured is None or self.upper is None:
            return True
        margin = self.upper - self.measured
        return self.measured <= self.risk + 0.01 + margin


def _upper(k: int, n: int, level: float = 0.95) -> float:
    return 1.0 if k >= n else float(beta.ppf(level, k + 1, n - k))


def _library(domain: str, seed: int, trials: int) -> tuple[Task, Any, Any]:
    """The task, a recorded library of ``trials`` teacher trials and the held-out seed."""
    from choicelfd.experiments.table1 import Table1Config, TaskTable1Config

    if domain == "obstacle":
        config: Any = Table1Config(seed=seed, trials=trials)
        library = config.record()
        return config.heldout_task(library), library, config
    from choicelfd.experiments.domains import domain_task

    task = domain_task(domain)
    config = TaskTable1Config(task=task, seed=seed, trials=trials)
    return task, config.record(), config


def _demonstrations(library: Any, first: int) -> tuple[np.ndarray, list[Any], np.ndarray]:
    states, actions, groups = [], [], []
    for i in range(min(first, len(library))):
        trial = library[i]
        steps_states = np.asarray(
            trial.states if hasattr(trial, "states") else [s.state for s in trial.steps]
        )
        steps_actions = list(
            trial.actions if hasattr(trial, "actions") else [s.action for s in trial.steps]
        )
        states.append(steps_states.reshape(len(steps_actions), -1))
        actions.extend(steps_actions)
        groups.extend([i] * len(steps_actions))
    return np.vstack(states), actions, np.asarray(groups)


def run_calibration(
    domain: str = "obstacle",
    seeds: Sequence[int] = (0,),
    *,
    risks: Sequence[float] = RISKS,
    first: Sequence[int] = (3, 10),
    trials: int = 50,
    heldout_episodes: int = 20,
    policy: ConfidencePolicy | None = None,
) -> list[CalibrationRow]:
    """Fit the policy on the first trials and on the whole library at each risk; measure.

    Parameters
    ----------
    domain : {"obstacle", "minigrid", "minigrid-empty", "highway"}
        The task (the last three need the domains extra).
    seeds : sequence of int
        Seeds of the recorded libraries (each library's held-out trials have a seed of their
        own, derived from it).
    risks : sequence of float
        The stated risks.
    first : sequence of int
        The numbers of first trials to fit on, besides the whole library.
    trials : int, default 50
        Trials in each library.
    heldout_episodes : int, default 20
        Held-out teacher trials each policy is judged on.
    policy : ConfidencePolicy, optional
        The policy to calibrate (default: the library's, ``ConfidencePolicy()``), its
        commitment bound to the task's binding actions.

    Returns
    -------
    list of CalibrationRow
    """
    rows = []
    for seed in seeds:
        task, library, config = _library(domain, int(seed), int(trials))
        base = task.with_commitment(ConfidencePolicy() if policy is None else policy)
        for n in sorted({*(int(f) for f in first if f < trials), int(trials)}):
            X, y, groups = _demonstrations(library, n)
            for risk in risks:
                fitted = clone(base)
                fitted.set_params(thresholds__risk=float(risk), random_state=int(seed))
                fitted.fit(X, y, groups=groups)
                _, judged = run_on_teacher(fitted, task, heldout_episodes, config.heldout_seed())
                assert judged is not None
                alone = int(judged.alone_steps)
                wrong = 0 if not alone else round(judged.alone_wrong_share * alone)
                rows.append(
                    CalibrationRow(
                        domain=domain,
                        seed=int(seed),
                        trials=n,
                        demonstrations=len(y),
                        risk=float(risk),
                        steps=int(judged.steps),
                        alone=alone,
                        wrong=wrong,
                        measured=wrong / alone if alone else None,
                        upper=_upper(wrong, alone) if alone else None,
                        option_classes=len(fitted.option_classes_),
                    )
                )
                logger.info("calibration %s", rows[-1])
    return rows


def calibration_markdown(rows: Sequence[CalibrationRow]) -> str:
    """The rows as a Markdown table: stated against measured risk, per domain and fit."""
    lines = [
        "| domain | seed | trials fitted | stated risk | acts alone | measured risk (95% upper) "
        "| holds |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        measured = (
            "–" if r.measured is None or r.upper is None else f"{r.measured:.1%} ({r.upper:.1%})"
        )
        lines.append(
            f"| {r.domain} | {r.seed} | {r.trials} | {r.risk:.0%} | "
            f"{r.alone / r.steps:.0%} | {measured} | {'yes' if r.holds else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def plot_calibration(
    rows: Sequence[CalibrationRow], path: str | Path | None = None, ax: Any = None
) -> Any:
    """Stated risk against measured risk, the diagonal and its +1 point.

    One marker per domain and fit (first trials, or the whole library), the seeds pooled: the
    wrong autonomous steps over all the autonomous steps, with the one-sided 95% bound.
    """
    from choicelfd.plotting import _pyplot

    plt = _pyplot()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 4.8))
    risks = sorted({r.risk for r in rows})
    top = max([*risks, 0.1]) * 1.5
    grid = np.linspace(0, top, 2)
    ax.plot(grid, grid, color="0.3", lw=1, label="stated = measured")
    ax.plot(grid, grid + 0.01, color="0.3", lw=1, ls="--", label="stated + 1 point")
    markers = {"obstacle": "o", "minigrid": "s", "minigrid-empty": "D", "highway": "^"}
    domains = list(dict.fromkeys(r.domain for r in rows))
    whole = {d: max(r.trials for r in rows if r.domain == d) for d in domains}
    fits = sorted({(r.domain, r.trials) for r in rows}, key=lambda f: (domains.index(f[0]), f[1]))
    width = 0.6 * (min(np.diff(risks)) if len(risks) > 1 else 0.01)
    for i, (domain, trials) in enumerate(fits):
        xs, ms, us = [], [], []
        for risk in risks:
            group = [r for r in rows if (r.domain, r.trials, r.risk) == (domain, trials, risk)]
            alone = sum(r.alone for r in group)
            if not alone:
                continue
            wrong = sum(r.wrong for r in group)
            offset = width * ((i + 0.5) / len(fits) - 0.5)
            xs.append(risk + offset)
            ms.append(wrong / alone)
            us.append(_upper(wrong, alone))
        if not xs:
            continue
        fit = "whole library" if trials == whole[domain] else f"first {trials} trials"
        m, u = np.array(ms), np.array(us)
        ax.errorbar(
            xs,
            m,
            yerr=[np.zeros_like(m), u - m],
            fmt=markers.get(domain, "o"),
            ms=5,
            capsize=2,
            label=f"{domain}, {fit}",
        )
    ax.set_xlabel("stated risk (thresholds__risk)")
    ax.set_ylabel("measured: autonomous steps outside the valid set")
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Calibration on held-out teacher trials (seeds pooled)")
    if path is not None and fig is not None:
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return ax


def rows_to_json(rows: Sequence[CalibrationRow]) -> list[dict[str, Any]]:
    """The rows as JSON-ready dicts (with ``holds``)."""
    return [{**asdict(r), "holds": r.holds} for r in rows]


def rows_from_json(items: Sequence[Mapping[str, Any]]) -> list[CalibrationRow]:
    """Rows read back from :func:`rows_to_json`'s output."""
    fields = CalibrationRow.__dataclass_fields__
    return [CalibrationRow(**{k: v for k, v in item.items() if k in fields}) for item in items]


def write_calibration(
    out: str | Path,
    domain: str = "obstacle",
    seeds: Sequence[int] = (0,),
    *,
    figure: bool = True,
    **kwargs: Any,
) -> list[Path]:
    """Run :func:`run_calibration` and write ``calibration.json``, ``calibration.md`` and (with
    ``figure`` and matplotlib) ``calibration.png`` into ``out``; return their paths."""
    import json

    rows = run_calibration(domain, seeds, **kwargs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "calibration.json", out / "calibration.md"]
    paths[0].write_text(json.dumps(rows_to_json(rows), indent=1) + "\n")
    paths[1].write_text(
        "Stated risk against the share of held-out autonomous steps outside the valid set "
        f"({domain}, seeds {', '.join(map(str, seeds))}):\n\n" + calibration_markdown(rows)
    )
    if figure:
        try:
            plot_calibration(rows, out / "calibration.png")
            paths.append(out / "calibration.png")
        except ImportError:
            logger.info("calibration.png skipped: matplotlib is not installed")
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m choicelfd.experiments.calibration``: the calibration of several domains.

    Writes ``calibration.json``, ``calibration.md`` and ``calibration.png`` for every domain and
    seed given into ``--out`` (the docs' figure is made this way).
    """
    import argparse
    import json

    from choicelfd._cli_options import seed_list

    parser = argparse.ArgumentParser(prog="python -m choicelfd.experiments.calibration")
    parser.add_argument("--domains", default="obstacle", help="comma-separated domains")
    parser.add_argument("--seeds", type=seed_list, default=[0], help="seeds, e.g. 0-2")
    parser.add_argument("--out", type=Path, default=Path("results/calibration"))
    args = parser.parse_args(argv)
    rows = [
        row
        for domain in args.domains.split(",")
        for row in run_calibration(domain.strip(), args.seeds)
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "calibration.json").write_text(json.dumps(rows_to_json(rows), indent=1) + "\n")
    held = sum(r.holds for r in rows)
    (args.out / "calibration.md").write_text(
        f"The stated risk held in {held} of {len(rows)} fits (measured at most the risk plus "
        "one point, beyond the binomial margin of the held-out count):\n\n"
        + calibration_markdown(rows)
    )
    plot_calibration(rows, args.out / "calibration.png")
    print(calibration_markdown(rows))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
