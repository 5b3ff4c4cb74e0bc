"""Linear analysis of M q'' + C q' + K q = F: natural frequencies, damping ratios, FRFs.

Generic in (M, C, K); :mod:`hbtool.driveline.linear` applies it to the LTI driveline of spec
section 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.damping import flexible_modes, undamped_modes
from hbtool.exceptions import ModelError


@dataclass(frozen=True)
class ModalResult:
    """Flexible modes of a linear system.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (m,)
        Undamped natural frequencies [Hz], ascending, rigid-body modes excluded.
    damping_ratios : ndarray, shape (m,)
        Damping ratio of each mode, from the damped (state-space) eigenvalues.
    shapes : ndarray, shape (n, m)
        Mass-normalised undamped mode shapes (columns).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.linear import ModalResult
    >>> modes = ModalResult(frequencies_hz=np.array([7.6]), damping_ratios=np.array([0.05]),
    ...                     shapes=np.array([[1.0]]))
    >>> modes.frequencies_hz.tolist(), modes.damping_ratios.tolist()
    ([7.6], [0.05])
    """

    frequencies_hz: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    shapes: NDArray[np.float64]


def damped_eigenvalues(mass: NDArray, damping: NDArray, stiffness: NDArray) -> NDArray[np.complex128]:
    """Eigenvalues s of det(s^2 M + s C + K) = 0 (state-space companion form).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.linear import damped_eigenvalues
    >>> s = damped_eigenvalues(np.eye(1), np.array([[0.2]]), np.array([[4.0]]))   # s^2 + 0.2 s + 4
    >>> sorted(np.round(s, 4).tolist(), key=lambda z: z.imag)
    [(-0.1-1.9975j), (-0.1+1.9975j)]
    """
    n = mass.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(mass, stiffness), -np.linalg.solve(mass, damping)]])
    return scipy.linalg.eigvals(a)


def modal_analysis(
    mass: ArrayLike, damping: ArrayLike, stiffness: ArrayLike, rigid_modes: int | None = None
) -> ModalResult:
    """Natural frequencies, damping ratios and mode shapes of the flexible modes.

    Each undamped mode is paired with the damped eigenvalue (upper half-plane) closest to
    i w_r; its damping ratio is -Re(s)/|s|.

    Parameters
    ----------
    mass, damping, stiffness : array_like, shape (n, n)
    rigid_modes : int, optional
        Number of rigid-body modes when the structure of the model says it (see
        :func:`hbtool.eom.damping.flexible_modes`).

    Returns
    -------
    ModalResult

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.linear import modal_analysis
    >>> modes = modal_analysis([[1.0]], [[0.2]], [[4.0]])   # w = 2 rad/s, zeta = 0.2 / (2 * 2)
    >>> np.round(2 * np.pi * modes.frequencies_hz, 6).tolist(), np.round(modes.damping_ratios, 6).tolist()
    ([2.0], [0.05])
    >>> free_pair = modal_analysis(np.eye(2), np.zeros((2, 2)), [[1.0, -1.0], [-1.0, 1.0]])
    >>> free_pair.shapes.shape   # the rigid-body mode is dropped
    (2, 1)
    """
    m, c, k = (np.asarray(x, dtype=float) for x in (mass, damping, stiffness))
    omega, phi = undamped_modes(m, k)
    flex = flexible_modes(omega, rigid_modes)
    _check_resolved(omega, flex)
    s = damped_eigenvalues(m, c, k)
    s = s[s.imag > 0]
    zeta = []
    for w in omega[flex]:
        j = int(np.argmin(np.abs(np.abs(s) - w))) if s.size else -1
        zeta.append(float(-s[j].real / abs(s[j])) if j >= 0 else 1.0)
    return ModalResult(omega[flex] / (2 * np.pi), np.asarray(zeta), phi[:, flex])


#: Largest accepted bound on the relative eigenvalue error of the lowest flexible mode
#: (eps lambda_max / lambda_min; 1 % on lambda, 0.5 % on its frequency).
EIGENVALUE_RTOL = 1e-2


def _check_resolved(omega: NDArray, flex: NDArray) -> None:
    # the eigensolver's absolute eigenvalue error is about eps * lambda_max: a stiffness many
    # decades above the rest leaves the low modes as rounding noise (0 Hz, random damping)
    lam = omega[flex] ** 2
    if lam.size == 0:
        return
    floor = np.finfo(float).eps * float(np.max(omega) ** 2) / EIGENVALUE_RTOL
    if not float(lam.min()) >= floor:
        hz = 1.0 / (2 * np.pi)
        raise ModelError(
            f"natural frequencies below {floor**0.5 * hz:.3g} Hz are not resolved in double precision next to "
            f"the highest one ({np.max(omega) * hz:.3g} Hz), and the lowest flexible mode came out at "
            f"{max(float(lam.min()), 0.0) ** 0.5 * hz:.3g} Hz: lower the stiffest element's stiffness"
        )


def receptance(
    mass: ArrayLike, damping: ArrayLike, stiffness: ArrayLike, omega: ArrayLike, drive: int
) -> NDArray[np.complex128]:
    """Receptance H_j(w) = Q_j / F_drive of all coordinates, shape (n, len(omega)).

    Parameters
    ----------
    omega : array_like
        Angular frequencies [rad/s], > 0 for a system with a rigid-body mode.
    drive : int
        Index of the driven coordinate.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.linear import receptance
    >>> h = receptance([[1.0]], [[0.0]], [[4.0]], [1.0, 3.0], drive=0)   # 1 / (4 - w^2)
    >>> np.round(h.real, 6).tolist()
    [[0.333333, -0.2]]
    """
    m, c, k = (np.asarray(x, dtype=float) for x in (mass, damping, stiffness))
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    n = m.shape[0]
    if not 0 <= drive < n:
        raise ModelError(f"drive index {drive} is outside 0..{n - 1}")
    f = np.zeros(n)
    f[drive] = 1.0
    out = np.empty((n, w.size), dtype=complex)
    for i, wi in enumerate(w):
        out[:, i] = np.linalg.solve(k - wi**2 * m + 1j * wi * c, f)
    return out
