"""Interactive-imitation baselines and a teacher-effort benchmark, on any task.

Behavioural cloning, DAgger, HG-DAgger, ThriftyDAgger-style gating, a KnowNo-style conformal
gate and Confident Execution (single fixed threshold or one per decision boundary, with or
without option classes) taught
in one harness (:func:`teach`) with the same classifier family, their teacher effort counted
the same way (:mod:`choicelfd.baselines.effort`), and :func:`run_benchmark` comparing them.
"""

from __future__ import annotations

from choicelfd.baselines.benchmark import DOMAINS, load_domain, run_benchmark
from choicelfd.baselines.effort import KINDS, Effort, count_effort
from choicelfd.baselines.gate import QuantileGate
from choicelfd.baselines.methods import (
    METHODS,
    BehaviouralCloning,
    ConfidentExecution,
    ConformalGate,
    DAgger,
    Deployment,
    HGDAgger,
    Method,
    TeachingRun,
    ThriftyDAgger,
    evaluate_deployed,
    make_method,
    teach,
)
from choicelfd.baselines.models import (
    ActionClassifier,
    BaggedEnsemble,
    CodeClassifier,
    SingleThresholdPolicy,
)

__all__ = [
    "DOMAINS",
    "KINDS",
    "METHODS",
    "ActionClassifier",
    "BaggedEnsemble",
    "BehaviouralCloning",
    "CodeClassifier",
    "ConfidentExecution",
    "ConformalGate",
    "DAgger",
    "Deployment",
    "Effort",
    "HGDAgger",
    "Method",
    "QuantileGate",
    "SingleThresholdPolicy",
    "TeachingRun",
    "ThriftyDAgger",
    "count_effort",
    "evaluate_deployed",
    "load_domain",
    "make_method",
    "run_benchmark",
    "teach",
]
