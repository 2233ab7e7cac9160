"""Confidence thresholds: how confident the robot must be to act alone, one per decision boundary.

Confident Execution acts alone where the classifier's confidence ``c`` is above the threshold of
the decision boundary ``db`` that carried it (``c > tau[db]``; paper, section IV-A). A *threshold
rule* sets the thresholds at every fit from the classified training points:

- :class:`PaperThresholds`: the paper's rule. The points are scored by the classifier that was
  fitted on them (resubstitution), a point is misclassified when its predicted label is not
  compatible with its own (the option-class rule), and ``tau_j`` is the mean confidence of the
  points boundary ``j`` misclassified, 0 when it misclassified none.
- :class:`RiskThresholds`: the library's rule. The points are scored by classifiers that did not
  fit them (out of bag for a bagged forest, cross-fitted folds of whole trials for any other
  classifier), a point is an error when its demonstrated action is not among the actions of the
  predicted label, and ``tau_j`` is the lowest confidence above which the errors of boundary
  ``j``'s points stay within ``risk`` (:func:`risk_threshold`).

A classifier that interpolates its training points (a fully grown forest) classifies all of them
right, so the paper's rule gives it thresholds of 0 everywhere: the robot would ask only where a
state is novel. Scored out of sample, the same forest is wrong where the demonstrations are
sparse or conflict, and the robot asks there.
"""

from __future__ import annotations

from numbers import Integral, Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator

from choicelfd._params import Number, ParamNamesOnce
from choicelfd.confidence import boundary_thresholds

__all__ = ["PaperThresholds", "RiskThresholds", "ThresholdRule", "risk_threshold"]

Bools = NDArray[np.bool_]
Ints = NDArray[np.intp]
Floats = NDArray[np.float64]


class ThresholdRule(ParamNamesOnce, BaseEstimator):
    """Sets the confidence thresholds of a fitted policy classifier (subclasses say how).

    Attributes
    ----------
    held_out : bool
        Whether the training points are scored by classifiers that did not fit them.
    """

    held_out: ClassVar[bool] = False
    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {}

    def errors(
        self, compatible: Bools, contains: Bools, train: Ints, codes: Ints, predicted: Ints
    ) -> Bools:
        """Which training points the rule counts as errors.

        Parameters
        ----------
        compatible : ndarray of bool, shape (n_labels, n_labels)
            Whether two labels are compatible (one holds the other).
        contains : ndarray of bool, shape (n_labels, n_actions)
            Whether a label holds an action.
        train, codes, predicted : ndarray of int, shape (n_samples,)
            Each point's own label, demonstrated action and predicted label.
        """
        raise NotImplementedError

    def thresholds(
        self, confidence: Floats, boundary: Ints, wrong: Bools, n_boundaries: int
    ) -> Floats:
        """One threshold per decision boundary from the scored training points."""
        raise NotImplementedError


class PaperThresholds(ThresholdRule):
    """The paper's thresholds: the mean confidence of each boundary's misclassified points.

    The training points are scored by the classifier fitted on them, a point is misclassified
    when its predicted label is not compatible with its own (an ``F`` point in ``O-FL`` is not),
    and a boundary that misclassified none has threshold 0 (paper, sections IV-A and V;
    :func:`~choicelfd.confidence.boundary_thresholds`). A forest fitted with
    ``oob_score=True`` is scored out of bag, as before this rule was a part of its own.

    Examples
    --------
    >>> from choicelfd import paper_policy
    >>> paper_policy().thresholds
    PaperThresholds()
    """

    def errors(
        self, compatible: Bools, contains: Bools, train: Ints, codes: Ints, predicted: Ints
    ) -> Bools:
        return ~compatible[train, predicted]

    def thresholds(
        self, confidence: Floats, boundary: Ints, wrong: Bools, n_boundaries: int
    ) -> Floats:
        return boundary_thresholds(confidence, boundary, wrong, n_boundaries)


def risk_threshold(confidence: ArrayLike, wrong: ArrayLike, risk: float) -> float:
    """The lowest confidence threshold at which the errors above it stay within ``risk``.

    With ``m(t)`` the points of confidence above ``t`` and ``e(t)`` the errors among them, the
    threshold is the lowest ``t`` (0, or one of the confidences) with
    ``(e(t) + 1) / (m(t) + 1) <= risk``: the errors' share with one error added, the
    finite-sample correction of conformal risk control, so that a handful of points without an
    error does not yet count as evidence. Where no ``t`` qualifies, the threshold is 1 (no
    confidence passes the strict test ``c > 1``).

    Parameters
    ----------
    confidence : array-like of shape (n,)
        The points' confidences, scored out of sample.
    wrong : array-like of bool, shape (n,)
        Whether each point was an error.
    risk : float in (0, 1)
        The share of errors tolerated among the points acted on.

    Returns
    -------
    float

    Examples
    --------
    >>> risk_threshold([0.9] * 30, [False] * 30, 0.05)
    0.0
    >>> risk_threshold([0.9] * 10, [False] * 10, 0.05)  # ten points cannot show 5%
    1.0
    >>> risk_threshold([0.6] * 5 + [0.95] * 40, [True] * 5 + [False] * 40, 0.05)
    0.6
    """
    conf = np.asarray(confidence, dtype=np.float64)
    err = np.asarray(wrong, dtype=bool)
    if conf.size == 0:
        return 1.0
    order = np.argsort(-conf, kind="stable")
    c, e = conf[order], err[order].astype(np.int64)
    # m(t) and e(t) for t just below each distinct confidence (all points at or above it pass)
    errors = np.cumsum(e)
    last = np.r_[np.flatnonzero(c[1:] != c[:-1]), c.size - 1]  # last index of each distinct value
    m = last + 1
    ok = (errors[last] + 1) <= risk * (m + 1)
    if not ok.any():
        return 1.0
    j = int(np.flatnonzero(ok)[-1])  # the lowest qualifying confidence level
    if j == last.size - 1:
        return 0.0  # every point passes: no threshold
    # t strictly between this level and the next one down: the next level's value
    return float(c[last[j] + 1])


class RiskThresholds(ThresholdRule):
    """Thresholds that keep the robot's errors when acting alone within a stated ``risk``.

    The training points are scored out of sample: out of bag by a bagged forest, otherwise by
    classifiers fitted on ``folds`` folds of whole trials (of single demonstrations when the fit
    is given one trial or none), so that a point's confidence is what a policy that never saw
    its trial would have. A point is an *error* when its demonstrated action is not among the
    actions of the label it was given (an action outside the offered choice set counts as an
    error, so an option class ``O-LR`` is right for an ``L`` and an ``R`` point alike).

    Each decision boundary with enough points to show the risk (at least ``1 / risk - 1``)
    gets its own threshold, the lowest confidence above which its points' errors stay within
    ``risk`` (:func:`risk_threshold`); the others share one threshold set the same way from all
    the points (a Mondrian split where the data allow, a pooled one where they do not).

    What the risk means: the share of the robot's autonomous actions, in states like the
    demonstrated ones, whose action the teacher would not have given. It rests on the trials
    being exchangeable (a new trial is like the recorded ones); demonstrations the robot asked
    for are gathered where it was unsure, so there the errors are overstated and the robot
    asks more than the risk alone would need.

    Parameters
    ----------
    risk : float in (0, 1), default=0.05
        The share of wrong autonomous actions the thresholds aim to stay within.
    folds : int, default=5
        Folds of the cross-fitted scores (for classifiers that are not bagged forests).

    Examples
    --------
    >>> from choicelfd import ConfidencePolicy
    >>> ConfidencePolicy().set_params(thresholds__risk=0.02).thresholds
    RiskThresholds(risk=0.02)
    """

    held_out: ClassVar[bool] = True
    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "risk": [Number(Real, 0, 1, closed="neither")],
        "folds": [Number(Integral, 2, None, closed="left")],
        "min_points": [Number(Integral, 1, None, closed="left")],
    }

    def __init__(self, risk: float = 0.05, *, folds: int = 5, min_points: int = 20) -> None:
        self.risk = risk
        self.folds = folds
        self.min_points = min_points

    def errors(
        self, compatible: Bools, contains: Bools, train: Ints, codes: Ints, predicted: Ints
    ) -> Bools:
        return ~contains[predicted, codes]

    def thresholds(
        self, confidence: Floats, boundary: Ints, wrong: Bools, n_boundaries: int
    ) -> Floats:
        risk = float(self.risk)
        pooled = risk_threshold(confidence, wrong, risk)
        out = np.full(n_boundaries, pooled)
        counts = np.bincount(boundary, minlength=n_boundaries)
        for j in np.flatnonzero(counts >= int(self.min_points)):
            mine = boundary == j
            out[j] = risk_threshold(confidence[mine], wrong[mine], risk)
        return out
