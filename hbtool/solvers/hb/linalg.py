"""Dense LU factorisation as the Newton solvers need it."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg
from numpy.typing import NDArray


def lu_factor_shifted(jac: NDArray[np.float64]) -> tuple | None:
    """LU factors of jac, shifted by a tiny multiple of the identity when it is singular.

    A neutral direction (e.g. the mean position of a free body inside a clearance, which
    no force fixes) makes the Jacobian exactly singular while the residual has no component
    along it; the shift mu = 1e-12 max|J| turns the step into the (nearly) least-norm one
    instead of failing. Returns None when even the shifted matrix cannot be factorised.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.linalg import lu_factor_shifted
    >>> lu, piv = lu_factor_shifted(np.array([[1.0, 0.0], [0.0, 0.0]]))   # singular: shifted
    >>> float(abs(lu[1, 1])) > 0
    True
    """
    with np.errstate(all="ignore"), warnings.catch_warnings():
        # the singular case is handled below; scipy's LinAlgWarning would only be noise
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        try:
            lu = scipy.linalg.lu_factor(jac, check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            return None
        d = np.abs(np.diag(lu[0]))
        big = float(np.max(np.abs(jac))) if jac.size else 1.0
        if np.all(np.isfinite(d)) and d.min() > 1e-13 * big:
            return lu
        try:
            return scipy.linalg.lu_factor(jac + 1e-12 * big * np.eye(jac.shape[0]), check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            return None
