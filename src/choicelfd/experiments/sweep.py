"""How robust is Table I? Vary one parameter at a time around the defaults and rerun both arms.

The parameters: the option classes' linking radius (``option_scale``), the novelty test
(``distance_multiplier``), the robot's vision noise (``sensor_noise``), how arbitrary the teacher is
(``inconsistency``) and what it corrects (``strictness``). Each point reruns the Table I protocol
on its own library (recorded again when the point changes the recording) with the same orders,
so the arms stay paired.
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from choicelfd.data.library import TrialLibrary
from choicelfd.data.task_library import TaskLibrary
from choicelfd.experiments.table1 import (
    ARMS,
    Table1Config,
    _evaluate,
    _Task,
    paired_tests,
    summarize,
)

__all__ = ["DEFAULT_GRID", "SWEEP_COLUMNS", "run_sweep", "write_csv"]

logger = logging.getLogger(__name__)

#: The values tried for each parameter; the others stay at the base configuration's.
DEFAULT_GRID: dict[str, tuple[Any, ...]] = {
    "option_scale": (0.75, 1.5, 3.0, 5.0),
    "distance_multiplier": (None, 0.75, 1.0, 1.5, 3.0),
    "sensor_noise": (0.0, 0.03, 0.06, 0.1),
    "inconsistency": (0.0, 0.5, 1.0),
    "strictness": ("lenient", "strict"),
}

#: The columns of the sweep's CSV, in order.
SWEEP_COLUMNS: tuple[str, ...] = (
    "parameter",
    "value",
    "arm",
    "n",
    "complete_rate",
    "behavioural_complete_rate",
    "total_mean",
    "total_std",
    "ce_mean",
    "cd_mean",
    "or_mean",
    "final_autonomy_mean",
    "final_wrong_mean",
    "closed_loop_success_mean",
    "option_class_rate",
    "p_total",
    "p_or",
)

_RECORDING = ("seed", "trials", "sensor_noise", "inconsistency", "strictness")


def _point_config(base: Table1Config, parameter: str, value: Any) -> Table1Config:
    if parameter == "sensor_noise" and value is not None:
        value = float(value)
    return replace(base, **{parameter: value})


def run_sweep(
    base: Table1Config | None = None,
    grid: Mapping[str, Sequence[Any]] | None = None,
    *,
    jobs: int | None = 1,
    backend: str = "loky",
    scheduler: str | None = None,
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """Rerun Table I at every point of a one-at-a-time grid; one row per point and arm.

    Parameters
    ----------
    base : Table1Config, optional
        The configuration every point starts from (default: 6 evaluations, 10 closed-loop
        episodes, otherwise ``Table1Config()``).
    grid : mapping of str to sequence, optional
        Parameter name (a field of :class:`Table1Config`) to the values to try; defaults to
        :data:`DEFAULT_GRID`.
    jobs, backend, scheduler, progress
        See :func:`~choicelfd.experiments.runner.run_tasks`.

    Returns
    -------
    list of dict
        Rows with the keys of :data:`SWEEP_COLUMNS`.
    """
    base = Table1Config(evaluations=6, closed_loop_episodes=10) if base is None else base
    grid = DEFAULT_GRID if grid is None else grid
    fields = set(Table1Config.__dataclass_fields__)
    for name in grid:
        if name not in fields or name in ("task", "seed", "evaluations", "trials"):
            raise ValueError(
                f"grid parameter {name!r} is not a sweepable Table1Config field; "
                f"expected some of {sorted(DEFAULT_GRID)}"
            )
    points = [(p, v, _point_config(base, p, v)) for p, values in grid.items() for v in values]
    libraries: dict[tuple[Any, ...], TrialLibrary | TaskLibrary] = {}
    tasks: list[_Task] = []
    index: dict[tuple[Table1Config, str, int], int] = {}
    for _, _, cfg in points:
        key = tuple(getattr(cfg, f) for f in _RECORDING if f != "strictness")
        if key not in libraries:
            libraries[key] = cfg.record()
        for e in range(cfg.evaluations):
            for arm in ARMS:
                if (cfg, arm, e) not in index:
                    index[cfg, arm, e] = len(tasks)
                    tasks.append(_Task(libraries[key], cfg, arm, e))
    logger.info("sweep: %d points, %d distinct evaluations", len(points), len(tasks))
    results = _evaluate(tasks, jobs, backend, scheduler, progress, "sweep")
    rows: list[dict[str, Any]] = []
    for parameter, value, cfg in points:
        evals = [results[index[cfg, arm, e]] for e in range(cfg.evaluations) for arm in ARMS]
        arms = summarize(evals)
        tests = paired_tests(evals)
        for arm in ARMS:
            a = arms[arm]
            rows.append(
                {
                    "parameter": parameter,
                    "value": "off" if value is None else value,
                    "arm": arm,
                    "n": a["n"],
                    "complete_rate": a["complete_rate"],
                    "behavioural_complete_rate": a["behavioural_complete_rate"],
                    "total_mean": a["total"]["mean"],
                    "total_std": a["total"]["std"],
                    "ce_mean": a["ce"]["mean"],
                    "cd_mean": a["cd"]["mean"],
                    "or_mean": a["or"]["mean"],
                    "final_autonomy_mean": a["final_autonomy"]["mean"],
                    "final_wrong_mean": a["final_wrong"]["mean"],
                    "closed_loop_success_mean": a["closed_loop_success"]["mean"],
                    "option_class_rate": a["option_class_rate"],
                    "p_total": tests["total"]["p_value"],
                    "p_or": tests["or"]["p_value"],
                }
            )
    return rows


def write_csv(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Write sweep rows to ``path`` as CSV with the :data:`SWEEP_COLUMNS` header."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(SWEEP_COLUMNS), extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path
