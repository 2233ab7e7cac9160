"""choicelfd: interactive learning from demonstration with equivalent action choices.

Confident Execution, Corrective Demonstration and option classes (Chernova & Veloso, IROS 2008).
"""

from __future__ import annotations

from choicelfd.classifiers import GMMClassifier, ProbabilisticClassifier
from choicelfd.learner import CBALearner
from choicelfd.options import OptionClass
from choicelfd.policy import Classification, ConfidencePolicy, Decision
from choicelfd.teachers import Teacher

__version__ = "0.1.0"

__all__ = [
    "CBALearner",
    "Classification",
    "ConfidencePolicy",
    "Decision",
    "GMMClassifier",
    "OptionClass",
    "ProbabilisticClassifier",
    "Teacher",
    "__version__",
]
