"""The component table: a fitted mixture classifier's components, laid out to classify fast.

:class:`ComponentTable` lays out the Gaussian components of a fitted
:class:`~choicelfd.GMMClassifier` so that classifying states takes one matrix product and a handful
of whole-array operations: the whitened residuals ``x U_k - mu_k U_k`` of *all* ``K`` components
come from ``x @ [U_1 | ... | U_K]`` (a ``(d, K d)`` matrix), and the per-label sums of the
weighted densities from a product with a ``(K, n_labels)`` indicator matrix. Its straightforward
twin (``einsum`` over a ``(n, K, d)`` array and one ``scipy.special.logsumexp`` per label) is in
the tests; they agree to rounding, and the table is several times faster (docs, Performance).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ComponentTable"]

_EXP_FLOOR = -700.0


@dataclass(frozen=True, eq=False)
class ComponentTable:
    """The components of a fitted GMM policy classifier, arranged for fast classification.

    Attributes
    ----------
    whiten : ndarray of shape (n_features, n_components * n_features)
        ``[U_1 | ... | U_K]``, the precision Cholesky factors side by side.
    shift : ndarray of shape (n_components * n_features,)
        ``[mu_1 U_1, ..., mu_K U_K]``.
    offset : ndarray of shape (n_components,)
        ``log(prior * weight) + log normaliser`` of each component.
    whiten_t : ndarray of shape (n_components * n_features, n_features)
        ``whiten`` transposed, for the component-major batch path.
    half_block : ndarray of shape (n_components * n_features, n_components)
        Sums each component's ``n_features`` squared residuals, times ``-1/2``, for one state.
    indicator : ndarray of shape (n_components, n_classes)
        1 where a component belongs to a class.
    component_class : ndarray of shape (n_components,)
        The class index of each component.
    class_components : tuple of ndarray
        The component indices of each class.
    posterior : bool
        Confidence is the label's posterior (else the best component's share).
    """

    whiten: NDArray[np.float64]
    whiten_t: NDArray[np.float64]
    half_block: NDArray[np.float64]
    shift: NDArray[np.float64]
    offset: NDArray[np.float64]
    indicator: NDArray[np.float64]
    component_class: NDArray[np.intp]
    class_components: tuple[NDArray[np.intp], ...]
    posterior: bool

    @classmethod
    def build(
        cls,
        means: NDArray[Any],
        precisions_cholesky: NDArray[Any],
        log_component_offset: NDArray[Any],
        component_class: NDArray[Any],
        n_classes: int,
        posterior: bool,
    ) -> ComponentTable:
        """Arrange the components of a fitted classifier (see :class:`ComponentTable`)."""
        k, d = means.shape
        whiten = np.ascontiguousarray(precisions_cholesky.transpose(1, 0, 2).reshape(d, k * d))
        shift = np.einsum("kd,kde->ke", means, precisions_cholesky).reshape(k * d)
        member = component_class[:, None] == np.arange(n_classes)[None, :]
        return cls(
            whiten=whiten,
            whiten_t=np.ascontiguousarray(whiten.T),
            half_block=-0.5 * np.repeat(np.eye(k), d, axis=0),
            shift=shift,
            offset=np.asarray(log_component_offset, dtype=np.float64),
            indicator=member.astype(np.float64),
            component_class=np.asarray(component_class, dtype=np.intp),
            class_components=tuple(np.flatnonzero(member[:, c]) for c in range(n_classes)),
            posterior=posterior,
        )

    def classify_one(self, x: NDArray[np.float64]) -> tuple[int, float, int]:
        """(class index, confidence, boundary) of one state of shape (n_features,)."""
        z = x @ self.whiten
        z -= self.shift
        z *= z
        log_dens = z @ self.half_block  # -|z_k|^2 / 2, a product rather than a reshape-sum
        log_dens += self.offset
        j = int(log_dens.argmax())
        dens = np.exp(log_dens - log_dens[j])
        per_class = dens @ self.indicator
        pred = int(per_class.argmax())
        if self.component_class[j] == pred:  # the densest component is the label's: its boundary
            boundary = j
        else:
            comps = self.class_components[pred]
            boundary = int(comps[log_dens[comps].argmax()])
        top = per_class[pred] if self.posterior else dens[boundary]
        return pred, float(top / per_class.sum()), boundary

    def classify(
        self, X: NDArray[np.float64], *, posterior: bool = True
    ) -> tuple[NDArray[np.float64] | None, NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
        """Posterior (n, C), class index, confidence and boundary of a block of states.

        With ``posterior=False`` the posterior is not formed (None in its place).

        Works component-major, on (K, n) arrays: numpy reduces over a leading axis of a few
        rows much faster than over a trailing axis of a few columns, and the per-row maxima,
        sums and arg-maxima over components and labels are most of the work.
        """
        n = X.shape[0]
        k, n_classes = self.indicator.shape
        z = self.whiten_t @ X.T
        z -= self.shift[:, None]
        z *= z
        # Each component's squared norm: add its d rows of z (rows k*d .. k*d+d-1) as whole
        # vectors; on 2-D states this is 1 add where a (K, K d) indicator product spent
        # K d multiply-adds per state (docs, Performance).
        zz = z.reshape(k, -1, n)
        sq = zz[:, 0].copy()
        for i in range(1, zz.shape[1]):
            sq += zz[:, i]
        sq *= -0.5
        sq += self.offset[:, None]
        log_dens = sq  # (K, n): offset - |z|^2 / 2, the same number, in place
        # Densities relative to each state's largest, so the largest is exactly 1 and sums >= 1.
        # Below -700 a term is under 1e-304, far below rounding of a sum >= 1; flooring it there
        # keeps np.exp off its slow subnormal path (about half of the terms on a policy map).
        rel = log_dens - log_dens.max(axis=0)
        np.maximum(rel, _EXP_FLOOR, out=rel)
        dens = np.exp(rel, out=rel)
        per_class = self.indicator.T @ dens  # (C, n)
        total = per_class.sum(axis=0)
        # First maximum over the labels, then over the predicted label's components, as
        # argmax would pick them, by running comparisons along the short axis; the masked
        # copies write in place where boolean indexing gathered and scattered.
        pred = np.zeros(n, dtype=np.intp)
        best = per_class[0].copy()
        better = np.empty(n, dtype=bool)
        for c in range(1, n_classes):
            np.greater(per_class[c], best, out=better)
            np.copyto(pred, c, where=better)
            np.maximum(best, per_class[c], out=best)
        # Within each label its first densest component, then the predicted label's. The
        # predicted label holds a component of density > 0 (its sum is at least the densest
        # component's 1), so starting from its first component picks what the reference picks.
        boundary = np.zeros(n, dtype=np.intp)
        own = np.empty(n, dtype=bool)
        top = np.empty(n)
        arg = np.empty(n, dtype=np.intp)
        for c, comps in enumerate(self.class_components):
            if comps.shape[0] == 0:
                continue
            np.equal(pred, c, out=own)
            if comps.shape[0] == 1:
                np.copyto(boundary, comps[0], where=own)
                continue
            np.copyto(top, log_dens[comps[0]])
            arg.fill(comps[0])
            for j in comps[1:]:
                np.greater(log_dens[j], top, out=better)
                np.copyto(arg, j, where=better)
                np.maximum(top, log_dens[j], out=top)
            np.copyto(boundary, arg, where=own)
        confidence = best / total if self.posterior else dens[boundary, np.arange(n)] / total
        return (per_class / total).T if posterior else None, pred, confidence, boundary
