"""The harmonic-balance residual of a MechanicalSystem, with exact Jacobian.

Unknowns: the real Fourier coefficients (layout of :mod:`hbtool.solvers.hb.basis`) of the
retained coordinates, stored coordinate-major as a flat vector x of length m P
(x[i P:(i+1) P] are the coefficients of retained coordinate i). Per basis harmonic k the
linear part is the complex dynamic stiffness

    S_k(omega) = K - (k Omega)^2 M + i k Omega C,     Omega = omega / nu,

acting on Q_k = a_k - i b_k, so the residual is block diagonal per harmonic apart from the
nonlinear element forces (computed by AFT).

Exact condensation: the coordinates touched by no element (``l``) enter only linearly, so
per harmonic Q_l = S_ll^-1 (P_l - S_ln Q_n) and the retained equations are

    (S_nn - S_nl S_ll^-1 S_ln) Q_n + F_nl(Q_n) = P_n - S_nl S_ll^-1 P_l,

which is exact (no approximation), shrinks the Newton system from n P to m P unknowns and
is used whenever S_ll is invertible at the static harmonic (K_ll nonsingular).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.eom.elements import NonlinearElement
from hbtool.eom.system import MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.runtime import available_memory, format_bytes
from hbtool.solvers.hb import aft
from hbtool.solvers.hb.basis import HarmonicBasis, default_samples, minimum_samples, n_coefficients
from hbtool.solvers.hb.blocks import add_element_jacobians, block_indices, linear_matrix
from hbtool.solvers.hb.krylov import jacobian_operator


@dataclass(frozen=True, eq=False)
class LinearBlocks:
    """Per-harmonic linear operator of the retained equations at one omega.

    Attributes
    ----------
    omega : float
        Excitation angular frequency [rad/s].
    op : ndarray, complex, shape (H+1, m, m)
        L_k (condensed dynamic stiffness, or S_k itself without condensation).
    rhs : ndarray, complex, shape (H+1, m)
        Load P~_k on the retained equations.
    dop, drhs : ndarray
        Their derivatives with respect to omega.
    lift_op, lift_rhs : ndarray or None, complex, shapes (H+1, n_l, m), (H+1, n_l)
        Q_l = lift_rhs - lift_op Q_n (condensation only).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> osc = MechanicalSystem(mass=[[1.0]], damping=[[0.2]], stiffness=[[4.0]], elements=(),
    ...                        excitation=HarmonicExcitation([0.5], [[1.0]], [[0.0]]))
    >>> lb = HBProblem(osc, harmonics=2).linear_blocks(1.0)
    >>> lb.op.shape, lb.op[:, 0, 0].tolist()           # S_k = K - k^2 M + i k C
    ((3, 1, 1), [(4+0j), (3+0.2j), 0.4j])
    >>> lb.rhs[:, 0].tolist(), lb.lift_op is None     # no condensation without elements
    ([(0.5+0j), (1+0j), 0j], True)
    """

    omega: float
    op: NDArray[np.complex128]
    rhs: NDArray[np.complex128]
    dop: NDArray[np.complex128]
    drhs: NDArray[np.complex128]
    lift_op: NDArray[np.complex128] | None
    lift_rhs: NDArray[np.complex128] | None


@dataclass(frozen=True, eq=False)
class HBProblem:
    """Harmonic balance of ``system`` with H harmonics of omega / nu and N AFT samples.

    Parameters
    ----------
    system : MechanicalSystem
    harmonics : int
        H >= 1 (harmonics of the fundamental omega / nu).
    samples : int, optional
        AFT samples N per fundamental period; default :func:`~hbtool.solvers.hb.basis.default_samples`.
        Values below :func:`~hbtool.solvers.hb.basis.minimum_samples` are rejected.
    subharmonic : int
        nu >= 1; the response period is nu times the excitation period.
    condense : {"auto", True, False}
        Exact condensation onto the coordinates touched by nonlinear elements.
    elements : sequence of NonlinearElement, optional
        Laws to use instead of ``system.elements`` (same count and directions); how the
        smoothing homotopy swaps regularised laws in.
    jacobian : {"exact", "resolved"}
        ``"exact"``: the exact derivative of the discrete AFT residual; ``"resolved"``:
        sampling-resolved law slopes (see :func:`hbtool.solvers.hb.aft.resolved_slopes`),
        for Newton on laws with sub-sample switches. The residual is the same.
    linear_solver : {"direct", "krylov"}
        What :meth:`residual` returns as dR/dx: the dense matrix (``"direct"``, for LU) or a
        matrix-free :class:`~hbtool.solvers.hb.krylov.JacobianOperator` (``"krylov"``, for
        GMRES; many harmonics). The residual and dR/domega are the same.

    Attributes
    ----------
    basis : HarmonicBasis
    retained : ndarray of int
        Indices of the coordinates that are unknowns of the Newton system.
    n_unknowns : int
        m P.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.elements import CubicSpring
    >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
    >>> from hbtool.solvers.hb.residual import HBProblem
    >>> # two unit masses in a chain, a cubic spring on q1, forced at q2: q2 is condensed out
    >>> chain = MechanicalSystem(mass=np.eye(2), damping=0.1 * np.eye(2), stiffness=[[2.0, -1.0], [-1.0, 2.0]],
    ...                          elements=(CubicSpring([1.0, 0.0], 0.5),),
    ...                          excitation=HarmonicExcitation([0.0, 0.0], [[0.0, 1.0]], [[0.0, 0.0]]))
    >>> problem = HBProblem(chain, harmonics=3)
    >>> problem.condensed, problem.retained.tolist(), problem.n_unknowns, problem.samples
    (True, [0], 7, 15)
    >>> r, drdx, drdomega = problem.residual(np.zeros(7), 0.5)
    >>> r.shape, drdx.shape, drdomega.shape, problem.expand(np.zeros(7), 0.5).shape
    ((7,), (7, 7), (7,), (2, 7))
    """

    system: MechanicalSystem
    harmonics: int
    samples: int | None = None
    subharmonic: int = 1
    condense: bool | str = "auto"
    elements: Sequence[NonlinearElement] | None = None
    jacobian: str = "exact"
    linear_solver: str = "direct"
    basis: HarmonicBasis = field(init=False)
    retained: NDArray[np.int64] = field(init=False)
    condensed: bool = field(init=False)
    # memo of the linear blocks of the last omega (Newton calls the residual many times at
    # one frequency); the only mutable state, invisible to callers
    _cache: dict = field(init=False, repr=False)
    _lin: NDArray[np.int64] = field(init=False, repr=False)
    _w: NDArray[np.float64] = field(init=False, repr=False)
    _rc: NDArray[np.int64] = field(init=False, repr=False)
    _cc: NDArray[np.int64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sysm = self.system
        if not isinstance(sysm, MechanicalSystem):
            raise ModelError("system must be a MechanicalSystem")
        h = self.harmonics
        if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
            raise ModelError(f"harmonics H must be an integer >= 1, got {h!r}")
        nu = self.subharmonic
        if isinstance(nu, bool) or not isinstance(nu, (int, np.integer)) or nu < 1:
            raise ModelError(f"subharmonic order nu must be an integer >= 1, got {nu!r}")
        els = tuple(sysm.elements if self.elements is None else self.elements)
        if len(els) != len(sysm.elements):
            raise ModelError(f"elements override has {len(els)} laws, the system has {len(sysm.elements)}")
        n = sysm.n_dof
        for e in els:
            if np.asarray(e.direction).shape != (n,):
                raise ModelError(
                    f"element {e.name!r} acts on {np.asarray(e.direction).size} coordinates but the system has {n}"
                )
        degrees = [e.degree for e in els]
        nmin = minimum_samples(int(h), degrees)
        ns = default_samples(int(h), degrees) if self.samples is None else self.samples
        if isinstance(ns, bool) or not isinstance(ns, (int, np.integer)):
            raise ModelError(f"time samples N must be an integer, got {ns!r}")
        if ns < nmin:
            kinds = (
                "polynomial degree " + str(max(d for d in degrees if d is not None))
                if all(d is not None for d in degrees) and degrees
                else "a nonsmooth law"
                if degrees
                else "exact transforms"
            )
            raise ModelError(
                f"time samples N = {ns} is below the minimum {nmin} for H = {h} with {kinds} "
                "(anti-aliasing bound (m+1)H+1 for polynomial laws, 4H+1 for nonsmooth laws)"
            )
        hf = sysm.excitation.n_harmonics
        if np.any(sysm.excitation.cos[(h // nu) :] != 0) or np.any(sysm.excitation.sin[(h // nu) :] != 0):
            raise ModelError(
                f"H = {h} cannot represent the excitation: it has harmonics up to {hf} of omega, "
                f"which need H >= {hf * nu} with nu = {nu}"
            )
        object.__setattr__(self, "harmonics", int(h))
        object.__setattr__(self, "subharmonic", int(nu))
        object.__setattr__(self, "elements", els)
        object.__setattr__(self, "samples", int(ns))
        w = np.array([np.asarray(e.direction, float) for e in els]).reshape(len(els), n)
        touched = np.flatnonzero(np.any(w != 0, axis=0))
        others = np.setdiff1d(np.arange(n), touched)
        if self.jacobian not in ("exact", "resolved"):
            raise ModelError(f"jacobian must be 'exact' or 'resolved', got {self.jacobian!r}")
        if self.linear_solver not in ("direct", "krylov"):
            raise ModelError(f"linear_solver must be 'direct' or 'krylov', got {self.linear_solver!r}")
        mode = self.condense
        if mode not in ("auto", True, False):
            raise ModelError(f"condense must be 'auto', True or False, got {mode!r}")
        can = others.size > 0 and touched.size > 0
        if can:
            kll = sysm.stiffness[np.ix_(others, others)]
            can = np.linalg.matrix_rank(kll) == others.size
        if mode is True and not can:
            raise ModelError("condensation needs linear coordinates with a nonsingular stiffness block K_ll")
        cond = bool(can) if mode == "auto" else bool(mode)
        ret = touched if cond else np.arange(n)
        object.__setattr__(self, "condensed", cond)
        object.__setattr__(self, "retained", ret)
        object.__setattr__(self, "_lin", others if cond else np.zeros(0, dtype=int))
        object.__setattr__(self, "_w", w[:, ret])
        object.__setattr__(self, "_cache", {})
        need, avail = self.memory_estimate(), available_memory()
        if need > avail:
            raise ModelError(
                f"H = {h} harmonics with N = {ns} samples ({self.n_unknowns} unknowns, "
                f"{self.linear_solver} linear solves) needs about {format_bytes(need)} of memory; this "
                f"machine has {format_bytes(avail)} available: use fewer harmonics or samples"
                + (", or linear_solver='krylov'" if self.linear_solver == "direct" else "")
            )
        object.__setattr__(self, "basis", HarmonicBasis(int(h), int(ns)))  # after the check: it allocates per sample
        rc, cc = block_indices(int(h), ret.size)
        object.__setattr__(self, "_rc", rc)
        object.__setattr__(self, "_cc", cc)

    # ------------------------------------------------------------------ sizes
    @property
    def n_retained(self) -> int:
        """Number m of retained coordinates."""
        return int(self.retained.size)

    @property
    def n_unknowns(self) -> int:
        """Size m P of the Newton system."""
        return self.n_retained * n_coefficients(self.harmonics)

    def memory_estimate(self) -> int:
        """Bytes the residual and its Newton steps need at most (dense: the Jacobian, its LU and
        the element blocks; matrix-free: the sampled slopes, the GMRES basis and the coarse LU),
        from the sizes alone, before anything is allocated.

        Examples
        --------
        >>> from hbtool.eom.elements import CubicSpring
        >>> from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
        >>> from hbtool.solvers.hb.residual import HBProblem
        >>> duffing = MechanicalSystem(mass=[[1.0]], damping=[[0.1]], stiffness=[[1.0]],
        ...                            elements=(CubicSpring([1.0], 0.5),),
        ...                            excitation=HarmonicExcitation([0.0], [[0.2]], [[0.0]]))
        >>> HBProblem(duffing, harmonics=64).memory_estimate() < 10 * 2**20   # a few MB
        True
        """
        n, m, p = self.system.n_dof, self.n_retained, n_coefficients(self.harmonics)
        n_el, ns = len(self.elements), self.samples
        samples = 16 * (n + n_el) * ns * 8  # time samples of coordinates, laws, slopes (a few copies)
        if self.linear_solver == "direct":
            dense = 3 * (m * p) ** 2 * 8  # the Jacobian, a scaled copy and its LU
            return int(samples + dense + n_el * p * p * 8)  # plus one P x P block per element
        hc = min(512, self.harmonics)
        coarse = 2 * (m * (2 * hc + 1)) ** 2 * 8
        return int(samples + coarse + 60 * m * p * 8 + (self.harmonics + 1) * m * m * 16)

    @property
    def element_directions(self) -> NDArray[np.float64]:
        """Directions w of the elements restricted to the retained coordinates, shape (n_el, m):
        element e's coordinate is z_e = w_e^T q_retained."""
        return self._w

    @property
    def scale(self) -> NDArray[np.float64]:
        """Scale of every unknown (dof_scale of its coordinate), shape (m P,)."""
        return np.repeat(self.system.dof_scale[self.retained], self.basis.n_coef)

    # ------------------------------------------------------------------ linear part
    def _excitation(self, omega: float) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """Complex load per harmonic at ``omega`` and its derivative in omega (zero unless the
        system's forcing is scheduled over frequency)."""

        def per_harmonic(mean, cos, sin):
            p = np.zeros((self.harmonics + 1, self.system.n_dof), dtype=complex)
            p[0] = mean
            kk = np.arange(1, cos.shape[0] + 1) * self.subharmonic
            ok = kk <= self.harmonics
            p[kk[ok]] = cos[ok] - 1j * sin[ok]
            return p

        exc = self.system.excitation_at(omega)
        rate = self.system.excitation_rate(omega)
        pk = per_harmonic(exc.mean, exc.cos, exc.sin)
        return pk, (np.zeros_like(pk) if rate is None else per_harmonic(*rate))

    def linear_blocks(self, omega: float) -> LinearBlocks:
        """Per-harmonic linear operator and load at excitation frequency ``omega`` [rad/s]."""
        omega = float(omega)
        hit = self._cache.get("lin")
        if hit is not None and hit.omega == omega:
            return hit
        sysm = self.system
        nu = self.subharmonic
        wk = (omega / nu) * np.arange(self.harmonics + 1)
        s = (
            sysm.stiffness[None]
            - (wk**2)[:, None, None] * sysm.mass[None]
            + 1j * wk[:, None, None] * sysm.damping[None]
        )
        # d/domega of S_k, with k Omega = k omega / nu
        kn = np.arange(self.harmonics + 1) / nu
        ds = (-2.0 * wk * kn)[:, None, None] * sysm.mass[None] + 1j * kn[:, None, None] * sysm.damping[None]
        pk, dpk = self._excitation(omega)
        r = self.retained
        if not self.condensed:
            lb = LinearBlocks(omega, s, pk, ds, dpk, None, None)
        else:
            li = self._lin
            snn, snl = s[:, r][:, :, r], s[:, r][:, :, li]
            sln, sll = s[:, li][:, :, r], s[:, li][:, :, li]
            dnn, dnl = ds[:, r][:, :, r], ds[:, r][:, :, li]
            dln, dll = ds[:, li][:, :, r], ds[:, li][:, :, li]
            pn, pl = pk[:, r], pk[:, li]
            x = np.linalg.solve(sll, np.concatenate([sln, pl[:, :, None]], axis=2))
            x1, x2 = x[:, :, :-1], x[:, :, -1]
            op = snn - snl @ x1
            rhs = pn - np.einsum("kij,kj->ki", snl, x2)
            # derivatives of the Schur complement: d(S_ll^-1) = -S_ll^-1 dS_ll S_ll^-1
            dpn, dpl = dpk[:, r], dpk[:, li]
            y = np.linalg.solve(
                sll, np.concatenate([dln - dll @ x1, (dpl - np.einsum("kij,kj->ki", dll, x2))[:, :, None]], axis=2)
            )
            y1, y2 = y[:, :, :-1], y[:, :, -1]
            dop = dnn - dnl @ x1 - snl @ y1
            drhs = dpn - np.einsum("kij,kj->ki", dnl, x2) - np.einsum("kij,kj->ki", snl, y2)
            lb = LinearBlocks(omega, op, rhs, dop, drhs, x1, x2)
        self._cache["lin"] = lb
        return lb

    def _linear_matrix(self, op: NDArray[np.complex128]) -> NDArray[np.float64]:
        return linear_matrix(op, self._rc, self._cc)

    # ------------------------------------------------------------------ residual
    def residual(
        self, x: ArrayLike, omega: float, jacobian: bool = True
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """Residual R(x, omega) of the retained equations and its exact partials.

        Parameters
        ----------
        x : array_like, shape (m P,)
            Coefficients of the retained coordinates (physical units of each coordinate).
        omega : float
            Excitation angular frequency [rad/s].
        jacobian : bool
            Also return dR/dx (m P, m P) and dR/domega (m P,).

        Returns
        -------
        r, drdx, drdomega : ndarray
            Residual in the force units of each equation; ``None`` partials when
            ``jacobian`` is False.
        """
        b = self.basis
        p, m = b.n_coef, self.n_retained
        q = np.asarray(x, dtype=float).reshape(m, p)
        lb = self.linear_blocks(omega)
        qc = b.to_complex(q)
        rc = np.einsum("kij,jk->ik", lb.op, qc) - lb.rhs.T
        r = b.from_complex(rc)
        om_b = omega / self.subharmonic
        jac = dom = None
        if jacobian and self.linear_solver == "krylov":
            return self._residual_krylov(q, qc, r, lb, omega)
        if self.elements:
            z = self._w @ q
            res = aft.evaluate(self.elements, b, z, om_b, jacobian=jacobian, resolved=self.jacobian == "resolved")
            r = r + self._w.T @ res.force
        if jacobian:
            jac = self._linear_matrix(lb.op)
            dom = b.from_complex(np.einsum("kij,jk->ik", lb.dop, qc) - lb.drhs.T).ravel()
            if self.elements:
                add_element_jacobians(jac, self._w, res.jacobian)
                dom = dom + (self._w.T @ res.domega).ravel() / self.subharmonic
        return r.ravel(), jac, dom

    def _residual_krylov(self, q, qc, r_lin, lb, omega):
        """Residual, matrix-free dR/dx and dR/domega from one sampling of the laws."""
        b = self.basis
        om_b = omega / self.subharmonic
        dom = b.from_complex(np.einsum("kij,jk->ik", lb.dop, qc) - lb.drhs.T)
        r = r_lin
        slopes = None
        if self.elements:
            zt, zdt, f, gz, gv = aft.sample_laws(self.elements, b, self._w @ q, om_b)
            r = r + self._w.T @ b.analyze(f)
            if self.jacobian == "resolved":
                # as the dense path: the resolved rate slopes also enter dR/domega
                gz, gv = aft.resolved_slopes(self.elements, zt, zdt, gz, gv)
            slopes = (gz, gv)
            vel = np.array([bool(e.uses_velocity) for e in self.elements], dtype=bool)
            if vel.any():
                domega = np.zeros((len(self.elements), b.n_coef))
                domega[vel] = b.analyze(gv[vel] * zdt[vel] / om_b)
                dom = dom + (self._w.T @ domega) / self.subharmonic
        jac = jacobian_operator(self, q.ravel(), omega, slopes=slopes)
        return r.ravel(), jac, dom.ravel()

    # ------------------------------------------------------------------ coordinates
    def expand(self, x: ArrayLike, omega: float) -> NDArray[np.float64]:
        """Coefficients of all n coordinates, shape (n, P), from the retained unknowns."""
        b = self.basis
        p, m = b.n_coef, self.n_retained
        q = np.asarray(x, dtype=float).reshape(m, p)
        out = np.zeros((self.system.n_dof, p))
        out[self.retained] = q
        if self.condensed:
            lb = self.linear_blocks(omega)
            qc = b.to_complex(q)
            ql = lb.lift_rhs.T - np.einsum("kij,jk->ik", lb.lift_op, qc)
            out[self._lin] = b.from_complex(ql)
        return out

    def reduce(self, coefficients: ArrayLike) -> NDArray[np.float64]:
        """Retained unknowns x (m P,) from full coefficients (n, P') of any H' (truncated or zero-padded)."""
        c = np.asarray(coefficients, dtype=float)
        if c.ndim != 2 or c.shape[0] != self.system.n_dof:
            raise ModelError(f"coefficients must have shape ({self.system.n_dof}, P), got {c.shape}")
        p = self.basis.n_coef
        out = np.zeros((self.system.n_dof, p))
        k = min(p, c.shape[1])
        out[:, :k] = c[:, :k]
        return out[self.retained].ravel()

    def force_scale(self, x: ArrayLike, omega: float) -> NDArray[np.float64]:
        """Typical force of every retained equation, shape (m P,), for residual scaling.

        Per equation i: the largest of (a) the load magnitude over the harmonics, (b) the
        linear force of the fundamental harmonic at the coordinate scales, sum_j |L_1,ij| s_j,
        and (c) for each element acting on it, max|f_e| + max|df_e/dz| s_e over the AFT
        samples of ``x``. Rate derivatives are left out on purpose: the regularised friction
        slope (1e3 s/rad times the friction level) says nothing about the force level.
        """
        b = self.basis
        lb = self.linear_blocks(omega)
        s = self.system.dof_scale[self.retained]
        fa = np.max(np.abs(lb.rhs), axis=0)
        fb = np.abs(lb.op[min(1, self.harmonics)]) @ s
        fc = np.zeros_like(fa)
        if self.elements:
            q = np.asarray(x, dtype=float).reshape(self.n_retained, b.n_coef)
            z = self._w @ q
            zt = b.synthesize(z)
            zdt = b.synthesize(b.derivative(z, omega / self.subharmonic))
            se = np.abs(self._w) @ s
            for i, e in enumerate(self.elements):
                f, gz, _ = e.law(zt[i], zdt[i])
                fc += np.abs(self._w[i]) * (np.max(np.abs(f)) + np.max(np.abs(gz)) * se[i])
        f = np.maximum(np.maximum(fa, fb), fc)
        f = np.where(f > 0, f, 1.0)
        return np.repeat(f, b.n_coef)
