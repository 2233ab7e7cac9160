"""The policy classifier of Confidence-Based Autonomy: one Gaussian mixture per label.

Paper, section IV-A: the policy is a classifier ``C : s -> (a, c, db)`` returning the action, the
confidence of the choice and the decision boundary (here: a Gaussian component) that carried it.
ALGORITHM.md, section 1, settles the details this module implements.
"""

from __future__ import annotations

import functools
import logging
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from choicelfd._params import ParamNamesOnce
from choicelfd.accel.cache import FitCache, points_key
from choicelfd.accel.columns import column_mean, column_var
from choicelfd.accel.components import ComponentTable
from choicelfd.accel.em import MixtureFit, fit_full_mixture, fit_mixture_from

__all__ = ["GMMClassifier", "LabelMixture", "fit_label_mixture"]

logger = logging.getLogger(__name__)

# The degenerate-fit warning is logged once per process at WARNING, then at DEBUG.
_WARNED_DEGENERATE = False

_LOG_2PI = np.log(2.0 * np.pi)
# Rows per block in batch classification: keeps the (rows x components) work arrays near 8 MiB
# whatever the batch size, so classifying 10^6 states for a policy map does not need gigabytes.
_BLOCK_ROWS = 1 << 15


@dataclass(frozen=True, eq=False)
class LabelMixture:
    """The Gaussian mixture fitted to the points of one label.

    Attributes
    ----------
    weights : ndarray of shape (k,)
        Mixing weights of the components, summing to one.
    means : ndarray of shape (k, n_features)
    covariances : ndarray of shape (k, n_features, n_features)
    bic : float
        Bayesian information criterion of the chosen mixture on the label's points.
    n_iter : int
        EM iterations of the chosen mixture (1 for the closed-form single Gaussian).
    """

    weights: NDArray[np.float64]
    means: NDArray[np.float64]
    covariances: NDArray[np.float64]
    bic: float
    n_iter: int = 1

    @property
    def n_components(self) -> int:
        return int(self.weights.shape[0])


def _mixture_seed(random_state: Any) -> int:
    """The seed of a fit's candidate mixtures: one draw from ``random_state``'s stream (a
    seed's draw kept, as it is the same every time)."""
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        return _seed_of_int(int(random_state))
    return int(check_random_state(random_state).randint(np.iinfo(np.int32).max))


@functools.lru_cache(maxsize=256)
def _seed_of_int(seed: int) -> int:
    return int(np.random.RandomState(seed).randint(np.iinfo(np.int32).max))


def _shrunk_gaussian(
    X: NDArray[np.float64], prior_cov: NDArray[np.float64], prior_strength: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and shrunk covariance of ``X``: ``(n S + kappa Sigma0) / (n + kappa)``.

    This is the posterior-mean covariance under a conjugate prior centred on ``Sigma0`` with
    ``kappa`` pseudo-points. One point gives ``kappa / (1 + kappa) Sigma0``; many points give the
    sample covariance. CBA starts from a single demonstration, which a plain maximum-likelihood
    Gaussian (or scikit-learn's ``GaussianMixture``) cannot fit.
    """
    n = X.shape[0]
    mean = column_mean(X)
    diff = X - mean
    scatter = diff.T @ diff
    cov = (scatter + prior_strength * prior_cov) / (n + prior_strength)
    return mean, cov


def _gaussian_loglik(
    X: NDArray[np.float64], mean: NDArray[np.float64], cov: NDArray[np.float64]
) -> float:
    chol = np.linalg.cholesky(cov)
    z = np.linalg.solve(chol, (X - mean).T)
    log_det = 2.0 * np.log(np.diag(chol)).sum()
    d = X.shape[1]
    return float(-0.5 * (np.sum(z * z) + X.shape[0] * (d * _LOG_2PI + log_det)))


def fit_label_mixture(
    X: NDArray[np.float64],
    *,
    max_components: int,
    prior_cov: NDArray[np.float64],
    prior_strength: float,
    min_points_per_component: int,
    reg_covar: float,
    n_init: int,
    max_iter: int,
    tol: float,
    seed: int,
    cache: FitCache | None = None,
    warm_start_from: int | None = None,
    fitter: type[EMFitter] | None = None,
) -> LabelMixture:
    """Fit the mixture of one label, choosing its number of components by BIC.

    Candidates are 1 .. ``min(max_components, n // min_points_per_component)`` components. The
    one-component candidate is the shrunk Gaussian of :func:`_shrunk_gaussian` (so a label with
    one point works); larger candidates are the fits scikit-learn's ``GaussianMixture`` makes,
    computed by ``fitter`` (default :class:`EMFitter`: the wing's vectorised EM,
    :func:`~choicelfd.accel.em.fit_full_mixture`). The result is a pure function of its
    arguments, so a caller may cache it by the label's points: with ``cache`` (a
    :class:`~choicelfd.accel.cache.FitCache`), the candidates with two or more components are
    looked up by the label's points and settings before they are fitted.

    With ``warm_start_from`` (an int), a label of more points than that starts each
    candidate's EM from the same candidate fitted on its first points instead of from
    k-means (:func:`_checkpoint`); see :class:`GMMClassifier`.
    """
    n, d = X.shape
    mean, cov = _shrunk_gaussian(X, prior_cov, prior_strength)
    n_params_1 = d + d * (d + 1) / 2
    best = LabelMixture(
        weights=np.ones(1),
        means=mean[None, :],
        covariances=cov[None, :, :],
        bic=-2.0 * _gaussian_loglik(X, mean, cov) + n_params_1 * np.log(n),
    )
    k_max = min(max_components, n // max(min_points_per_component, 1))
    make = EMFitter if fitter is None else fitter
    candidates = _Candidates(make(reg_covar, n_init, max_iter, tol, seed), cache, warm_start_from)
    for k in range(2, k_max + 1):
        candidate = candidates.fit(X, k)
        if candidate is None:  # GaussianMixture would have raised: stop
            break
        if candidate.bic < best.bic:
            best = candidate
    return best


def _checkpoint(n: int, first: int) -> int | None:
    """The largest of ``first``, then each previous one plus a quarter, below ``n``; ``None``
    when ``n <= first``. A label's points up to it are a prefix the label keeps while it
    grows by up to a quarter, so a retrain after one more demonstration finds its fit again.
    """
    if n <= first:
        return None
    c = first
    while (nxt := c + max(c // 4, 1)) < n:
        c = nxt
    return c


class EMFitter:
    """The candidate mixtures of one label, cold (from k-means) or warm (from an earlier
    candidate), by the wing's vectorised EM (:mod:`choicelfd.accel.em`); ``None`` where
    ``GaussianMixture`` would refuse the data."""

    def __init__(self, reg_covar: float, n_init: int, max_iter: int, tol: float, seed: int) -> None:
        self.reg_covar, self.n_init, self.max_iter, self.tol, self.seed = (
            reg_covar,
            n_init,
            max_iter,
            tol,
            seed,
        )

    @property
    def settings(self) -> tuple[float, int, int, float, int]:
        """What a candidate depends on besides its points and its number of components."""
        return self.reg_covar, self.n_init, self.max_iter, self.tol, self.seed

    def cold(self, X: NDArray[np.float64], k: int) -> LabelMixture | None:
        try:
            fit = fit_full_mixture(
                X,
                k,
                reg_covar=self.reg_covar,
                n_init=self.n_init,
                max_iter=self.max_iter,
                tol=self.tol,
                seed=self.seed,
            )
        except ValueError:
            return None
        return _from_em(fit)

    def warm(self, X: NDArray[np.float64], init: LabelMixture) -> LabelMixture | None:
        try:
            fit = fit_mixture_from(
                X,
                init.weights,
                init.means,
                init.covariances,
                reg_covar=self.reg_covar,
                max_iter=self.max_iter,
                tol=self.tol,
            )
        except ValueError:
            return None
        return _from_em(fit)


class _Candidates:
    """The ``k``-component candidates of one label's fit: from the cache, else from the
    fitter, cold or warm-started."""

    def __init__(
        self, fitter: EMFitter, cache: FitCache | None, warm_start_from: int | None
    ) -> None:
        self.fitter = fitter
        self.cache = cache
        self.first = warm_start_from
        self._keys: dict[int, tuple[bytes, tuple[int, ...]]] = {}  # prefix length -> key

    def fit(self, X: NDArray[np.float64], k: int) -> LabelMixture | None:
        """The candidate of ``k`` components on ``X`` (a prefix of the label's points)."""
        start = None if self.first is None else _checkpoint(X.shape[0], self.first)
        key = None
        if self.cache is not None:
            n = X.shape[0]
            if n not in self._keys:
                self._keys[n] = points_key(X)
            warm = None if start is None else self.first  # cold and warm fits differ
            key = (self._keys[n], k, *self.fitter.settings, warm)
            found, value = self.cache.get(key)
            if found:
                return value
        candidate = None
        if start is not None:
            init = self.fit(X[:start], k)
            if init is not None:
                candidate = self.fitter.warm(X, init)
        if candidate is None:  # cold, or a warm start that failed
            candidate = self.fitter.cold(X, k)
        if key is not None:
            self.cache.put(key, candidate)  # type: ignore[union-attr]
        return candidate


def _from_em(fit: MixtureFit) -> LabelMixture:
    return LabelMixture(fit.weights, fit.means, fit.covariances, fit.bic, fit.n_iter)


def fitted_mixture(gm: GaussianMixture, X: NDArray[np.float64]) -> LabelMixture | None:
    """``gm`` fitted on ``X`` as a :class:`LabelMixture` (``None`` where it refuses the data)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        try:
            gm.fit(X)
        except ValueError:  # e.g. fewer distinct points than components
            return None
    return LabelMixture(
        weights=gm.weights_.copy(),
        means=gm.means_.copy(),
        covariances=gm.covariances_.copy(),
        bic=float(gm.bic(X)),
        n_iter=int(gm.n_iter_),
    )


def data_scale(X: NDArray[np.float64]) -> float:
    """The mean per-feature variance of ``X`` (1 when it has no spread)."""
    var = float(column_var(X).mean()) if X.shape[0] > 1 else 0.0
    return var if var > 0 else 1.0


# The least regularisation, as a share of the data's mean variance. A covariance whose smallest
# eigenvalue is below about 1e-15 of its largest is singular to float64 (a Cholesky factor
# fails or is rounding noise), so an absolute reg_covar of 1e-6 on data of variance 1e18 (states
# in nanometres) leaves a collapsed component unfactorisable and its label falls back to fewer
# components than the same data in millimetres. Three orders of magnitude above that limit.
_MIN_RELATIVE_REG = 1e-12


def regularisation(reg_covar: float, X: NDArray[np.float64]) -> float:
    """The regularisation a fit on ``X`` adds to its covariances, in the data's units.

    ``reg_covar``, but at most ``reg_covar`` times the data's mean per-feature variance (so on
    small scales it cannot swamp the spread) and at least ``1e-12`` times it (so on large scales
    a collapsed component stays positive definite in floating point).
    """
    scale = data_scale(X)
    return max(reg_covar * min(1.0, scale), _MIN_RELATIVE_REG * scale)


def prior_covariance(X: NDArray[np.float64], prior_scale: float, reg_covar: float) -> NDArray:
    """The covariance a label with one point gets: ``prior_scale`` times the data's variance.

    Per feature, the variance of all training points; a feature with no spread takes the mean
    variance of the others (or 1 when no feature has spread, as with a single demonstration).
    """
    var = column_var(X) if X.shape[0] > 1 else np.zeros(X.shape[1])
    spread = var > 0
    var = np.where(spread, var, var[spread].mean()) if spread.any() else np.ones_like(var)
    return np.diag(prior_scale * var + reg_covar)


class GMMClassifier(ParamNamesOnce, ClassifierMixin, BaseEstimator):
    """Gaussian-mixture policy classifier with per-component decision boundaries.

    One Gaussian mixture per label, its number of components chosen by BIC over
    ``1 .. max_components`` (never more than its points allow), the label prior proportional
    to its point count. Besides scikit-learn's ``predict`` and ``predict_proba`` it offers
    :meth:`classify`, the ``C : s -> (a, c, db)`` of the paper (section IV-A): the label, its
    confidence, and the index of the Gaussian component (the *decision boundary*) that carried it.

    Parameters
    ----------
    max_components : int, default=4
        Largest number of Gaussian components per label.
    confidence : {"posterior", "component"}, default="posterior"
        ``"posterior"``: the posterior probability of the predicted label. ``"component"``: the
        largest single component's share of the total weighted density.
    prior_scale : float, default=0.01
        A label's prior covariance is ``prior_scale`` times the variance of all training points
        (per feature): a label with one point is a Gaussian with a tenth of the data's spread.
    prior_strength : float or None, default=None
        Pseudo-point count ``kappa`` of the prior in the one-component fit,
        ``(n S + kappa Sigma0) / (n + kappa)``. ``None`` means ``n_features + 1``, the smallest
        count for which the prior alone is a proper covariance.
    min_points_per_component : int or None, default=None
        A label with ``n`` points tries at most ``n // min_points_per_component`` components.
        ``None`` means ``n_features + 1``, the points a full covariance needs.
    reg_covar : float, default=1e-6
        Added to the diagonal of every covariance, as in ``GaussianMixture``, in the data's units,
        but never more than ``reg_covar`` times the mean per-feature variance of the training
        points (on data of small scale it is relative, so it cannot swamp the data's spread) and
        never less than ``1e-12`` times it (on data of large scale a collapsed component stays
        positive definite in floating point); ``reg_covar_`` is the value used.
    n_init, max_iter, tol
        Passed to ``GaussianMixture`` for the candidates with two or more components.
    warm_start_from : int or None, default=None
        ``None``: every candidate's EM starts from k-means, as ``GaussianMixture``'s does.
        An int ``m``: a label of more than ``m`` points starts each candidate's EM from the
        same candidate fitted on its first ``c`` points instead, ``c`` the largest of ``m``,
        ``m + m // 4``, ... below its count (that fit warm-started the same way, down to a
        cold fit on ``m`` points). The fit is still a function of the label's points, the
        same whether refitted from a file or after every demonstration, but it is another
        local optimum than the cold fit's: on the obstacle demonstrations the parameters
        mostly moved by 1e-5 to 1e-2 of their size, and a label may choose another number of
        components. A retrain after one more demonstration then runs a few EM iterations
        where the cold fit runs k-means and 4-25 (docs, Performance). For sessions of
        thousands of demonstrations; labels of at most ``m`` points are fitted as without it.
    random_state : int, RandomState instance or None, default=None
        Seeds the mixture initialisations.

    Attributes
    ----------
    classes_ : ndarray of shape (n_classes,)
    n_features_in_ : int
    mixtures_ : list of LabelMixture
        The mixture of each class, in the order of ``classes_``.
    means_ : ndarray of shape (n_boundaries, n_features)
        Means of all components, class by class.
    component_class_ : ndarray of shape (n_boundaries,)
        Index into ``classes_`` of each component's class.
    n_boundaries_ : int
        Number of components over all classes; ``classify`` returns indices below it.
    class_prior_ : ndarray of shape (n_classes,)
    n_iter_ : int
        Most EM iterations any label's chosen mixture took.
    reg_covar_ : float
        The regularisation added to the covariances in this fit, in the data's units.
    degenerate_ : bool
        Some label with several points has no spread along a feature the data spreads along
        (one-hot or discrete states): its covariances collapse to the regularisation, so its
        confidence is not meaningful; a ``logging`` warning says so (once per process).

    Examples
    --------
    >>> import numpy as np
    >>> from choicelfd import GMMClassifier
    >>> X = np.array([[0.0, 0.0], [0.1, 0.2], [5.0, 5.0], [5.2, 4.9]])
    >>> clf = GMMClassifier(random_state=0).fit(X, ["F", "F", "L", "L"])
    >>> labels, confidence, boundary = clf.classify([[0.05, 0.1], [5.1, 5.0]])
    >>> labels.tolist()
    ['F', 'L']
    >>> bool(confidence.min() > 0.99)
    True
    """

    #: How the candidates with two or more components are fitted (the wing's EM).
    _FITTER: ClassVar[type[EMFitter]] = EMFitter

    _parameter_constraints: ClassVar[dict[str, list[Any]]] = {
        "max_components": [Interval(Integral, 1, None, closed="left")],
        "confidence": [StrOptions({"posterior", "component"})],
        "prior_scale": [Interval(Real, 0, None, closed="neither")],
        "prior_strength": [Interval(Real, 0, None, closed="neither"), None],
        "min_points_per_component": [Interval(Integral, 1, None, closed="left"), None],
        "reg_covar": [Interval(Real, 0, None, closed="left")],
        "n_init": [Interval(Integral, 1, None, closed="left")],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left")],
        "warm_start_from": [Interval(Integral, 2, None, closed="left"), None],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        max_components: int = 4,
        *,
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
        self.max_components = max_components
        self.confidence = confidence
        self.prior_scale = prior_scale
        self.prior_strength = prior_strength
        self.min_points_per_component = min_points_per_component
        self.reg_covar = reg_covar
        self.n_init = n_init
        self.max_iter = max_iter
        self.tol = tol
        self.warm_start_from = warm_start_from
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.poor_score = False
        return tags

    # -- fitting -------------------------------------------------------------------------------

    def fit(
        self,
        X: ArrayLike,
        y: ArrayLike,
        *,
        fit_cache: FitCache | None = None,
        label_names: Sequence[str] | None = None,
        check_input: bool = True,
    ) -> GMMClassifier:
        """Fit one Gaussian mixture per label.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            States.
        y : array-like of shape (n_samples,)
            Labels; a label may have a single point.
        fit_cache : FitCache, optional
            Mixtures of earlier fits, looked up by a label's points: a label whose points did
            not change is not refitted (the result is the same).
        label_names : sequence of str, optional
            How the log names each label of ``classes_`` (default: ``str`` of the label), for a
            caller that fits on codes of its own.
        check_input : bool, default=True
            ``False`` skips the checks of ``X`` and ``y``, as scikit-learn's trees allow: for a
            caller that gives a finite float64 array and integer labels (the policy does).

        Returns
        -------
        self : GMMClassifier
        """
        self._validate_params()
        Xv: NDArray[np.float64]
        if check_input:
            Xv, y = validate_data(self, X, y, dtype=np.float64)
            check_classification_targets(y)
        else:
            Xv = X  # type: ignore[assignment]
            self.n_features_in_ = Xv.shape[1]
        self.classes_, y_codes = np.unique(y, return_inverse=True)
        seed = _mixture_seed(self.random_state)
        self.reg_covar_ = regularisation(self.reg_covar, Xv)
        settings = self._label_settings(Xv)
        mixtures = [
            fit_label_mixture(
                Xv[y_codes == c], seed=seed, cache=fit_cache, fitter=self._FITTER, **settings
            )
            for c in range(len(self.classes_))
        ]
        counts = np.bincount(y_codes, minlength=len(self.classes_))
        self._set_mixtures(mixtures, counts / counts.sum())
        self._check_degenerate(Xv, y_codes, label_names)
        return self

    def _check_degenerate(
        self,
        X: NDArray[np.float64],
        y_codes: NDArray[np.intp],
        label_names: Sequence[str] | None = None,
    ) -> None:
        """Flag (and log) a fit in which a label has no spread along some feature."""
        spread = column_var(X) > self.reg_covar_
        flat = [
            str(self.classes_[c]) if label_names is None else label_names[int(self.classes_[c])]
            for c in range(len(self.classes_))
            if (y_codes == c).sum() > 1
            and (column_var(X[y_codes == c])[spread] <= self.reg_covar_).any()
        ]
        self.degenerate_ = bool(flat)
        if flat:
            global _WARNED_DEGENERATE
            level = logging.DEBUG if _WARNED_DEGENERATE else logging.WARNING
            _WARNED_DEGENERATE = True
            logger.log(
                level,
                "GMMClassifier: labels %s have no spread along some feature (one-hot or discrete "
                "states?): their covariances collapse to the regularisation (reg_covar_=%.3g) "
                "and their confidences near 1 are not meaningful; scale such features, pass a "
                "larger reg_covar, or a tree-based classifier (ConfidencePolicy's "
                "classifier='auto' takes a forest where it is more accurate)",
                ", ".join(flat[:5]),
                self.reg_covar_,
            )

    def _label_settings(self, X: NDArray[np.float64]) -> dict[str, Any]:
        """Arguments of :func:`fit_label_mixture` shared by every label of this fit."""
        d = X.shape[1]
        return {
            "max_components": self.max_components,
            "prior_cov": prior_covariance(X, self.prior_scale, self.reg_covar_),
            "prior_strength": float(d + 1 if self.prior_strength is None else self.prior_strength),
            "min_points_per_component": (
                d + 1 if self.min_points_per_component is None else self.min_points_per_component
            ),
            "reg_covar": self.reg_covar_,
            "n_init": self.n_init,
            "max_iter": self.max_iter,
            "tol": self.tol,
            "warm_start_from": self.warm_start_from,
        }

    def _set_mixtures(self, mixtures: list[LabelMixture], class_prior: NDArray) -> None:
        """Flatten the per-label mixtures into the component arrays ``classify`` uses."""
        self.mixtures_ = mixtures
        self.n_iter_ = max(m.n_iter for m in mixtures)
        self.class_prior_ = np.asarray(class_prior, dtype=np.float64)
        self.component_class_ = np.concatenate(
            [np.full(m.n_components, c, dtype=np.intp) for c, m in enumerate(mixtures)]
        )
        self.means_ = np.concatenate([m.means for m in mixtures])
        self.covariances_ = np.concatenate([m.covariances for m in mixtures])
        weights = np.concatenate([self.class_prior_[c] * m.weights for c, m in enumerate(mixtures)])
        chol = np.linalg.cholesky(self.covariances_)
        # Precision Cholesky factors U with U U^T = Sigma^-1, so that z = (x - mu) U is whitened.
        eye = np.eye(self.means_.shape[1])
        self.precisions_cholesky_ = np.linalg.solve(chol, eye).transpose(0, 2, 1)
        log_det_prec = np.log(np.diagonal(self.precisions_cholesky_, axis1=1, axis2=2)).sum(axis=1)
        d = self.means_.shape[1]
        # log(prior * weight) + log normaliser of each component, added to -|z|^2 / 2.
        with np.errstate(divide="ignore"):
            self.log_component_offset_ = np.log(weights) + log_det_prec - 0.5 * d * _LOG_2PI
        self.n_boundaries_ = int(self.means_.shape[0])
        self._table = ComponentTable.build(
            self.means_,
            self.precisions_cholesky_,
            self.log_component_offset_,
            self.component_class_,
            len(mixtures),
            self.confidence == "posterior",
        )

    # -- classification ------------------------------------------------------------------------

    def _check_X(self, X: ArrayLike) -> NDArray[np.float64]:
        check_is_fitted(self)
        return validate_data(self, X, reset=False, dtype=np.float64)

    def _log_component_density(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """log(prior_c w_ck N_ck(x)) for every row of ``X`` and every component: (n, K)."""
        # (n, K, d) whitened residuals; X @ U - mu @ U keeps it to one matmul per component.
        z = np.einsum("nd,kde->nke", X, self.precisions_cholesky_)
        z -= np.einsum("kd,kde->ke", self.means_, self.precisions_cholesky_)[None, :, :]
        return self.log_component_offset_ - 0.5 * np.einsum("nke,nke->nk", z, z)

    def _classify_rows(
        self, X: NDArray[np.float64], posterior: bool = True
    ) -> tuple[NDArray[np.float64] | None, NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
        """Posterior (n, C) or ``None``, predicted class, confidence and boundary of one block
        of validated rows, from the component table."""
        return self._table.classify(X, posterior=posterior)

    def classify_codes(
        self, X: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
        """Posterior, class index, confidence and boundary of rows already validated.

        No checks: ``X`` must be a float64 array of shape (n_samples, ``n_features_in_``).
        """
        block = self._classify_rows
        if X.shape[0] <= _BLOCK_ROWS:
            return block(X)  # type: ignore[return-value]
        parts = [block(X[i : i + _BLOCK_ROWS]) for i in range(0, X.shape[0], _BLOCK_ROWS)]
        return tuple(np.concatenate(p) for p in zip(*parts, strict=True))  # type: ignore[return-value]

    def classify_one(self, x: NDArray[np.float64]) -> tuple[int, float, int]:
        """(class index, confidence, boundary) of one validated state of shape (n_features,)."""
        return self._table.classify_one(x)

    def classify_labels(
        self, X: NDArray[np.float64]
    ) -> tuple[NDArray, NDArray[np.float64], NDArray[np.intp]]:
        """(label from ``classes_``, confidence, boundary) of rows already validated, in blocks.

        The outputs are allocated once and filled a block of rows at a time, and the
        posterior, which only ``predict_proba`` returns, is never formed: the working memory
        stays near ``_BLOCK_ROWS`` rows whatever the batch. No checks: ``X`` must be a float64
        array of shape (n_samples, ``n_features_in_``).
        """
        n = X.shape[0]
        labels = np.empty(n, dtype=self.classes_.dtype)
        confidence = np.empty(n)
        boundary = np.empty(n, dtype=np.intp)
        for i in range(0, n, _BLOCK_ROWS):
            rows = slice(i, min(i + _BLOCK_ROWS, n))
            _, pred, conf, bnd = self._classify_rows(X[rows], posterior=False)
            labels[rows] = self.classes_[pred]
            confidence[rows] = conf
            boundary[rows] = bnd
        return labels, confidence, boundary

    def classify(self, X: ArrayLike) -> tuple[NDArray, NDArray[np.float64], NDArray[np.intp]]:
        """Classify states into (label, confidence, decision boundary).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        labels : ndarray of shape (n_samples,)
            The most probable label of each state, from ``classes_``.
        confidence : ndarray of shape (n_samples,)
            Confidence of that label, in [0, 1] (see the ``confidence`` parameter).
        boundary : ndarray of shape (n_samples,)
            Index of the predicted label's component with the largest weighted density.
        """
        return self.classify_labels(self._check_X(X))

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Posterior probability of each class, shape (n_samples, n_classes)."""
        X = self._check_X(X)
        return self.classify_codes(X)[0]

    def predict(self, X: ArrayLike) -> NDArray:
        """The most probable class of each state."""
        return self.classify_labels(self._check_X(X))[0]
