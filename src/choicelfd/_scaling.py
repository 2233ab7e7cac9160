"""Per-feature scale of the demonstrated states, so that no unit dominates the geometry.

The policy's distances (the novelty test, the neighbourhoods of the option finder and of the
choice rules) are Euclidean. Raw features in mixed units (metres beside metres per second, a
grid column beside a heading code) let the feature with the largest numbers decide every
distance. :func:`feature_scale` gives each feature a scale from its spread over the
demonstrations; the policy divides states by it before anything else.

The scale is the standard deviation *rounded to a power of two*. Two reasons:

- dividing by a power of two is exact in floating point, so a rescaled state is the raw one up to
  its exponent and nothing is lost or blurred by the division;
- the scale moves only when a feature's spread changes by more than a factor of about 1.4 (half
  an octave), so over a teaching session it changes a few times, not at every demonstration: the
  retrain after one more demonstration can reuse what the previous one computed on the same
  scaled states.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from choicelfd.accel.columns import column_var

__all__ = ["feature_scale"]


def feature_scale(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each feature's scale: its standard deviation over ``X``, rounded to a power of two.

    A feature with no spread (one value, or a single demonstration) gets scale 1: there is
    nothing to measure it against.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        Finite states.

    Returns
    -------
    scale : ndarray of shape (n_features,)
        Positive powers of two.

    Examples
    --------
    >>> import numpy as np
    >>> feature_scale(np.array([[0.0, 0.0, 5.0], [1000.0, 1.0, 5.0]])).tolist()
    [512.0, 0.5, 1.0]
    """
    if X.shape[0] < 2:
        return np.ones(X.shape[1])
    # std of the centred data in two passes: a large common offset does not swamp the spread
    sd = np.sqrt(column_var(X))
    scale = np.ones(X.shape[1])
    spread = np.isfinite(sd) & (sd > np.finfo(np.float64).tiny)
    scale[spread] = np.exp2(np.round(np.log2(sd[spread])))
    return scale
