"""What the two-parameter boundary continuations share: an extended system [R; g] = 0 in scaled
unknowns u = (x / s, omega / omega_ref) with the parameter mu = p / p_ref, its problems built per
parameter value, and its continuation in p with the frequency free within a range
(:mod:`hbtool.solvers.hb.grazing`, :mod:`hbtool.solvers.hb.bifurcation_curves`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hbtool.solvers.continuation import ContinuationOptions, ContinuationResult, continue_branch, newton_fixed


class ScaledExtension:
    """Base of an extended system: the scales, the problems per parameter value (the last few
    kept, ``make(p)`` builds one), and the maps between physical and scaled unknowns."""

    #: problems kept per parameter value (a Newton iterate and its difference steps)
    KEEP = 6

    def __init__(self, make: Callable[[float], Any], scale: NDArray, omega0: float, p0: float, abs_floor: float):
        self._make, self._cache = make, {}
        self.xs = scale
        self.om_ref = abs(float(omega0))
        self.p_ref = max(abs(float(p0)), abs_floor)

    def at(self, p: float):
        key = float(p)
        if key not in self._cache:
            if len(self._cache) > self.KEEP:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = self._make(key)
        return self._cache[key]

    def physical(self, u: NDArray, mu: float) -> tuple[NDArray, float, float]:
        n = self.xs.size
        return u[:n] * self.xs, float(u[n]) * self.om_ref, float(mu) * self.p_ref

    def scaled(self, x: NDArray, omega: float) -> NDArray:
        return np.concatenate([np.asarray(x, float) / self.xs, [omega / self.om_ref]])

    @staticmethod
    def failed_step(size: int) -> tuple[NDArray, NDArray, NDArray]:
        """What the extended system returns where the model has no valid point (a trial parameter
        outside its range, a forcing without an operating point): a failed corrector step."""
        return np.full(size, np.inf), np.eye(size), np.zeros(size)


def continue_in_parameter(
    ext: ScaledExtension,
    x0: NDArray,
    omega0: float,
    p0: float,
    p_end: float,
    options: ContinuationOptions | None,
    omega_bounds: tuple[float, float] | None,
    p_bounds: tuple[float, float] | None,
) -> tuple[ContinuationResult, NDArray, NDArray, NDArray, str]:
    """Continue ``ext`` from (x0, omega0) at p0 towards p_end within ``p_bounds`` (default between
    p0 and p_end), stopping where omega leaves ``omega_bounds``; returns the driver's result, the
    points' x, omega and p (physical units) and the message."""
    lo, hi = p_bounds if p_bounds is not None else (min(p0, p_end), max(p0, p_end))
    opt = replace(options or ContinuationOptions(), lam_bounds=(lo / ext.p_ref, hi / ext.p_ref))
    left = {"message": ""}

    def inside(i: int, u: NDArray, mu: float) -> bool:
        om = float(u[-1]) * ext.om_ref
        if omega_bounds is not None and not omega_bounds[0] <= om <= omega_bounds[1]:
            left["message"] = f"left the frequency range at omega = {om:.6g} rad/s"
            return True
        return False

    res = continue_branch(
        ext, ext.scaled(x0, float(omega0)), float(p0) / ext.p_ref, float(p_end) / ext.p_ref, opt, callback=inside
    )
    n = ext.xs.size
    x = res.x[:, :n] * ext.xs if res.x.size else np.zeros((0, n))
    om = res.x[:, n] * ext.om_ref if res.x.size else np.zeros(0)
    return res, x, om, res.lam * ext.p_ref, left["message"] or res.message


def solve_at_parameter(ext: ScaledExtension, x0: NDArray, omega0: float, p: float, tol: float, max_iter: int):
    """Newton on ``ext`` at the fixed parameter ``p`` from (x0, omega0): (x, omega, converged)."""
    u, _, _, ok = newton_fixed(ext, ext.scaled(x0, float(omega0)), float(p) / ext.p_ref, tol, max_iter)
    x, om, _ = ext.physical(u, float(p) / ext.p_ref)
    return x, om, bool(ok) and bool(np.isfinite(om))
