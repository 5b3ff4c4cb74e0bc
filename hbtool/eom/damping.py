"""Viscous damping matrices built from a linear model."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray


def undamped_modes(mass: NDArray, stiffness: NDArray) -> tuple[NDArray, NDArray]:
    """Eigenpairs of K phi = w^2 M phi, ascending, mass-normalised.

    Returns
    -------
    omega : ndarray, shape (n,)
        Angular natural frequencies [rad/s]; rigid-body modes give 0 (negative round-off
        eigenvalues are clipped).
    shapes : ndarray, shape (n, n)
        Mass-normalised mode shapes in columns.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.damping import undamped_modes
    >>> mass = np.eye(2)
    >>> stiffness = np.array([[1.0, -1.0], [-1.0, 1.0]])   # two unit inertias, one unit spring
    >>> omega, shapes = undamped_modes(mass, stiffness)
    >>> np.round(omega, 6).tolist()
    [0.0, 1.414214]
    >>> bool(np.allclose(shapes.T @ mass @ shapes, np.eye(2)))
    True
    """
    lam, phi = scipy.linalg.eigh(stiffness, mass)
    return np.sqrt(np.clip(lam, 0.0, None)), phi


def rigid_mode_mask(omega: NDArray, rtol: float = 1e-6) -> NDArray[np.bool_]:
    """True for the modes whose frequency is zero relative to the highest one.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.damping import rigid_mode_mask
    >>> rigid_mode_mask(np.array([1e-9, 1.0, 10.0])).tolist()
    [True, False, False]
    """
    return omega <= rtol * np.max(omega)


def flexible_modes(omega: NDArray, rigid_modes: int | None = None) -> NDArray[np.bool_]:
    """True for the flexible modes: all but the ``rigid_modes`` lowest (ascending ``omega``), or,
    without that count, all but those of :func:`rigid_mode_mask`.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.damping import flexible_modes
    >>> omega = np.array([1e-3, 1.0, 1e4])        # a very soft mode, not a rigid one
    >>> flexible_modes(omega, rigid_modes=0).tolist(), flexible_modes(omega).tolist()
    ([True, True, True], [False, True, True])
    """
    if rigid_modes is None:
        return ~rigid_mode_mask(omega)
    flex = np.ones(omega.size, dtype=bool)
    flex[: int(rigid_modes)] = False
    return flex


def modal_damping_matrix(mass: NDArray, stiffness: NDArray, ratio: float, rigid_modes: int | None = None) -> NDArray:
    """C = M Phi diag(2 zeta w_r) Phi^T M over the flexible modes; rigid-body modes undamped.

    Parameters
    ----------
    mass, stiffness : ndarray, shape (n, n)
    ratio : float
        Modal damping ratio zeta of every flexible mode.
    rigid_modes : int, optional
        Number of rigid-body modes, when the model's structure says it (the lowest modes);
        default: those of zero frequency relative to the highest (:func:`rigid_mode_mask`),
        which cannot tell a very soft mode from a rigid one when stiffnesses span 12 decades.

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric; annihilates the rigid-body modes, so damping does not resist steady rotation.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.damping import modal_damping_matrix
    >>> modal_damping_matrix(np.array([[2.0]]), np.array([[8.0]]), 0.1)   # 2 zeta w m = 2 * 0.1 * 2 * 2
    array([[0.8]])
    >>> c = modal_damping_matrix(np.eye(2), np.array([[1.0, -1.0], [-1.0, 1.0]]), 0.05)
    >>> np.round(c, 6).tolist(), np.round(c @ [1.0, 1.0], 12).tolist()
    ([[0.070711, -0.070711], [-0.070711, 0.070711]], [0.0, 0.0])
    """
    omega, phi = undamped_modes(mass, stiffness)
    flex = flexible_modes(omega, rigid_modes)
    mp = mass @ phi[:, flex]
    c = mp @ np.diag(2.0 * ratio * omega[flex]) @ mp.T
    return 0.5 * (c + c.T)
