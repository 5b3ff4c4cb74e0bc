"""Linear analysis of the LTI driveline (spec section 2): modes and mobility FRFs.

The generic modal analysis and receptance of :mod:`hbtool.solvers.linear` applied to the
driveline's matrices (linear clutch, meshes in contact).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.driveline import (
    damping_matrix,
    deformation_matrix,
    element_stiffnesses,
    mass_matrix,
    relative_damping_matrix,
    relative_mass_matrix,
    stiffness_matrix,
)
from hbtool.exceptions import ModelError
from hbtool.model.driveline import BODY_NAMES, Driveline
from hbtool.model.vehicle import Damping
from hbtool.solvers.linear import ModalResult, modal_analysis, receptance


def driveline_modes(driveline: Driveline, damping: Damping) -> ModalResult:
    """Flexible modes of the LTI driveline (linear clutch, meshes in contact).

    Computed in the relative coordinates, where the rigid-body mode is absent exactly;
    the mode shapes are returned in absolute coordinates (6 bodies), M-normalised.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> v = load_vehicle()
    >>> [round(float(f), 1) for f in driveline_modes(v.driveline, v.damping).frequencies_hz[:3]]
    [7.6, 60.6, 272.8]
    """
    mr = relative_mass_matrix(driveline)
    kd = np.diag(element_stiffnesses(driveline))
    cd = relative_damping_matrix(driveline, damping)
    rel = modal_analysis(mr, cd, kd, rigid_modes=0)  # relative coordinates: no rigid-body mode
    # absolute shapes: theta = M^-1 P^T G^-1 d (the M-orthogonal complement of the rigid mode)
    p = deformation_matrix(driveline)
    m = mass_matrix(driveline)
    theta = np.linalg.solve(m, p.T @ mr @ rel.shapes)
    theta /= np.sqrt(np.einsum("ij,ij->j", theta, m @ theta))
    return ModalResult(rel.frequencies_hz, rel.damping_ratios, theta)


def driveline_mobility(driveline: Driveline, damping: Damping, frequency_hz: ArrayLike) -> dict[str, NDArray]:
    """Torsional mobilities Y_jf = i w Theta_j / T_f for a unit torque at the flywheel (eqs. 5-6).

    Parameters
    ----------
    frequency_hz : array_like
        Frequencies [Hz], > 0.

    Returns
    -------
    dict
        ``{"flywheel": Y_ff, "clutch_hub": Y_hf, "input_shaft": Y_if, ...}`` for every body,
        complex arrays [rad/(N m s)].

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.linear import driveline_mobility
    >>> v = load_vehicle()
    >>> y = driveline_mobility(v.driveline, v.damping, [10.0, 100.0])
    >>> list(y)
    ['flywheel', 'clutch_hub', 'input_shaft', 'unloaded_gear', 'output_shaft', 'vehicle']
    >>> np.round(np.abs(y["flywheel"]), 4).tolist()
    [0.2396, 0.0121]
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    if np.any(f <= 0):
        raise ModelError("FRF frequencies must be > 0 Hz (the driveline has a rigid-body mode)")
    w = 2 * np.pi * f
    h = receptance(mass_matrix(driveline), damping_matrix(driveline, damping), stiffness_matrix(driveline), w, 0)
    y = 1j * w * h
    return {name: y[i] for i, name in enumerate(BODY_NAMES)}
