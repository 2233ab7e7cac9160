"""Experiments: the paper's Table I and figures, sweeps, and the parallel runners behind them.

Thin wiring over the library (no algorithm lives here): :func:`run_table1` replays a recorded
library through both arms, :func:`run_closed_loop` lets a policy walk alone, :func:`run_sweep`
varies one parameter at a time, and :mod:`choicelfd.experiments.figures` draws the results.
"""

from __future__ import annotations

from choicelfd.experiments.closed_loop import ClosedLoopResult, is_oscillation, run_closed_loop
from choicelfd.experiments.runner import run_tasks
from choicelfd.experiments.sweep import DEFAULT_GRID, run_sweep
from choicelfd.experiments.table1 import (
    ARMS,
    PAPER,
    Evaluation,
    Table1Config,
    Table1Result,
    TaskTable1Config,
    evaluate_order,
    paired_tests,
    run_table1,
)

__all__ = [
    "ARMS",
    "DEFAULT_GRID",
    "PAPER",
    "ClosedLoopResult",
    "Evaluation",
    "Table1Config",
    "Table1Result",
    "TaskTable1Config",
    "evaluate_order",
    "is_oscillation",
    "paired_tests",
    "run_closed_loop",
    "run_sweep",
    "run_table1",
    "run_tasks",
]
