"""Period-doubling and Neimark-Sacker classification on a system whose multipliers are known.

q'' + c q' + k q = cos(Omega t) has the Floquet multipliers mu = exp(lambda T), T = 2 pi / Omega,
with lambda = -c/2 +- i sqrt(k - c^2/4), whatever its periodic response: continued in the
damping c from +0.1 to -0.1, the pair leaves the unit circle at c = 0 with arg mu = 2 pi
sqrt(k) / Omega. At Omega = 3 sqrt(k) it leaves at +-2 pi/3 (a Neimark-Sacker point); at
Omega = 2 sqrt(k) at -1 (a period doubling: the pair meets at -1 at c = 0).
"""

from __future__ import annotations

import numpy as np
import pytest

from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.solvers.continuation import ContinuationOptions
from hbtool.solvers.hb.continuation import ModelParameter, continue_periodic
from hbtool.solvers.hb.floquet import classify_crossing, floquet_of
from hbtool.solvers.hb.guess import linear_guess
from hbtool.solvers.hb.residual import HBProblem

K = 4.0  # natural frequency sqrt(K) = 2


def _problem(c: float) -> HBProblem:
    system = MechanicalSystem(
        mass=[[1.0]],
        damping=[[c]],
        stiffness=[[K]],
        elements=(),
        excitation=HarmonicExcitation([0.0], [[1.0]], [[0.0]]),
    )
    return HBProblem(system, harmonics=3)


def _multipliers(c: float, omega: float) -> np.ndarray:
    lam = -c / 2 + 1j * np.sqrt(K - c**2 / 4)
    return np.exp(np.array([lam, np.conj(lam)]) * 2 * np.pi / omega)


@pytest.mark.parametrize("omega, kind", [(3.0 * np.sqrt(K), "neimark-sacker"), (2.0 * np.sqrt(K), "period-doubling")])
def test_stability_loss_is_located_and_classified_by_the_multiplier_that_crossed(omega, kind):
    # Hill's method on the orbit gives the analytic multipliers (before and after the crossing)
    for c in (0.1, -0.1):
        p = _problem(c)
        fl = floquet_of(p, p.expand(linear_guess(p, omega), omega), omega)
        np.testing.assert_allclose(np.sort_complex(fl.multipliers), np.sort_complex(_multipliers(c, omega)), atol=1e-9)
        assert fl.stable == (c > 0)
    par = ModelParameter(_problem, omega=lambda c: omega, abs_floor=1.0)
    opt = ContinuationOptions(ds=0.02, ds_max=0.05, locate_tol=1e-8)
    branch = continue_periodic(par, linear_guess(_problem(0.1), omega), 0.1, -0.1, opt)
    assert branch.success, branch.message
    changes = [p for p in branch.special_points if p.kind not in ("fold", "branch-point")]
    assert [p.kind for p in changes] == [kind]
    # the monitor counts multipliers with |mu| > 1 + 1e-6: |mu| = exp(-c pi / Omega) passes that at
    c_star = -omega * np.log1p(1e-6) / np.pi
    assert changes[0].lam == pytest.approx(c_star, abs=1e-8)
    assert bool(branch.stable[0]) and not bool(branch.stable[-1])


def test_an_unstable_orbit_says_how_it_lost_stability():
    """The largest multiplier of an unstable orbit names the kind (what ``hbtool hb`` reports)."""
    for omega, kind in ((3.0 * np.sqrt(K), "neimark-sacker"), (2.0 * np.sqrt(K), "period-doubling")):
        p = _problem(-0.01)
        fl = floquet_of(p, p.expand(linear_guess(p, omega), omega), omega)
        assert not fl.stable and classify_crossing(fl, which="largest") == kind
