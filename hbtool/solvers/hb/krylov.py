"""Matrix-free Jacobian of the HB residual, for Newton-Krylov at many harmonics.

The dense Jacobian of the retained equations has (m P)^2 entries: at H = 1536 on the
driveline (m = 3 retained coordinates, P = 3073) that is 9219^2 = 85 million, 680 MB, and a
dense LU of it takes tens of seconds. Its action on a vector needs none of that:

    J v = L v + sum_e w_e analyze(g_z,e * synthesize(w_e^T V) + g_v,e * synthesize(D w_e^T V)),

with L the (condensed) linear operator, block diagonal per harmonic, and g_z, g_v the law
slopes sampled along the orbit -- the same chain rule as the dense AFT Jacobian
(:mod:`hbtool.solvers.hb.aft`), so the product is exact to rounding. One product costs a few
FFTs of N samples.

Preconditioner, two levels: on the harmonics up to H_c (:data:`COARSE_HARMONICS`) the
exact dense Jacobian restricted to them (its LU, from the same sampled slopes: the
couplings through the time-varying contact and friction slopes live there); above H_c the
block-diagonal part of J per harmonic k, L_k + sum_e w_e w_e^T (mean(g_z,e) + i k Omega
mean(g_v,e)), where the inertia k^2 Omega^2 M dominates. The mean-slope blocks alone are
not enough: on B-WOT at H = 32 (clutch friction slope between 0 and 1.3e4 N m s/rad around
a mean of 113) GMRES needed 309 iterations with them, against 1 with the dense LU, because
the friction's time variation couples all low harmonics. GMRES
(:func:`scipy.sparse.linalg.gmres`) then solves the Newton steps of
:func:`hbtool.solvers.hb.newton.newton` inexactly (relative tolerance :data:`GMRES_RTOL`);
the line search decides whether a step is good enough.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import scipy.linalg
import scipy.sparse.linalg
from numpy.typing import NDArray

from hbtool.solvers.hb import aft
from hbtool.solvers.hb.basis import HarmonicBasis
from hbtool.solvers.hb.blocks import add_element_jacobians, block_indices, linear_matrix
from hbtool.solvers.hb.linalg import lu_factor_shifted


class HBProblem(Protocol):
    """What the matrix-free operator reads of an HB problem
    (:class:`hbtool.solvers.hb.residual.HBProblem` is one); a protocol, so that this module
    does not import the residual that builds its operators."""

    basis: HarmonicBasis
    elements: Any
    subharmonic: int
    jacobian: str

    @property
    def n_retained(self) -> int: ...

    @property
    def element_directions(self) -> NDArray[np.float64]: ...

    def linear_blocks(self, omega: float) -> Any: ...


#: Relative residual at which GMRES stops on a Newton step (an inexact Newton step).
GMRES_RTOL = 1e-6
#: Harmonics of the preconditioner's exact (dense LU) level.
COARSE_HARMONICS = 512
#: GMRES restart length and the most restarts per Newton step.
GMRES_RESTART = 60
GMRES_MAX_RESTARTS = 8


@dataclass(frozen=True, eq=False)
class JacobianOperator:
    """dR/dx of an HB problem at one point, as products and a preconditioner.

    Attributes
    ----------
    n : int
        Number of unknowns (m P).
    problem : HBProblem
    omega : float
        Excitation angular frequency [rad/s].
    dfdz, dfdzdot : ndarray, shape (n_el, N)
        Law slopes sampled along the orbit.
    blocks_inv : ndarray, complex, shape (H + 1, m, m)
        Inverses of the preconditioner's per-harmonic blocks (used above ``coarse``).
    coarse : int
        H_c, the harmonics of the exact level of the preconditioner.
    coarse_lu : tuple or None
        LU factors of the Jacobian restricted to harmonics <= H_c (coordinate-major).
    xscale, fscale : ndarray, shape (n,) or None
        Unknown and residual scales of a scaled operator (see :meth:`scaled`).
    iterations : list of int
        ``[n]``: GMRES iterations of all :meth:`solve` calls so far (shared with the
        scaled operator).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.krylov import jacobian_operator
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.05]], stiffness=[[1.0]],
    ...                            elements=(CubicSpring([1.0], 0.1),),
    ...                            excitation=HarmonicExcitation([0.0], [[0.18]], [[0.0]]))
    >>> problem = HBProblem(duffing, harmonics=5)
    >>> x = np.zeros(11); x[1] = 1.2
    >>> _, dense, _ = problem.residual(x, 1.1)
    >>> op = jacobian_operator(problem, x, 1.1)
    >>> v = np.linspace(-1.0, 1.0, 11)
    >>> bool(np.allclose(op.matvec(v), dense @ v, rtol=1e-12, atol=1e-12))
    True
    >>> step, info = op.solve(dense @ v)
    >>> bool(np.allclose(step, v, atol=1e-6)), info
    (True, 0)
    """

    n: int
    problem: HBProblem
    omega: float
    dfdz: NDArray[np.float64]
    dfdzdot: NDArray[np.float64]
    blocks_inv: NDArray[np.complex128]
    coarse: int = 0
    coarse_lu: tuple | None = None
    xscale: NDArray[np.float64] | None = None
    fscale: NDArray[np.float64] | None = None
    iterations: list = field(default_factory=lambda: [0], repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n, self.n)

    def scaled(self, xscale: NDArray[np.float64], fscale: NDArray[np.float64]) -> JacobianOperator:
        """The operator of the scaled system u = x / xscale, rho = R / fscale."""
        return JacobianOperator(
            self.n,
            self.problem,
            self.omega,
            self.dfdz,
            self.dfdzdot,
            self.blocks_inv,
            self.coarse,
            self.coarse_lu,
            np.asarray(xscale, float),
            np.asarray(fscale, float),
            self.iterations,
        )

    def _apply(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        p = self.problem
        b = p.basis
        m = p.n_retained
        q = v.reshape(m, b.n_coef)
        lb = p.linear_blocks(self.omega)
        out = b.from_complex(np.einsum("kij,jk->ik", lb.op, b.to_complex(q)))
        if p.elements:
            om_b = self.omega / p.subharmonic
            z = p.element_directions @ q
            zt = b.synthesize(z)
            zdt = b.synthesize(b.derivative(z, om_b))
            out += p.element_directions.T @ b.analyze(self.dfdz * zt + self.dfdzdot * zdt)
        return out.ravel()

    def matvec(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """J v (scaled when the operator is)."""
        v = np.asarray(v, dtype=float).ravel()
        if self.xscale is None:
            return self._apply(v)
        return self._apply(v * self.xscale) / self.fscale

    def precondition(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Approximate J^-1 r by the per-harmonic blocks (scaled when the operator is)."""
        r = np.asarray(r, dtype=float).ravel()
        if self.fscale is not None:
            r = r * self.fscale
        b = self.problem.basis
        m = self.problem.n_retained
        rr = r.reshape(m, b.n_coef)
        out = b.from_complex(np.einsum("kij,jk->ik", self.blocks_inv, b.to_complex(rr)))
        if self.coarse_lu is not None:
            pc = 2 * self.coarse + 1
            out[:, :pc] = scipy.linalg.lu_solve(self.coarse_lu, rr[:, :pc].ravel(), check_finite=False).reshape(m, pc)
        out = out.ravel()
        return out if self.xscale is None else out / self.xscale

    def solve(self, rhs: NDArray[np.float64], rtol: float = GMRES_RTOL) -> tuple[NDArray[np.float64], int]:
        """Preconditioned GMRES for J d = rhs; returns (d, info) with info 0 when GMRES reached
        ``rtol`` (else its last iterate, which the caller's line search judges). The GMRES
        iterations add up in :attr:`iterations` (a one-element list, so that the frozen
        operator can count)."""
        a = scipy.sparse.linalg.LinearOperator(self.shape, matvec=self.matvec, dtype=float)
        mp = scipy.sparse.linalg.LinearOperator(self.shape, matvec=self.precondition, dtype=float)

        def count(_):
            self.iterations[0] += 1

        with np.errstate(all="ignore"):
            d, info = scipy.sparse.linalg.gmres(
                a,
                np.asarray(rhs, float),
                rtol=rtol,
                restart=GMRES_RESTART,
                maxiter=GMRES_MAX_RESTARTS,
                M=mp,
                callback=count,
                callback_type="pr_norm",
            )
        return d, int(info)


def jacobian_operator(
    problem: HBProblem,
    x: NDArray[np.float64],
    omega: float,
    slopes: tuple | None = None,
    coarse_harmonics: int | None = None,
) -> JacobianOperator:
    """The matrix-free Jacobian of ``problem`` at retained unknowns ``x`` (physical units) and
    excitation frequency ``omega`` [rad/s] (see the module docstring); ``slopes``: the
    sampled (dfdz, dfdzdot) at ``x`` when already computed (resolved ones for a
    ``jacobian="resolved"`` problem);
    ``coarse_harmonics``: H_c of the preconditioner (0: mean-slope blocks only; default
    :data:`COARSE_HARMONICS`)."""
    b = problem.basis
    m = problem.n_retained
    q = np.asarray(x, dtype=float).reshape(m, b.n_coef)
    lb = problem.linear_blocks(omega)
    om_b = omega / problem.subharmonic
    n_el = len(problem.elements)
    if n_el and slopes is not None:
        gz, gv = slopes
    elif n_el:
        zt, zdt, _, gz, gv = aft.sample_laws(problem.elements, b, problem.element_directions @ q, om_b)
        if problem.jacobian == "resolved":
            gz, gv = aft.resolved_slopes(problem.elements, zt, zdt, gz, gv)
    else:
        gz = gv = np.zeros((0, b.samples))
    k = np.arange(b.harmonics + 1)
    blocks = lb.op.copy()
    if n_el:
        w = problem.element_directions  # (n_el, m)
        g = gz.mean(axis=1)[None, :] + 1j * (k * om_b)[:, None] * gv.mean(axis=1)[None, :]  # (H+1, n_el)
        blocks += np.einsum("ei,ke,ej->kij", w, g, w)
    with np.errstate(all="ignore"):
        try:
            inv = np.linalg.inv(blocks)
        except np.linalg.LinAlgError:
            # a singular block (a free mode at the static harmonic): a tiny shift, as the
            # dense Newton does for its LU
            scale = np.max(np.abs(blocks), axis=(1, 2), keepdims=True)
            inv = np.linalg.inv(blocks + 1e-12 * np.maximum(scale, 1e-300) * np.eye(m))
    hc = min(int(COARSE_HARMONICS if coarse_harmonics is None else coarse_harmonics), b.harmonics)
    lu = _coarse_lu(problem, omega, gz, gv, hc) if hc > 0 else None
    return JacobianOperator(m * b.n_coef, problem, float(omega), gz, gv, inv, hc, lu)


def _coarse_lu(problem: HBProblem, omega: float, gz, gv, hc: int):
    """LU of the dense Jacobian restricted to harmonics <= hc: the same entries as the full
    dense Jacobian's (a product-matrix entry depends only on its two harmonics and N)."""

    bc = HarmonicBasis(hc, problem.basis.samples)
    jc = linear_matrix(problem.linear_blocks(omega).op, *block_indices(hc, problem.n_retained))
    om_b = omega / problem.subharmonic
    jes = []
    for e, el in enumerate(problem.elements):
        je = bc.product_matrix(gz[e])
        if el.uses_velocity:
            je = je + aft.apply_derivative_right(bc.product_matrix(gv[e]), bc, om_b)
        jes.append(je)
    add_element_jacobians(jc, problem.element_directions, jes)
    # shifted when singular (a mean position no force fixes), as the dense Newton does
    return lu_factor_shifted(jc)
