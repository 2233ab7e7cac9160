"""A KnowNo-style conformal gate: the robot asks unless its prediction set holds one action.

Ren et al., CoRL 2023 ("Robots that ask for help"), on a classifier's action probabilities,
calibrated by cross-conformal prediction with MAPIE (the ``experiments`` extra).
"""

from __future__ import annotations

from collections.abc import Hashable
from numbers import Real
from typing import Any

import numpy as np
from numpy.typing import NDArray

from choicelfd._extras import require
from choicelfd.baselines.base import Deployment, _Warmed
from choicelfd.baselines.models import (
    CodeClassifier,
)
from choicelfd.tasks.base import Task

__all__ = ["ConformalGate"]


class ConformalGate(_Warmed):
    """A KnowNo-style conformal gate: the robot asks unless its prediction set holds one action.

    KnowNo (Ren et al., CoRL 2023, "Robots that ask for help") builds the conformal prediction
    set of the robot's options at level ``1 - alpha`` and asks for help whenever the set holds
    more than one. Here, after ``warmup`` trials the teacher performs, the robot builds at each
    state the set of actions at level ``1 - alpha`` with MAPIE's ``CrossConformalClassifier``
    over the classifier every other method fits
    (:class:`~choicelfd.baselines.models.CodeClassifier`). It acts with the set's one action;
    it asks when the set holds several actions (it cannot tell which is meant) or none (with
    ``"lac"``: no action is probable enough, the state is unlike the labelled ones). The
    teacher's answer is labelled, and the sets are rebuilt after every episode, as the other
    aggregating methods refit.

    **Calibration while labels arrive only where the robot asks.** Conformal sets need scores of
    labelled states the classifier did not fit. The only labels are the teacher's: the warm-up
    trials and the states where the robot asked (and, with ``correct``, its corrections). The
    gate does not set a share of them aside for calibration: every label costs the teacher
    effort that is being measured, and a held-out label is one the classifier never learns
    from. It scores every label out of fold instead (cross-conformal: ``folds`` folds, the
    classifier refitted without each). The folds are contiguous in the order the labels arrived,
    not shuffled: consecutive states of a trial are near-duplicates, and a label scored by a
    model that saw its neighbours would look easier than a new state is. Sets at a new state
    average the fold models' probabilities (``aggregation="mean"``, MAPIE's default) or follow
    the cross-validation rule of Romano, Sesia & Candès (2020; ``"crossval"``), which covers at
    ``1 - 2 alpha`` for exchangeable data.

    **What this does not guarantee.** After the warm-up the labels are not exchangeable with the
    states where the robot acts: they come from where it asked, where its set was ambiguous or
    empty. Scores there are larger than at the states it acts in, so the quantile and the sets
    are larger than exchangeable data would give, and the gate errs towards asking.
    ConformalDAgger (Zhao et al., ICLR 2025) keeps coverage under intermittent labels by tracking
    the quantile online and weighting each label by the inverse of its chance of being given;
    that needs every state to have a known, non-zero chance of a label, which a gate that never
    asks where it is sure does not give (and corrections arrive only where the robot was wrong,
    the opposite bias). The wrong rate of the autonomous steps, measured on held-out starts by
    :func:`evaluate_deployed`, says how far the stated level holds.

    Until there are enough labels for the level (MAPIE needs at least
    ``max(1 / alpha, 1 / (1 - alpha))`` scores; before that the conformal quantile is
    unbounded), the set is every action and the robot asks.

    Parameters
    ----------
    classifier : estimator, optional
    alpha : float in (0, 1), default 0.1
        The miscoverage level: the set misses the teacher's action with probability at most
        ``alpha`` (MAPIE's ``confidence_level = 1 - alpha``). A larger ``alpha`` gives smaller
        sets, and the robot asks less.
    conformity_score : {"lac", "aps"}, default "lac"
        MAPIE's score: ``"lac"`` keeps every action whose probability is at least ``1 - q`` (a
        set may be empty); ``"aps"`` adds actions by decreasing probability until their total
        reaches ``q`` (never empty). MAPIE defines ``"aps"`` for three actions or more: while
        only two have been demonstrated, the sets are ``"lac"``'s (``info()["lac_fits"]``
        counts those fits).
    folds : int >= 2 or cross-validation splitter, default 5
        Cross-conformal folds, contiguous in the labels' order (fewer while there are fewer
        labels); a scikit-learn splitter (e.g. ``KFold(5, shuffle=True, random_state=0)``) is
        used as given.
    aggregation : {"mean", "crossval"}, default "mean"
        MAPIE's ``agg_scores``.
    correct : bool, default False
        Whether the teacher watches the robot's own actions and corrects them (as Corrective
        Demonstration and HG-DAgger do). By default it attends only when the robot asks, as in
        KnowNo and ThriftyDAgger.
    warmup : int, default 1
    """

    name = "conformal"
    alpha: float
    conformity_score: str
    folds: int | Any
    aggregation: str
    correct: bool

    def __init__(
        self,
        classifier: Any = None,
        *,
        alpha: float = 0.1,
        conformity_score: str = "lac",
        folds: int | Any = 5,
        aggregation: str = "mean",
        correct: bool = False,
        warmup: int = 1,
    ) -> None:
        super().__init__(classifier, warmup=warmup)
        if isinstance(alpha, bool) or not isinstance(alpha, Real) or not 0.0 < float(alpha) < 1.0:
            raise ValueError(f"alpha must be a number in (0, 1); got {alpha!r}")
        if conformity_score not in ("lac", "aps"):
            raise ValueError(f"conformity_score must be 'lac' or 'aps'; got {conformity_score!r}")
        splitter = hasattr(folds, "split") and hasattr(folds, "get_n_splits")
        if not splitter and (isinstance(folds, bool) or not isinstance(folds, int) or folds < 2):
            raise ValueError(
                f"folds must be an int >= 2 or a cross-validation splitter; got {folds!r}"
            )
        if aggregation not in ("mean", "crossval"):
            raise ValueError(f"aggregation must be 'mean' or 'crossval'; got {aggregation!r}")
        if not isinstance(correct, bool):
            raise TypeError(f"correct must be True or False; got {correct!r}")
        require("mapie", "the conformal gate (method 'conformal')")
        self.alpha = float(alpha)
        self.conformity_score = conformity_score
        self.folds = folds
        self.aggregation = aggregation
        self.correct = correct
        self.monitors = correct

    def begin(self, task: Task, teacher: Any, robot: np.random.SeedSequence) -> None:
        super().begin(task, teacher, robot)
        self.conformal: Any = None
        self._index = {a: i for i, a in enumerate(task.actions)}
        self._set_codes = np.zeros(0, dtype=np.intp)
        self.asked = {"several": 0, "none": 0, "uncalibrated": 0}
        self.lac_fits = 0

    def fit(self) -> None:
        super().fit()  # the classifier fitted on every label: the policy judged alone
        self.conformal = None
        n = len(self.y)
        if n == 0 or n < max(1.0 / self.alpha, 1.0 / (1.0 - self.alpha)):
            return
        from mapie.classification import CrossConformalClassifier
        from sklearn.model_selection import KFold

        codes = np.array([self._index[a] for a in self.y], dtype=np.intp)
        self._set_codes = np.unique(codes)  # MAPIE's classes: the sets' columns
        score = self.conformity_score if self._set_codes.size > 2 else "lac"
        self.lac_fits += score != self.conformity_score
        self.conformal = CrossConformalClassifier(
            CodeClassifier(self.classifier, self.seed),
            confidence_level=1.0 - self.alpha,
            conformity_score=score,
            cv=KFold(min(self.folds, n)) if isinstance(self.folds, int) else self.folds,
        ).fit_conformalize(np.vstack(self.X), codes)

    def prediction_set(self, x: NDArray[np.float64]) -> frozenset[Hashable]:
        """The actions of the conformal set at ``x`` (every action before calibration)."""
        if self.conformal is None:
            return frozenset(self.task.actions)
        _, sets = self.conformal.predict_set(x[None, :], agg_scores=self.aggregation)
        return frozenset(self.task.actions[c] for c in self._set_codes[sets[0, :, 0]])

    def act(self, x: NDArray[np.float64]) -> tuple[Hashable, str]:
        if self.warming:
            return self.demonstrate(x)
        choices = self.prediction_set(x)
        if len(choices) == 1:
            (a,) = choices
            if self.correct:
                fix = self.teacher.correct(x, a)
                if fix is not None and fix != a:
                    self.label(x, fix)
                    return fix, "correction"
            return a, "auto"
        reason = "uncalibrated" if self.conformal is None else "several" if choices else "none"
        self.asked[reason] += 1
        a = self.teacher.demonstrate(x)
        self.label(x, a)
        return a, "request"

    def deployment(self, rng: np.random.Generator) -> Deployment | None:
        """The final sets at work: the robot acts where its set holds one action."""
        return None if self.model is None else _ConformalDeployment(self)

    def info(self) -> dict[str, Any]:
        return {
            "asked_several": self.asked["several"],
            "asked_none": self.asked["none"],
            "asked_uncalibrated": self.asked["uncalibrated"],
            "calibration_labels": len(self.y) if self.conformal is not None else 0,
            "lac_fits": self.lac_fits,
        }


class _ConformalDeployment(Deployment):
    def __init__(self, method: ConformalGate) -> None:
        self.method = method

    def step(self, x: NDArray[np.float64], teacher: Any) -> tuple[Hashable, bool]:
        choices = self.method.prediction_set(x)
        if len(choices) == 1:
            return next(iter(choices)), True
        return teacher.demonstrate(x), False
