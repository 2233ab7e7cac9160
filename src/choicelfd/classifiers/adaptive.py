"""A GMM policy classifier that adds components where it misclassifies its own training points.

ALGORITHM.md, section 4, measured that completeness is capped by the classifier itself: even
with ideal option labels, a BIC-chosen mixture with at most four components per label
misclassified a few clean points at a region's edge. :class:`AdaptiveGMMClassifier` fits as
:class:`~choicelfd.GMMClassifier` does, then, while some training points are misclassified,
gives the label that owns the most of them one more component (up to ``adapt_max_components``),
keeping the change only if it lowers the number of misclassified points.

It is a classifier switch, not an option rule: pass it to ``ConfidencePolicy(classifier=...)``
and both arms of the experiment (CE and CE-Opt) use it, so the comparison stays honest.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.mixture import GaussianMixture
from sklearn.utils._param_validation import Interval

from choicelfd.accel.cache import FitCache
from choicelfd.classifiers.gmm import GMMClassifier, LabelMixture, fitted_mixture

__all__ = ["AdaptiveGMMClassifier"]


class AdaptiveGMMClassifier(GMMClassifier):
    """:class:`~choicelfd.GMMClassifier` that refines the labels it misclassifies.

    Parameters
    ----------
    max_components : int, default=4
        BIC range of the first fit, as in :class:`~choicelfd.GMMClassifier`.
    adapt_max_components : int, default=8
        Most components a label may reach by adaptation.
    adapt_rounds : int, default=8
        Most refinement steps per fit.
    **kwargs
        The other parameters of :class:`~choicelfd.GMMClassifier`.

    Attributes
    ----------
    n_adapted_ : int
        Components added by adaptation in the last fit.
    """

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        **GMMClassifier._parameter_constraints,
        "adapt_max_components": [Interval(Integral, 1, None, closed="left")],
        "adapt_rounds": [Interval(Integral, 0, None, closed="left")],
    }

    def __init__(
        self,
        max_components: int = 4,
        *,
        adapt_max_components: int = 8,
        adapt_rounds: int = 8,
        confidence: str = "posterior",
        prior_scale: float = 0.01,
        prior_strength: float | None = None,
        min_points_per_component: int | None = None,
        reg_covar: float = 1e-6,
        n_init: int = 1,
        max_iter: int = 100,
        tol: float = 1e-3,
        warm_start_from: int | None = None,
        random_state: int | np.random.RandomState | None = None,
    ) -> None:
        super().__init__(
            max_components,
            confidence=confidence,
            prior_scale=prior_scale,
            prior_strength=prior_strength,
            min_points_per_component=min_points_per_component,
            reg_covar=reg_covar,
            n_init=n_init,
            max_iter=max_iter,
            tol=tol,
            warm_start_from=warm_start_from,
            random_state=random_state,
        )
        self.adapt_max_components = adapt_max_components
        self.adapt_rounds = adapt_rounds

    def fit(
        self,
        X: ArrayLike,
        y: ArrayLike,
        *,
        fit_cache: FitCache | None = None,
        label_names: Sequence[str] | None = None,
        check_input: bool = True,
    ) -> AdaptiveGMMClassifier:
        """Fit as :class:`~choicelfd.GMMClassifier`, then refine where training points err."""
        super().fit(X, y, fit_cache=fit_cache, label_names=label_names, check_input=check_input)
        Xv = np.asarray(X, dtype=np.float64)
        _, codes = np.unique(np.asarray(y), return_inverse=True)
        self.n_adapted_ = 0
        mixtures = list(self.mixtures_)
        prior = self.class_prior_.copy()
        wrong = self._wrong(Xv, codes)
        min_pts = (
            Xv.shape[1] + 1
            if self.min_points_per_component is None
            else (self.min_points_per_component)
        )
        blocked: set[int] = set()
        for r in range(self.adapt_rounds):
            if not wrong.any():
                break
            owners = np.bincount(codes[wrong], minlength=len(mixtures))
            owners[list(blocked)] = 0
            if owners.max() == 0:
                break
            c = int(owners.argmax())
            k = mixtures[c].n_components + 1
            pts = Xv[codes == c]
            if k > self.adapt_max_components or pts.shape[0] < k * min_pts:
                blocked.add(c)
                continue
            candidate = self._fit_k(pts, k, seed=r)
            if candidate is None:
                blocked.add(c)
                continue
            trial = mixtures.copy()
            trial[c] = candidate
            self._set_mixtures(trial, prior)
            new_wrong = self._wrong(Xv, codes)
            if new_wrong.sum() < wrong.sum():
                mixtures, wrong = trial, new_wrong
                self.n_adapted_ += 1
            else:
                blocked.add(c)
                self._set_mixtures(mixtures, prior)
        return self

    def _base_seed(self) -> int:
        rs = self.random_state
        return int(rs) if isinstance(rs, (int, np.integer)) else 0

    def _wrong(self, X: NDArray[np.float64], codes: NDArray[np.intp]) -> NDArray[np.bool_]:
        return self.classify_codes(X)[1] != codes

    def _fit_k(self, X: NDArray[np.float64], k: int, seed: int) -> LabelMixture | None:
        gm = GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=max(self.reg_covar_, 1e-6 * float(np.var(X))),
            n_init=2,
            max_iter=self.max_iter,
            tol=self.tol,
            random_state=(self._base_seed() * 1_000_003 + seed) % (2**31),
        )
        return fitted_mixture(gm, X)
