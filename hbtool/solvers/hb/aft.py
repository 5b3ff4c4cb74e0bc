"""Alternating frequency-time (AFT) evaluation of element forces and their exact Jacobian.

For each scalar element e with local coordinate z_e = w_e^T q:

1. inverse FFT of the coefficients of z_e and z_e' to N samples over one period;
2. the law f_e(z, z') and its partials g_z = df/dz, g_v = df/dz' at every sample;
3. FFT back to the retained harmonics: F_e = analyze(f_e).

The Jacobian follows by the chain rule through the same transforms:
dF_e/dZ_e = T(g_z) + T(g_v) D(Omega), where T(g) is the product matrix of
:meth:`HarmonicBasis.product_matrix` (one FFT of g, no per-harmonic loop) and D the
derivative operator; dF_e/dOmega = analyze(g_v z'/Omega) since z' is proportional to Omega.
This is the exact derivative of the *discrete* AFT map, so Newton sees exactly the
function it solves.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.elements import NonlinearElement
from hbtool.solvers.hb.basis import HarmonicBasis


@dataclass(frozen=True, eq=False)
class AFTResult:
    """Element forces in the frequency domain.

    Attributes
    ----------
    force : ndarray, shape (n_el, P)
        Fourier coefficients of f_e [element force unit].
    jacobian : ndarray, shape (n_el, P, P) or None
        dF_e/dZ_e (coefficients of z_e).
    domega : ndarray, shape (n_el, P) or None
        dF_e/dOmega at fixed coefficients [force unit s/rad].
    z, zdot : ndarray, shape (n_el, N)
        The sampled local coordinates and rates.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.solvers.hb.aft import AFTResult, evaluate
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> res = evaluate([CubicSpring([1.0], 2.0)], HarmonicBasis(1, 8), np.array([[0.0, 1.0, 0.0]]), 1.0)
    >>> isinstance(res, AFTResult), res.force.shape, res.jacobian.shape, res.z.shape
    (True, (1, 3), (1, 3, 3), (1, 8))
    """

    force: NDArray[np.float64]
    jacobian: NDArray[np.float64] | None
    domega: NDArray[np.float64] | None
    z: NDArray[np.float64]
    zdot: NDArray[np.float64]


def apply_derivative_right(j: NDArray[np.float64], basis: HarmonicBasis, omega: float) -> NDArray[np.float64]:
    """J @ D(omega) for a stack of matrices J (..., P, P), by column permutation and scaling.

    With a'_m = m omega b_m and b'_m = -m omega a_m, the cos-column m of J D is
    -m omega J[:, sin m] and the sin-column is m omega J[:, cos m]; column 0 vanishes.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.aft import apply_derivative_right
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> basis = HarmonicBasis(1, 4)
    >>> j = np.arange(9.0).reshape(3, 3)
    >>> apply_derivative_right(j, basis, 2.0).tolist()
    [[0.0, -4.0, 2.0], [0.0, -10.0, 8.0], [0.0, -16.0, 14.0]]
    >>> bool(np.allclose(apply_derivative_right(j, basis, 2.0), j @ basis.derivative_matrix(2.0)))
    True
    """
    out = np.zeros_like(j)
    w = omega * np.arange(1, basis.harmonics + 1)
    out[..., 1::2] = -w * j[..., 2::2]
    out[..., 2::2] = w * j[..., 1::2]
    return out


def resolved_slopes(
    elements: Sequence[NonlinearElement],
    z: NDArray[np.float64],
    zdot: NDArray[np.float64],
    gz: NDArray[np.float64],
    gv: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Law slopes averaged over the local sampling resolution.

    A switch much narrower than the change of its argument between two AFT samples (the
    clutch friction tanh(1e3 z') moves by ~1e-3 rad/s while z' moves by ~1e-2 rad/s per
    sample) has an analytic derivative that almost no sample sees, so the exact Jacobian of
    the sampled map is blind to it and Newton crawls. The secant slope over the interval
    the argument sweeps around each sample, [x_j - d_j/2, x_j + d_j/2] with
    d_j = |x_{j+1} - x_{j-1}| / 2, sees the jump instead. For resolved smooth laws it
    equals the analytic slope to O(d^2). Only the Jacobian uses it, so the solution (the
    root of the unchanged residual) is that of the law as given.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import TanhFriction
    >>> from hbtool.solvers.hb.aft import resolved_slopes
    >>> friction = TanhFriction([1.0], force=1.0, eps=1e-3)
    >>> zdot = np.array([[0.0, 1.0, 0.0, -1.0]])       # sampled rate sweeps through the switch
    >>> z = np.zeros_like(zdot)
    >>> _, gz, gv = friction.law(z[0], zdot[0])
    >>> np.round(gv, 6).tolist()                        # analytic: 1/eps at zdot = 0
    [1000.0, 0.0, 1000.0, 0.0]
    >>> _, gv_resolved = resolved_slopes([friction], z, zdot, gz[None], gv[None])
    >>> np.round(gv_resolved, 6).tolist()               # secant: the jump 2 over the sweep 1
    [[2.0, 0.0, 2.0, 0.0]]
    """
    gz = gz.copy()
    gv = gv.copy()
    for i, e in enumerate(elements):
        zi, vi = z[i], zdot[i]
        dz = 0.5 * np.abs(np.roll(zi, -1) - np.roll(zi, 1))
        okz = dz > 0
        if okz.any():
            fp, _, _ = e.law(zi[okz] + 0.5 * dz[okz], vi[okz])
            fm, _, _ = e.law(zi[okz] - 0.5 * dz[okz], vi[okz])
            gz[i, okz] = (fp - fm) / dz[okz]
        if e.uses_velocity:
            dv = 0.5 * np.abs(np.roll(vi, -1) - np.roll(vi, 1))
            okv = dv > 0
            if okv.any():
                fp, _, _ = e.law(zi[okv], vi[okv] + 0.5 * dv[okv])
                fm, _, _ = e.law(zi[okv], vi[okv] - 0.5 * dv[okv])
                gv[i, okv] = (fp - fm) / dv[okv]
    return gz, gv


def sample_laws(
    elements: Sequence[NonlinearElement], basis: HarmonicBasis, z: NDArray[np.float64], omega: float
) -> tuple[NDArray[np.float64], ...]:
    """Steps 1-2 of the AFT: samples of z_e and z_e' (n_el, N), and the laws f_e, df/dz,
    df/dz' there (each (n_el, N)).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.solvers.hb.aft import sample_laws
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> cubic, basis = CubicSpring([1.0], 2.0), HarmonicBasis(1, 4)
    >>> zt, zdt, f, gz, gv = sample_laws([cubic], basis, np.array([[0.0, 1.0, 0.0]]), 1.0)
    >>> (np.round(zt, 12) + 0.0).tolist(), (np.round(gz, 12) + 0.0).tolist()   # z = cos(tau), df/dz = 6 z^2
    ([[1.0, 0.0, -1.0, 0.0]], [[6.0, 0.0, 6.0, 0.0]])
    """
    zt = basis.synthesize(z)
    zdt = basis.synthesize(basis.derivative(z, omega))
    f = np.empty_like(zt)
    gz = np.empty_like(zt)
    gv = np.empty_like(zt)
    for i, e in enumerate(elements):
        f[i], gz[i], gv[i] = e.law(zt[i], zdt[i])
    return zt, zdt, f, gz, gv


def evaluate(
    elements: Sequence[NonlinearElement],
    basis: HarmonicBasis,
    z: NDArray[np.float64],
    omega: float,
    jacobian: bool = True,
    resolved: bool = False,
) -> AFTResult:
    """AFT of all elements at once.

    Parameters
    ----------
    elements : sequence of NonlinearElement, length n_el
    basis : HarmonicBasis
    z : ndarray, shape (n_el, P)
        Fourier coefficients of each element's local coordinate.
    omega : float
        Fundamental angular frequency of the basis [rad/s].
    jacobian : bool
        Also return dF/dZ and dF/dOmega.
    resolved : bool
        Build the Jacobian from sampling-resolved slopes (:func:`resolved_slopes`) instead
        of the analytic partials; the forces are unchanged.

    Returns
    -------
    AFTResult

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.solvers.hb.aft import evaluate
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> # f = 2 z^3 with z = cos(tau): 2 cos^3 = 1.5 cos(tau) + 0.5 cos(3 tau)
    >>> res = evaluate([CubicSpring([1.0], 2.0)], HarmonicBasis(1, 8), np.array([[0.0, 1.0, 0.0]]), omega=1.0)
    >>> round(float(res.force[0, 1]), 12)
    1.5
    >>> np.round(np.diag(res.jacobian[0]), 12).tolist()
    [3.0, 4.5, 1.5]
    """
    n_el = len(elements)
    zt, zdt, f, gz, gv = sample_laws(elements, basis, z, omega)
    force = basis.analyze(f)
    if jacobian and resolved:
        gz, gv = resolved_slopes(elements, zt, zdt, gz, gv)
    if not jacobian:
        return AFTResult(force, None, None, zt, zdt)
    jac = basis.product_matrix(gz)
    vel = np.array([bool(e.uses_velocity) for e in elements], dtype=bool)
    domega = np.zeros_like(force)
    if vel.any():
        jac[vel] += apply_derivative_right(basis.product_matrix(gv[vel]), basis, omega)
        domega[vel] = basis.analyze(gv[vel] * zdt[vel] / omega)
    assert jac.shape == (n_el, basis.n_coef, basis.n_coef)
    return AFTResult(force, jac, domega, zt, zdt)
