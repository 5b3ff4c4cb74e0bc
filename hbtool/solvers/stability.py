"""Stability of periodic solutions: Hill's method, and Floquet multipliers from the monodromy matrix.

Hill's method. A perturbation of a T-periodic orbit is sought as y(t) = exp(lam t) p(t) with
p periodic (fundamental Omega = 2 pi / T), p expanded in the same real Fourier basis as the
harmonic-balance solution (coordinate-major, H harmonics). Galerkin projection of the
linearised equation

    M y'' + (C + sum_e w_e c_e(t) w_e^T) y' + (K + sum_e w_e k_e(t) w_e^T) y = 0,

with k_e = df_e/dz and c_e = df_e/dzdot sampled along the orbit, gives the quadratic
eigenproblem (lam^2 D2 + lam D1 + D0) P = 0 with

    D2 = M (x) I,
    D1 = 2 M (x) D + C (x) I + sum_e w_e w_e^T (x) G(c_e),
    D0 = M (x) D^2 + C (x) D + K (x) I + sum_e w_e w_e^T (x) (G(k_e) + G(c_e) D),

D the derivative matrix of the basis and G(g) the AFT product matrix of the sampled
weight g (c -> analyze(g synthesize(c))). D0 is the harmonic-balance Jacobian itself.

Selection of the physical exponents. The 2 n (2H + 1) eigenvalues contain each of the 2 n
Floquet exponents many times, shifted by i m Omega; a shifted copy has its eigenvector
shifted by m harmonics. hbtool keeps, for each eigenvalue, the energy-weighted mean
harmonic index of its eigenvector (the displacement part) and selects the 2 n eigenvalues
with the smallest mean index (ties broken by |Im lam|), the symmetric-eigenvector criterion
of Lazarus & Thomas (2010). The imaginary parts of the selected exponents are folded into
(-Omega/2, Omega/2]. The selection's confidence is reported as the largest selected mean
index relative to H (small is good).

Monodromy. :func:`monodromy_multipliers` integrates the variational equations along the
orbit of the nonlinear system over one response period (solve_ivp, exact Jacobian from the
laws) and returns the eigenvalues of the monodromy matrix — the reference Hill's method
is checked against.

Sampled monodromy. :func:`sampled_monodromy` builds the monodromy matrix from the linearised
system on the N intervals between the orbit's AFT instants, with no further integration: over
interval j the state matrix is held at its mean over the interval (the caller gives the mean
element slopes, e.g. secants of the laws between the interval's ends: second order where a law
is smooth, and where a contact closes or a friction switch flips inside the interval the secant
is the mean slope over the part of the interval on either side, which a sampled derivative
misses), the N interval propagators exp(h A_j) are formed at once by scaling, a Taylor series
and squaring, and multiplied in a balanced tree. It gives all 2n multipliers directly (no
selection among shifted copies) at a cost of a few batched 2n x 2n products per sample instead
of Hill's eigenproblem of size 2 n (2H + 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError

if TYPE_CHECKING:  # only a type here: importing hbtool.solvers.hb would run its __init__, which imports this module
    from hbtool.solvers.hb.basis import HarmonicBasis

UNIT_CIRCLE_TOL = 1e-6


@dataclass(frozen=True)
class FloquetResult:
    """Floquet exponents and multipliers of a periodic solution.

    Attributes
    ----------
    exponents : ndarray, complex, shape (2n,)
        Floquet exponents lam [1/s], imaginary parts in (-Omega/2, Omega/2].
    multipliers : ndarray, complex, shape (2n,)
        mu = exp(lam T), sorted by decreasing modulus.
    max_multiplier : float
        max |mu|.
    stable : bool
        max |mu| < 1 + tol.
    method : str
        ``"hill"`` or ``"monodromy"``.
    selection_index : float
        Hill only: largest mean harmonic index of the selected eigenvectors divided by H
        (near 0: a clean selection; near 1: the truncation is too short to trust it).
    success : bool
        False if the computation failed (``message`` says why; multipliers are then NaN).
    message : str

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.stability import FloquetResult
    >>> res = FloquetResult(exponents=np.zeros(2, complex), multipliers=np.array([-1.0 + 0j, 0.5 + 0j]),
    ...                     max_multiplier=1.0, stable=False, method="hill")
    >>> res.critical()
    'period-doubling'
    """

    exponents: NDArray[np.complex128]
    multipliers: NDArray[np.complex128]
    max_multiplier: float
    stable: bool
    method: str
    selection_index: float = 0.0
    success: bool = True
    message: str = ""

    def critical(self, tol: float = 1e-3) -> str:
        """Kind of the leading multiplier when it is on the unit circle: ``"fold"`` (+1),
        ``"period-doubling"`` (-1), ``"neimark-sacker"`` (complex pair) or ``"none"``."""
        mu = self.multipliers[0]
        if abs(abs(mu) - 1.0) > tol:
            return "none"
        if abs(mu.imag) < tol:
            return "fold" if mu.real > 0 else "period-doubling"
        return "neimark-sacker"


def _sort_multipliers(mu: NDArray) -> NDArray:
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def hill_matrices(
    system: MechanicalSystem, basis: HarmonicBasis, fundamental: float, dfdz: ArrayLike, dfdzdot: ArrayLike
) -> tuple[NDArray, NDArray, NDArray]:
    """The Hill matrices D0, D1, D2 (coordinate-major, size n P) of an orbit.

    Parameters
    ----------
    system : MechanicalSystem
    basis : HarmonicBasis
        H harmonics and N samples of the orbit.
    fundamental : float
        Omega [rad/s] of the basis (excitation frequency / subharmonic order).
    dfdz, dfdzdot : array_like, shape (n_elements, N)
        Element stiffness and damping sampled along the orbit at the basis' N instants.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> from hbtool.solvers.stability import hill_matrices
    >>> sys1 = MechanicalSystem(mass=[[1.0]], damping=[[0.0]], stiffness=[[4.0]],
    ...                         elements=(CubicSpring([1.0], 1.0),),
    ...                         excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> # constant element stiffness 5: D0 = D^2 + (4 + 5) I, D1 = 2 D, D2 = I
    >>> d0, d1, d2 = hill_matrices(sys1, HarmonicBasis(1, 4), 1.0, np.full((1, 4), 5.0), np.zeros((1, 4)))
    >>> np.diag(d0).tolist(), d1.tolist(), np.diag(d2).tolist()
    ([9.0, 8.0, 8.0], [[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, -2.0, 0.0]], [1.0, 1.0, 1.0])
    """
    p = basis.n_coef
    shape = (len(system.elements), basis.samples)
    kz = np.asarray(dfdz, dtype=float)
    cz = np.asarray(dfdzdot, dtype=float)
    if kz.size != np.prod(shape) or cz.size != np.prod(shape):
        raise ModelError(f"element derivatives need {basis.samples} samples per element, shape {shape}")
    kz, cz = kz.reshape(shape), cz.reshape(shape)
    eye = np.eye(p)
    d = basis.derivative_matrix(fundamental)
    m, c, k = system.mass, system.damping, system.stiffness
    d2 = np.kron(m, eye)
    d1 = 2.0 * np.kron(m, d) + np.kron(c, eye)
    d0 = np.kron(m, d @ d) + np.kron(c, d) + np.kron(k, eye)
    for e, w in enumerate(system.directions):
        ww = np.outer(w, w)
        gk = basis.product_matrix(kz[e])
        if np.any(cz[e]):
            gc = basis.product_matrix(cz[e])
            d1 += np.kron(ww, gc)
            gk = gk + gc @ d
        d0 += np.kron(ww, gk)
    return d0, d1, d2


def hill_floquet(
    system: MechanicalSystem, basis: HarmonicBasis, fundamental: float, dfdz: ArrayLike, dfdzdot: ArrayLike
) -> FloquetResult:
    """Floquet exponents of an orbit by Hill's method (see the module docstring).

    Parameters
    ----------
    system, basis, fundamental, dfdz, dfdzdot
        As :func:`hill_matrices`.

    Returns
    -------
    FloquetResult

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> from hbtool.solvers.stability import hill_floquet
    >>> # linear oscillator q'' + 0.2 q' + 4 q = cos(t): exponents -0.1 +- 1.9975i, |mu| = exp(-0.2 pi)
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = hill_floquet(osc, HarmonicBasis(2, 8), 1.0, np.zeros((0, 8)), np.zeros((0, 8)))
    >>> round(res.max_multiplier, 4), round(float(np.exp(-0.2 * np.pi)), 4), res.stable
    (0.5335, 0.5335, True)
    >>> np.round(res.exponents.real, 6).tolist()
    [-0.1, -0.1]
    """
    n, p = system.n_dof, basis.n_coef
    d0, d1, _ = hill_matrices(system, basis, fundamental, dfdz, dfdzdot)
    size = n * p
    # companion form of the quadratic eigenproblem; D2 = M (x) I is invertible
    a = np.zeros((2 * size, 2 * size))
    a[:size, size:] = np.eye(size)
    # D2^-1 = M^-1 (x) I: one n x n inverse, applied block-wise (coordinate-major layout)
    minv = np.linalg.inv(system.mass)
    for cols, dk in ((slice(0, size), d0), (slice(size, 2 * size), d1)):
        a[size:, cols] = -np.einsum("ij,jakb->iakb", minv, dk.reshape(n, p, n, p)).reshape(size, size)
    lam, vec = scipy.linalg.eig(a, check_finite=False, overwrite_a=True)
    disp = vec[:size].reshape(n, p, -1)
    energy = np.sum(np.abs(disp) ** 2, axis=0)  # (P, 2 size)
    energy /= np.maximum(energy.sum(axis=0, keepdims=True), 1e-300)
    mean_index = basis.harmonic.astype(float) @ energy
    order = np.lexsort((np.abs(lam.imag), np.round(mean_index, 6)))
    chosen = order[: 2 * n]
    period = 2.0 * math.pi / fundamental
    ex = lam[chosen]
    ex = ex.real + 1j * (np.mod(ex.imag + 0.5 * fundamental, fundamental) - 0.5 * fundamental)
    mu = _sort_multipliers(np.exp(ex * period))
    mmax = float(np.abs(mu[0]))
    return FloquetResult(
        ex, mu, mmax, mmax < 1.0 + UNIT_CIRCLE_TOL, "hill", float(mean_index[chosen].max() / basis.harmonics)
    )


#: Largest scaled norm of h A before squaring, and the bound on the Taylor remainder
#: theta^(m+1) / (m+1)! of one interval propagator that fixes the degree m (11 at the largest
#: norm, 7 at theta = 0.1).
TAYLOR_NORM = 0.5
TAYLOR_TOL = 1e-12


def state_matrices(system: MechanicalSystem, dfdz: ArrayLike, dfdzdot: ArrayLike) -> NDArray[np.float64]:
    """The first-order state matrices A(t_j) = [[0, I], [-M^-1 K(t_j), -M^-1 C(t_j)]] of the
    linearised system at the orbit's samples, shape (N, 2n, 2n).

    ``dfdz``, ``dfdzdot`` (n_elements, N) as in :func:`hill_matrices`.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.stability import state_matrices
    >>> osc = MechanicalSystem(mass=[[2.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> state_matrices(osc, np.zeros((0, 3)), np.zeros((0, 3)))[0].tolist()
    [[0.0, 1.0], [-2.0, -0.1]]
    """
    n = system.n_dof
    w = system.directions
    kz = np.asarray(dfdz, dtype=float)
    cz = np.asarray(dfdzdot, dtype=float)
    if kz.ndim != 2 or kz.shape[0] != len(system.elements) or cz.shape != kz.shape:
        raise ModelError(f"element derivatives need shape (n_elements={len(system.elements)}, N), got {kz.shape}")
    samples = kz.shape[1]
    kt = system.stiffness + np.einsum("ej,ei,ek->jik", kz, w, w)
    ct = system.damping + np.einsum("ej,ei,ek->jik", cz, w, w)
    minv = np.linalg.inv(system.mass)
    a = np.zeros((samples, 2 * n, 2 * n))
    a[:, :n, n:] = np.eye(n)
    a[:, n:, :n] = -minv @ kt
    a[:, n:, n:] = -minv @ ct
    return a


def interval_propagators(a: NDArray, h: float) -> NDArray[np.float64]:
    """exp(h A_j) for a stack of matrices A (m, k, k): scaling by 2^-s so that the largest
    1-norm theta of h A / 2^s is at most :data:`TAYLOR_NORM`, a Taylor series (Horner) of the
    lowest degree whose remainder bound is below :data:`TAYLOR_TOL`, and s squarings, all
    batched.

    (scipy.linalg.expm accepts stacks too, with a Pade approximant and norm estimates per
    matrix; here the scaling and degree are chosen once for the whole stack, which keeps it to
    a few batched products.)

    Examples
    --------
    >>> import numpy as np, scipy.linalg
    >>> from hbtool.solvers.stability import interval_propagators
    >>> a = np.array([[[0.0, 1.0], [-400.0, -2.0]], [[0.0, 1.0], [-1.0, 0.0]]])
    >>> p = interval_propagators(a, 0.3)
    >>> bool(np.allclose(p, [scipy.linalg.expm(0.3 * m) for m in a], rtol=1e-12, atol=1e-12))
    True
    """
    x = h * np.asarray(a, dtype=float)
    norm = float(np.max(np.sum(np.abs(x), axis=-2))) if x.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / TAYLOR_NORM))) if norm > TAYLOR_NORM else 0
    x = x / 2.0**squarings
    theta, degree, term = norm / 2.0**squarings, 1, norm / 2.0**squarings
    while term * theta / (degree + 1) > TAYLOR_TOL and degree < 30:
        degree += 1
        term *= theta / degree
    eye = np.eye(x.shape[-1])
    p = eye + x / degree
    for k in range(degree - 1, 0, -1):
        p = eye + (x @ p) / k
    for _ in range(squarings):
        p = p @ p
    return p


def ordered_product(factors: NDArray) -> NDArray[np.float64]:
    """F_{m-1} ... F_1 F_0 of a stack (m, k, k), by pairwise products in a balanced tree.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.stability import ordered_product
    >>> f = np.random.default_rng(0).normal(size=(5, 3, 3))
    >>> bool(np.allclose(ordered_product(f), f[4] @ f[3] @ f[2] @ f[1] @ f[0]))
    True
    """
    p = np.asarray(factors, dtype=float)
    while p.shape[0] > 1:
        odd = p[-1:] if p.shape[0] % 2 else p[:0]
        p = np.concatenate([p[1 : p.shape[0] - p.shape[0] % 2 : 2] @ p[0 : p.shape[0] - 1 : 2], odd])
    return p[0]


def sampled_monodromy(
    system: MechanicalSystem, fundamental: float, dfdz: ArrayLike, dfdzdot: ArrayLike
) -> FloquetResult:
    """Floquet multipliers from the monodromy matrix of the linearisation held at its interval
    means (module docstring, "Sampled monodromy").

    Parameters
    ----------
    system : MechanicalSystem
    fundamental : float
        Omega [rad/s] of the orbit's period T = 2 pi / Omega (excitation frequency divided
        by the subharmonic order).
    dfdz, dfdzdot : array_like, shape (n_elements, N)
        Element stiffness and damping averaged over the N intervals [t_j, t_j+1],
        t_j = j T / N.

    Returns
    -------
    FloquetResult
        ``method="sampled-monodromy"``; ``success=False`` (NaN multipliers) when the sampled
        system is not finite.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.stability import sampled_monodromy
    >>> # linear oscillator q'' + 0.2 q' + 4 q = cos(t): |mu| = exp(-0.1 T) = exp(-0.2 pi)
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> res = sampled_monodromy(osc, 1.0, np.zeros((0, 64)), np.zeros((0, 64)))
    >>> res.method, round(res.max_multiplier, 10) == round(float(np.exp(-0.2 * np.pi)), 10), res.stable
    ('sampled-monodromy', True, True)
    """
    a = state_matrices(system, dfdz, dfdzdot)
    samples = a.shape[0]
    if samples and np.all(np.isfinite(a)):
        # a similarity D^-1 A D (the same for every interval: the product's eigenvalues do not
        # change) that balances the coordinates' units, so that few squarings are needed
        _, (scale, _) = scipy.linalg.matrix_balance(a.mean(axis=0), permute=False, separate=True)
        a = a * scale[None, None, :] / scale[None, :, None]
    period = 2.0 * math.pi / fundamental
    nan = np.full(2 * system.n_dof, np.nan + 0j)
    if samples == 0 or not np.all(np.isfinite(a)):
        return FloquetResult(
            nan,
            nan,
            math.nan,
            False,
            "sampled-monodromy",
            success=False,
            message="the sampled linearisation is not finite",
        )
    phi = ordered_product(interval_propagators(a, period / samples))
    mu = _sort_multipliers(scipy.linalg.eigvals(phi, check_finite=False))
    with np.errstate(divide="ignore"):
        ex = np.log(mu.astype(complex)) / period
    mmax = float(np.abs(mu[0]))
    return FloquetResult(ex, mu, mmax, mmax < 1.0 + UNIT_CIRCLE_TOL, "sampled-monodromy")


def monodromy_multipliers(
    system: MechanicalSystem,
    omega: float,
    q0: ArrayLike,
    qdot0: ArrayLike,
    periods: int = 1,
    rtol: float = 1e-10,
    method: str = "Radau",
) -> FloquetResult:
    """Floquet multipliers from the monodromy matrix of the time-domain model.

    Integrates the state and the 2n x 2n variational equations over ``periods`` excitation
    periods (the response period of a period-``periods`` orbit) from (q0, qdot0), which must
    lie on the periodic orbit.

    Parameters
    ----------
    system : MechanicalSystem
    omega : float
        Excitation angular frequency [rad/s].
    q0, qdot0 : array_like, shape (n,)
        A state on the orbit at t = 0 (excitation phase 0).
    periods : int
        Response period in excitation periods (the subharmonic order).
    rtol : float
        Relative tolerance of the integration.
    method : str
        solve_ivp method (implicit by default: the mesh modes are stiff).

    Returns
    -------
    FloquetResult
        With ``success=False`` (and NaN multipliers) if the integration fails.

    Examples
    --------
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.stability import monodromy_multipliers
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]))
    >>> # a linear system: the multipliers do not depend on the state; a non-stiff method suffices
    >>> res = monodromy_multipliers(osc, 1.0, [0.0], [0.0], rtol=1e-8, method="DOP853")
    >>> res.method, round(res.max_multiplier, 4), res.stable
    ('monodromy', 0.5335, True)
    """
    n = system.n_dof
    minv = np.linalg.inv(system.mass)
    w = system.directions
    scale = np.concatenate([system.dof_scale, system.dof_scale * omega])

    def jac_state(q, qd):
        _, kz, cz = system.element_forces(q, qd)
        kk = system.stiffness + (w.T * kz) @ w
        cc = system.damping + (w.T * cz) @ w
        return np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ kk, -minv @ cc]])

    def rhs(t, y):
        q, qd = y[:n], y[n : 2 * n]
        phi = y[2 * n :].reshape(2 * n, 2 * n)
        acc = system.acceleration(t, q, qd, omega)
        return np.concatenate([qd, acc, (jac_state(q, qd) @ phi).ravel()])

    y0 = np.concatenate([np.asarray(q0, float), np.asarray(qdot0, float), np.eye(2 * n).ravel()])
    period = 2.0 * math.pi / omega * periods
    atol = np.concatenate([1e-9 * scale, np.full(4 * n * n, 1e-10)])
    nan = np.full(2 * n, np.nan + 0j)
    try:
        with np.errstate(all="ignore"):
            sol = solve_ivp(rhs, (0.0, period), y0, method=method, rtol=rtol, atol=atol)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return FloquetResult(
            nan, nan, math.nan, False, "monodromy", success=False, message=f"monodromy integration failed: {exc}"
        )
    if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
        return FloquetResult(
            nan,
            nan,
            math.nan,
            False,
            "monodromy",
            success=False,
            message=f"monodromy integration failed: {sol.message or 'non-finite state'}",
        )
    phi = sol.y[2 * n :, -1].reshape(2 * n, 2 * n)
    mu = _sort_multipliers(scipy.linalg.eigvals(phi))
    with np.errstate(divide="ignore"):
        ex = np.log(mu.astype(complex)) / period
    mmax = float(np.abs(mu[0]))
    return FloquetResult(ex, mu, mmax, mmax < 1.0 + UNIT_CIRCLE_TOL, "monodromy")
