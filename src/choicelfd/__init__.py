"""choicelfd: interactive learning from demonstration with equivalent action choices.

Confident Execution, Corrective Demonstration and option classes (Chernova & Veloso, IROS 2008).
"""

from __future__ import annotations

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
from choicelfd.options import Algorithm1Options, InseparableOptions, OptionClass
from choicelfd.policy import Classification, ConfidencePolicy, Decision
from choicelfd.policy_file import load_policy, save_policy
from choicelfd.presets import paper_policy
from choicelfd.teachers import Teacher

__version__ = "0.1.0"

__all__ = [
    "Algorithm1Options",
    "CBALearner",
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
    "ProbabilisticClassifier",
    "Teacher",
    "__version__",
    "load_policy",
    "paper_policy",
    "save_policy",
]
