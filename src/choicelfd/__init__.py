"""choicelfd: interactive learning from demonstration with equivalent action choices.

Confident Execution, Corrective Demonstration and option classes (Chernova & Veloso, IROS 2008).

The names below are imported on first use (PEP 562), so that ``import choicelfd`` and the command
line's ``--help`` do not load scikit-learn before they need it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from choicelfd._version import __version__

#: Each public name and the module it comes from.
_EXPORTS: dict[str, str] = {
    "ClassifierAction": "choicelfd.choice",
    "ClassShares": "choicelfd.choice",
    "LocalPosterior": "choicelfd.choice",
    "NearestDemonstrations": "choicelfd.choice",
    "NeighbourShares": "choicelfd.choice",
    "GMMClassifier": "choicelfd.classifiers",
    "ProbabilisticClassifier": "choicelfd.classifiers",
    "Episode": "choicelfd.commitment",
    "Hold": "choicelfd.commitment",
    "Keep": "choicelfd.commitment",
    "NoReverse": "choicelfd.commitment",
    "CBALearner": "choicelfd.learner",
    "Algorithm1Options": "choicelfd.options",
    "InseparableOptions": "choicelfd.options",
    "ChoiceOptions": "choicelfd.options",
    "OptionClass": "choicelfd.options",
    "Classification": "choicelfd.policy",
    "ConfidencePolicy": "choicelfd.policy",
    "Decision": "choicelfd.policy",
    "load_policy": "choicelfd.policy_file",
    "save_policy": "choicelfd.policy_file",
    "paper_policy": "choicelfd.presets",
    "Teacher": "choicelfd.teachers",
    "PaperThresholds": "choicelfd.thresholds",
    "RiskThresholds": "choicelfd.thresholds",
}

__all__ = [
    "Algorithm1Options",
    "CBALearner",
    "ChoiceOptions",
    "ClassShares",
    "Classification",
    "ClassifierAction",
    "ConfidencePolicy",
    "Decision",
    "Episode",
    "GMMClassifier",
    "Hold",
    "InseparableOptions",
    "Keep",
    "LocalPosterior",
    "NearestDemonstrations",
    "NeighbourShares",
    "NoReverse",
    "OptionClass",
    "PaperThresholds",
    "ProbabilisticClassifier",
    "RiskThresholds",
    "Teacher",
    "__version__",
    "load_policy",
    "paper_policy",
    "save_policy",
]

if TYPE_CHECKING:
    from choicelfd.choice import (
        ClassifierAction,
        ClassShares,
        LocalPosterior,
        NearestDemonstrations,
        NeighbourShares,
    )
    from choicelfd.classifiers import GMMClassifier, ProbabilisticClassifier
    from choicelfd.commitment import Episode, Hold, Keep, NoReverse
    from choicelfd.learner import CBALearner
    from choicelfd.options import (
        Algorithm1Options,
        ChoiceOptions,
        InseparableOptions,
        OptionClass,
    )
    from choicelfd.policy import Classification, ConfidencePolicy, Decision
    from choicelfd.policy_file import load_policy, save_policy
    from choicelfd.presets import paper_policy
    from choicelfd.teachers import Teacher
    from choicelfd.thresholds import PaperThresholds, RiskThresholds


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'choicelfd' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # imported once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
