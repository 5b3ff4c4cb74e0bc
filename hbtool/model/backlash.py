"""Gear mesh with backlash: description and mesh-force law (spec section 4, eq. 24).

Sign convention: the mesh deflection r (m, along the line of action) is positive on the
drive flank; contact on the drive flank is r > b/2, on the coast flank r < -b/2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.model import validate as v
from hbtool.model.smooth import smooth_sign

MESH_LAWS = ("exact", "tanh", "softplus")


@dataclass(frozen=True)
class GearMesh:
    """Mesh stiffness and backlash of one gear pair.

    Parameters
    ----------
    stiffness : float
        k_g [N/m] along the line of action, > 0.
    backlash : float
        Total backlash b [m], >= 0 (the free play is -b/2 < r < b/2).
    law : {"exact", "tanh", "softplus"}
        ``"exact"``: piecewise linear; ``"tanh"``: the paper's tanh-smoothed eq. 24;
        ``"softplus"``: k [w sp((r - b/2)/w) - w sp((-r - b/2)/w)], sp(u) = log(1 + e^u), w = 1/s,
        a monotone, convex-per-flank regularisation (used for continuation).
    sharpness : float
        s_g [1/m] of the tanh or softplus law (the paper: 1e10); ignored by ``"exact"``.

    Examples
    --------
    >>> from hbtool.model.backlash import GearMesh
    >>> mesh = GearMesh(stiffness=1e8, backlash=2e-4)
    >>> mesh.law
    'exact'
    >>> force, stiffness = mesh.force([3e-4, 0.0, -3e-4])
    >>> force.tolist(), stiffness.tolist()
    ([20000.0, 0.0, -20000.0], [100000000.0, 0.0, 100000000.0])
    """

    stiffness: float = 2.7e8
    backlash: float = 1.0e-4
    law: str = "exact"
    sharpness: float = 1.0e10

    def __post_init__(self) -> None:
        object.__setattr__(self, "stiffness", v.positive("driveline.mesh.stiffness", self.stiffness))
        object.__setattr__(self, "backlash", v.nonnegative("driveline.mesh.backlash", self.backlash))
        v.choice("driveline.mesh.law", self.law, MESH_LAWS)
        object.__setattr__(self, "sharpness", v.sharpness("driveline.mesh.sharpness", self.sharpness))

    def force(self, r: ArrayLike):
        """Shortcut for :func:`mesh_force` with this mesh."""
        return mesh_force(r, self.stiffness, self.backlash, self.law, self.sharpness)


def mesh_force(
    r: ArrayLike, stiffness: float, backlash: float, law: str = "exact", sharpness: float = 1.0e10
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Backlash mesh force F_g(r) and its derivative dF_g/dr.

    Parameters
    ----------
    r : array_like
        Mesh deflection [m].
    stiffness : float
        k_g [N/m].
    backlash : float
        Total backlash b [m].
    law : {"exact", "tanh", "softplus"}
        Piecewise-linear law, the paper's tanh form, or the softplus form, of sharpness
        ``sharpness`` [1/m].
    sharpness : float
        s_g [1/m] for ``law="tanh"``.

    Returns
    -------
    force : ndarray [N]
        k_g (r - b/2) on the drive flank, 0 in the free play, k_g (r + b/2) on the coast flank.
    stiffness : ndarray [N/m]
        dF_g/dr.

    Examples
    --------
    >>> f, k = mesh_force([1e-4, 0.0, -1e-4], 2.7e8, 1e-4)
    >>> f.tolist()
    [13500.0, 0.0, -13500.0]
    """
    r = np.asarray(r, dtype=float)
    h = 0.5 * backlash
    if law == "exact":
        contact = np.abs(r) > h
        f = np.where(contact, stiffness * (r - np.sign(r) * h), 0.0)
        return f, np.where(contact, stiffness, 0.0)
    if law == "softplus":
        w = 1.0 / sharpness
        a, b = (r - h) / w, (-r - h) / w
        f = stiffness * w * (np.logaddexp(0.0, a) - np.logaddexp(0.0, b))
        df = stiffness * (0.5 * (1.0 + np.tanh(0.5 * a)) + 0.5 * (1.0 + np.tanh(0.5 * b)))
        return f, df
    up, dup = smooth_sign(r - h, sharpness)
    lo, dlo = smooth_sign(r + h, sharpness)
    f = stiffness * (r + 0.5 * ((r - h) * up - (r + h) * lo))
    df = stiffness * (1.0 + 0.5 * (up + (r - h) * dup - lo - (r + h) * dlo))
    return f, df
