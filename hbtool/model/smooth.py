"""tanh switching functions used by the paper's smoothed laws, with exact derivatives.

``sharpness = inf`` gives the sharp (nonsmooth) limit: ``sign`` and a zero derivative
away from the switch. sech^2 is evaluated from ``exp(-2|u|)`` so that the very large
sharpness values of the paper (1e10 1/m on 1e-4 m deflections) neither overflow nor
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
    e = np.exp(-2.0 * np.abs(u))
    sech2 = 4.0 * e / (1.0 + e) ** 2
    return np.tanh(u), sharpness * sech2
