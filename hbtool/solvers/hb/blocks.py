"""Index tables and block assembly of the dense harmonic-balance Jacobian.

Pure functions on arrays, shared by the dense residual (:mod:`hbtool.solvers.hb.residual`) and
the coarse level of the matrix-free preconditioner (:mod:`hbtool.solvers.hb.krylov`), so that
the coordinate-major layout of the unknowns is written down once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def block_indices(harmonics: int, m: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Row and column indices (H, m, m) of the cos-cos entry of the real 2 x 2 block of
    harmonic k and coordinates (i, j) in a coordinate-major m P x m P matrix."""
    p = 2 * harmonics + 1
    k = np.arange(1, harmonics + 1)
    i = np.arange(m)
    rc = (i[None, :, None] * p + 2 * k[:, None, None] - 1) + 0 * i[None, None, :]
    cc = (i[None, None, :] * p + 2 * k[:, None, None] - 1) + 0 * i[None, :, None]
    return rc, cc


def linear_matrix(op: NDArray[np.complex128], rc: NDArray[np.int64], cc: NDArray[np.int64]) -> NDArray[np.float64]:
    """The real m P x m P matrix of the per-harmonic complex blocks ``op`` (H+1, m, m) (or its
    first H+1 of more), with the indices of :func:`block_indices` for H and m.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.blocks import block_indices, linear_matrix
    >>> op = np.array([[[4.0 + 0j]], [[3.0 + 0.2j]]])     # S_0 = 4, S_1 = 3 + 0.2i, one coordinate
    >>> linear_matrix(op, *block_indices(1, 1)).tolist()
    [[4.0, 0.0, 0.0], [0.0, 3.0, 0.2], [0.0, -0.2, 3.0]]
    """
    h, m = rc.shape[0], op.shape[1]
    p = 2 * h + 1
    j = np.zeros((m * p, m * p))
    i = np.arange(m)
    j[np.ix_(i * p, i * p)] = op[0].real
    a, b = op[1 : h + 1].real, op[1 : h + 1].imag
    j[rc, cc] = a
    j[rc, cc + 1] = b
    j[rc + 1, cc] = -b
    j[rc + 1, cc + 1] = a
    return j


def add_element_jacobians(jac: NDArray[np.float64], w: NDArray[np.float64], element_jacobians) -> None:
    """jac += sum_e (w_e w_e^T) kron J_e in place (coordinate-major, P x P blocks J_e), block by
    block over the nonzero direction pairs (one block per element for unit directions, as on
    the driveline)."""
    m = w.shape[1]
    p = jac.shape[0] // m
    blocks = jac.reshape(m, p, m, p)
    for e, we in enumerate(w):
        nz = np.flatnonzero(we)
        for i in nz:
            for j in nz:
                blocks[i, :, j, :] += (we[i] * we[j]) * element_jacobians[e]
