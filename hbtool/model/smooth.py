"""tanh switching functions used by the paper's smoothed laws, with exact derivatives.

``sharpness = inf`` gives the sharp (nonsmooth) limit: ``sign`` and a zero derivative
away from the switch. tanh and sech^2 are evaluated from ``exp(-2|u|)`` so that the very
large sharpness values of the paper (1e10 1/m on 1e-4 m deflections) neither overflow nor
lose the derivative to cancellation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def smooth_sign(x: ArrayLike, sharpness: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """tanh(s x) and its derivative s sech^2(s x).

    Parameters
    ----------
    x : array_like
        Argument (any unit).
    sharpness : float
        s in 1/[unit of x]; ``inf`` for ``sign(x)`` (derivative 0).

    Returns
    -------
    value, derivative : ndarray
        Same shape as ``x``.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.smooth import smooth_sign
    >>> value, slope = smooth_sign([-1.0, 0.0, 2.0], np.inf)
    >>> value.tolist(), slope.tolist()
    ([-1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    >>> value, slope = smooth_sign(0.0, 10.0)
    >>> float(value), float(slope)
    (0.0, 10.0)
    """
    x = np.asarray(x, dtype=float)
    if np.isinf(sharpness):
        return np.sign(x), np.zeros_like(x)
    u = sharpness * x
    # one transcendental for both, e = exp(-2|u|): tanh|u| = (1 - e) / (1 + e) (absolute error
    # ~1e-16, the relative one grows near the switch, where tanh itself is ~0) and
    # sech^2 u = 4 e / (1 + e)^2 (relative error ~1e-16 at any |u|); about 1.8x faster than
    # tanh and exp separately, and this is most of the clutch law's cost
    e = np.exp(-2.0 * np.abs(u))
    inv = 1.0 / (1.0 + e)
    return np.copysign((1.0 - e) * inv, u), sharpness * 4.0 * e * inv * inv
