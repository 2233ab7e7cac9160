"""Policy classifiers: ``C : s -> (label, confidence, decision boundary)``."""

from __future__ import annotations

from choicelfd.classifiers.adapter import ProbabilisticClassifier
from choicelfd.classifiers.gmm import GMMClassifier, LabelMixture, fit_label_mixture

__all__ = ["GMMClassifier", "LabelMixture", "ProbabilisticClassifier", "fit_label_mixture"]
