"""Multi-staged clutch damper: description and torque law (spec section 3, eqs. 17-22).

Sign convention: d1 = theta_flywheel - theta_hub (rad) is positive when the engine drives
(wide-open throttle), and the clutch torque T_C acts on the flywheel as -T_C and on the
hub as +T_C.

The law is T_C(d1, d1dot) = T_S(d) + T_H(d, d1dot) + T_Pr(d) with d = d1 - phi_Pr when a
pre-load is present (else d = d1). Each part is a sum of tanh switches of sharpness
``sharpness`` (the paper's s_C = 1e3 in 1/rad and s/rad); ``sharpness = inf`` evaluates
the sharp, piecewise-linear limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hbtool.exceptions import ModelError
from hbtool.model import validate as v
from hbtool.model.smooth import smooth_sign

HYSTERESIS_LAWS = ("paper", "symmetric")


@dataclass(frozen=True)
class ClutchDamper:
    """A multi-staged clutch damper with hysteresis, pre-load and optional stoppers.

    Parameters
    ----------
    name : str
        Label (e.g. ``"A"``).
    stiffness : tuple of float, length N
        Stage stiffnesses k_1..k_N [N m/rad], each >= 0.
    hysteresis : tuple of float, length N
        Stage hysteresis levels H_1..H_N [N m], each >= 0 (friction band width in stage j).
    positive_angles : tuple of float, length N
        phi_p1 <= ... <= phi_pN [rad], >= 0. The first N-1 are stage transitions, the N-th
        the end of travel where a positive stopper begins.
    negative_angles : tuple of float, length N
        The negative-side angles with their sign, -phi_n1 >= ... >= -phi_nN [rad], <= 0
        (as listed in the paper's Table 3).
    preload_positive, preload_negative : float
        T_Pr1 >= 0 and T_Pr2 <= 0 [N m]; both zero for no pre-load.
    preload_angle : float
        phi_Pr [rad]; the law is evaluated at d1 - phi_Pr.
    stopper_positive, stopper_negative : bool
        Whether a stopper stage of stiffness ``stopper_stiffness`` begins beyond the last
        angle on that side (no further hysteresis increment).
    stopper_stiffness : float
        Stopper stage stiffness [N m/rad] (the paper: 4 x 1838.0).
    hysteresis_law : {"paper", "symmetric"}
        ``"paper"``: eqs. 18-21 (unloading branch continuous across stages);
        ``"symmetric"``: +-H_j/2 about T_S in stage j.
    sharpness : float
        tanh sharpness s_C [1/rad and s/rad]; ``inf`` for the sharp law.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.clutch import ClutchDamper
    >>> c = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                  positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3), sharpness=np.inf)
    >>> c.n_stages
    2
    >>> c.mean_stage_stiffness(5.0)
    100.0
    >>> [float(x) for x in c.torque(0.2, 1.0)]
    [14.5, 100.0, 0.0]
    """

    name: str
    stiffness: tuple[float, ...]
    hysteresis: tuple[float, ...]
    positive_angles: tuple[float, ...]
    negative_angles: tuple[float, ...]
    preload_positive: float = 0.0
    preload_negative: float = 0.0
    preload_angle: float = 0.0
    stopper_positive: bool = False
    stopper_negative: bool = False
    stopper_stiffness: float = 4 * 1838.0
    hysteresis_law: str = "paper"
    sharpness: float = 1.0e3
    _field: str = field(default="clutch", repr=False, compare=False)

    def __post_init__(self) -> None:
        f = f"{self._field}.{self.name}" if self._field == "clutch" else self._field
        k = v.float_tuple(f"{f}.stiffness", self.stiffness)
        h = v.float_tuple(f"{f}.hysteresis", self.hysteresis)
        pa = v.float_tuple(f"{f}.positive_angles", self.positive_angles)
        na = v.float_tuple(f"{f}.negative_angles", self.negative_angles)
        n = len(k)
        if n < 1:
            raise ModelError(f"{f}.stiffness must list at least one stage, got {list(self.stiffness)!r}")
        for key, seq in (("hysteresis", h), ("positive_angles", pa), ("negative_angles", na)):
            if len(seq) != n:
                raise ModelError(f"{f}.{key} has {len(seq)} entries but {f}.stiffness has {n} stages")
        for i, x in enumerate(k):
            v.nonnegative(f"{f}.stiffness[{i}]", x)
        for i, x in enumerate(h):
            v.nonnegative(f"{f}.hysteresis[{i}]", x)
        for i, x in enumerate(pa):
            if x < 0:
                raise ModelError(f"{f}.positive_angles[{i}] must be >= 0, got {x!r}")
            if i and x < pa[i - 1]:
                raise ModelError(f"{f}.positive_angles must be non-decreasing; entry {i} = {x!r} < {pa[i - 1]!r}")
        for i, x in enumerate(na):
            if x > 0:
                raise ModelError(f"{f}.negative_angles[{i}] must be <= 0, got {x!r}")
            if i and x > na[i - 1]:
                raise ModelError(
                    f"{f}.negative_angles must be non-increasing (more negative); entry {i} = {x!r} > {na[i - 1]!r}"
                )
        tp = v.nonnegative(f"{f}.preload_positive", self.preload_positive)
        tn = v.finite(f"{f}.preload_negative", self.preload_negative)
        if tn > 0:
            raise ModelError(f"{f}.preload_negative must be <= 0, got {self.preload_negative!r}")
        object.__setattr__(self, "stiffness", k)
        object.__setattr__(self, "hysteresis", h)
        object.__setattr__(self, "positive_angles", pa)
        object.__setattr__(self, "negative_angles", na)
        object.__setattr__(self, "preload_positive", tp)
        object.__setattr__(self, "preload_negative", tn)
        object.__setattr__(self, "preload_angle", v.finite(f"{f}.preload_angle", self.preload_angle))
        object.__setattr__(self, "stopper_stiffness", v.nonnegative(f"{f}.stopper_stiffness", self.stopper_stiffness))
        for key in ("stopper_positive", "stopper_negative"):
            if not isinstance(getattr(self, key), bool):
                raise ModelError(f"{f}.{key} must be true or false, got {getattr(self, key)!r}")
        v.choice(f"{f}.hysteresis_law", self.hysteresis_law, HYSTERESIS_LAWS)
        object.__setattr__(self, "sharpness", v.sharpness(f"{f}.sharpness", self.sharpness))

    @property
    def n_stages(self) -> int:
        """Number of stiffness stages N (stoppers not counted)."""
        return len(self.stiffness)

    def _switches(self) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Positive switch angles, negative switch magnitudes and the elastic increments.

        Returns arrays (phi_p, phi_n, dk_p, dk_n) of the stage transitions j = 2..N plus the
        stoppers; a side without a stopper gets a zero increment there.
        """
        k = np.asarray(self.stiffness)
        pa = np.asarray(self.positive_angles)
        na = -np.asarray(self.negative_angles)
        dk_stage = np.diff(k)
        phi_p = list(pa[:-1])
        phi_n = list(na[:-1])
        dk_p = list(dk_stage)
        dk_n = list(dk_stage)
        # stoppers are one more switch on each side; a disabled side adds nothing
        phi_p.append(pa[-1])
        phi_n.append(na[-1])
        dk_stop = self.stopper_stiffness - k[-1]
        dk_p.append(dk_stop if self.stopper_positive else 0.0)
        dk_n.append(dk_stop if self.stopper_negative else 0.0)
        return np.array(phi_p), np.array(phi_n), np.array(dk_p), np.array(dk_n)

    def torque(self, d1: ArrayLike, d1dot: ArrayLike):
        """Shortcut for :func:`clutch_torque` with this damper."""
        return clutch_torque(self, d1, d1dot)

    def static_torque_range(self) -> tuple[float, float]:
        """Lowest and highest torque [N m] the sharp elastic and pre-load torque can carry
        (-inf / +inf on a side whose last stage or stopper is stiff): a mean torque outside
        this range has no static equilibrium.

        Examples
        --------
        >>> import numpy as np
        >>> from hbtool.model.clutch import ClutchDamper
        >>> c = ClutchDamper("X", stiffness=(10.0, 0.0), hysteresis=(1.0, 1.0), positive_angles=(0.1, 0.3),
        ...                  negative_angles=(-0.1, -0.3), stopper_negative=True)
        >>> c.static_torque_range()       # flat after the first stage; the negative stopper is stiff
        (-inf, 1.0)
        """
        phi_p, phi_n, dk_p, dk_n = self._switches()
        sharp = _with_sharpness(self, np.inf)
        beyond = np.array([-(phi_n.max() + 1.0), phi_p.max() + 1.0])  # past every switch, where the curve is linear
        torque = elastic_torque(sharp, beyond)[0] + preload_torque(sharp, beyond)[0]
        slope_n = self.stiffness[0] + dk_n.sum()
        slope_p = self.stiffness[0] + dk_p.sum()
        return (-math.inf if slope_n > 0 else float(torque[0]), math.inf if slope_p > 0 else float(torque[1]))

    def mean_stage_stiffness(self, torque: float) -> float:
        """Stiffness [N m/rad] of the stage in which the sharp elastic torque equals ``torque``.

        Used as the effective linear clutch stiffness at a mean transmitted torque.
        """
        grid = np.linspace(min(self.negative_angles[-1], 0.0) - 0.5, max(self.positive_angles[-1], 0.0) + 0.5, 20001)
        sharp = _with_sharpness(self, np.inf)
        ts, dts = elastic_torque(sharp, grid)
        ts = ts + preload_torque(sharp, grid)[0]
        i = int(np.searchsorted(ts, torque))
        i = min(max(i, 1), grid.size - 1)
        return float(dts[i])


def _with_sharpness(c: ClutchDamper, s: float) -> ClutchDamper:
    from dataclasses import replace

    return replace(c, sharpness=s)


def _switch_signs(d: NDArray, sharpness: float) -> Callable[[float], tuple[NDArray, NDArray]]:
    """``sign(angle) -> smooth_sign(d - angle)``, each angle evaluated once: the elastic, the
    hysteresis and the pre-load parts switch at the same stage angles, and the switch is most
    of the clutch law's cost."""
    memo: dict[float, tuple[NDArray, NDArray]] = {}

    def sign(angle: float) -> tuple[NDArray, NDArray]:
        key = float(angle)
        if key not in memo:
            memo[key] = smooth_sign(d - key, sharpness)
        return memo[key]

    return sign


def elastic_torque(c: ClutchDamper, d: ArrayLike, sign=None) -> tuple[NDArray, NDArray]:
    """Elastic (stiffness) part T_S(d) of eq. 17 and dT_S/dd.

    Parameters
    ----------
    c : ClutchDamper
    d : array_like
        Clutch deflection measured from the pre-load angle [rad].
    sign : callable, optional
        Switch functions of ``d`` shared with the other parts (``_switch_signs``).

    Returns
    -------
    torque : ndarray [N m]
    stiffness : ndarray [N m/rad]

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.clutch import ClutchDamper, elastic_torque
    >>> c = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                  positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3), sharpness=np.inf)
    >>> torque, stiffness = elastic_torque(c, [0.05, 0.2])
    >>> np.round(torque, 4).tolist(), stiffness.tolist()
    ([0.5, 11.0], [10.0, 100.0])
    """
    d = np.asarray(d, dtype=float)
    sign = sign or _switch_signs(d, c.sharpness)
    phi_p, phi_n, dk_p, dk_n = c._switches()
    t = c.stiffness[0] * d
    dt = np.full_like(d, c.stiffness[0])
    for pp, pn, kp, kn in zip(phi_p, phi_n, dk_p, dk_n):
        if kp:
            u = d - pp
            th, dth = sign(pp)
            t = t + 0.5 * kp * u * (th + 1.0)
            dt = dt + 0.5 * kp * ((th + 1.0) + u * dth)
        if kn:
            u = d + pn
            th, dth = sign(-pn)
            t = t - 0.5 * kn * u * (th - 1.0)
            dt = dt - 0.5 * kn * ((th - 1.0) + u * dth)
    return t, dt


def hysteresis_torque(c: ClutchDamper, d: ArrayLike, ddot: ArrayLike, sign=None) -> tuple[NDArray, NDArray, NDArray]:
    """Dry-friction hysteresis part T_H(d, ddot) of eqs. 18-21 and its two partials (``sign``:
    as in :func:`elastic_torque`).

    Returns
    -------
    torque : ndarray [N m]
    d_torque_d_angle : ndarray [N m/rad]
    d_torque_d_rate : ndarray [N m s/rad]

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.clutch import ClutchDamper, hysteresis_torque
    >>> c = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                  positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3), sharpness=np.inf)
    >>> torque, _, _ = hysteresis_torque(c, [0.05, 0.2, 0.2], [1.0, 1.0, -1.0])
    >>> torque.tolist()
    [0.5, 3.5, -0.5]
    """
    d, ddot = np.broadcast_arrays(np.asarray(d, float), np.asarray(ddot, float))
    s = c.sharpness
    sign = sign or _switch_signs(d, s)
    h = np.asarray(c.hysteresis)
    sv, dsv = smooth_sign(ddot, s)
    phi_p = np.asarray(c.positive_angles[:-1])
    phi_n = -np.asarray(c.negative_angles[:-1])
    dh = np.diff(h)
    if c.hysteresis_law == "paper":
        t = 0.5 * h[-1] * sv
        dt_dv = 0.5 * h[-1] * dsv
        dt_dd = np.zeros_like(d)
        for pp, pn, dhj in zip(phi_p, phi_n, dh):
            if not dhj:
                continue
            a, da = sign(pp)
            b, db = sign(-pn)
            q = 0.25 * dhj
            t = t + q * (a * (1.0 + sv) + b * (1.0 - sv))
            dt_dd = dt_dd + q * (da * (1.0 + sv) + db * (1.0 - sv))
            dt_dv = dt_dv + q * (a - b) * dsv
        return t, dt_dd, dt_dv
    # symmetric: band H(d) of the stage d is in, centred on T_S
    band = np.full_like(d, h[0])
    dband = np.zeros_like(d)
    for pp, pn, dhj in zip(phi_p, phi_n, dh):
        if not dhj:
            continue
        a, da = smooth_sign(d - pp, s)
        b, db = smooth_sign(d + pn, s)
        band = band + dhj * (0.5 * (1.0 + a) + 0.5 * (1.0 - b))
        dband = dband + dhj * 0.5 * (da - db)
    return 0.5 * band * sv, 0.5 * dband * sv, 0.5 * band * dsv


def preload_torque(c: ClutchDamper, d: ArrayLike, sign=None) -> tuple[NDArray, NDArray]:
    """Pre-load part T_Pr(d) of eq. 22 and its derivative; zero without a pre-load (``sign``: as
    in :func:`elastic_torque`).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.clutch import ClutchDamper, preload_torque
    >>> c = ClutchDamper("P", stiffness=(10.0,), hysteresis=(0.0,), positive_angles=(0.3,),
    ...                  negative_angles=(-0.3,), preload_positive=2.0, preload_negative=-1.0,
    ...                  sharpness=np.inf)
    >>> torque, _ = preload_torque(c, [-0.1, 0.1])
    >>> torque.tolist()
    [-1.0, 2.0]
    """
    d = np.asarray(d, dtype=float)
    if not (c.preload_positive or c.preload_negative):
        return np.zeros_like(d), np.zeros_like(d)
    th, dth = (sign or _switch_signs(d, c.sharpness))(0.0)
    t = 0.5 * c.preload_positive * (th + 1.0) + 0.5 * c.preload_negative * (1.0 - th)
    return t, 0.5 * (c.preload_positive - c.preload_negative) * dth


def clutch_torque(c: ClutchDamper, d1: ArrayLike, d1dot: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Clutch damper torque T_C(d1, d1dot) and its exact partial derivatives.

    Vectorised over samples: ``d1`` and ``d1dot`` broadcast against each other.

    Parameters
    ----------
    c : ClutchDamper
        The damper description.
    d1 : array_like
        Clutch deflection theta_f - theta_h [rad].
    d1dot : array_like
        Its rate [rad/s].

    Returns
    -------
    torque : ndarray
        T_C [N m], positive when it decelerates the flywheel and drives the hub.
    dtorque_dd1 : ndarray
        dT_C/dd1 [N m/rad].
    dtorque_dd1dot : ndarray
        dT_C/dd1dot [N m s/rad].

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> c = load_vehicle().clutches["A"]
    >>> t, k, _ = clutch_torque(c, 0.336, 1.0)
    >>> round(float(k), 1)
    1838.0
    """
    d = np.asarray(d1, dtype=float) - c.preload_angle
    d, ddot = np.broadcast_arrays(d, np.asarray(d1dot, dtype=float))
    sign = _switch_signs(d, c.sharpness)
    ts, dts = elastic_torque(c, d, sign)
    th, dth_dd, dth_dv = hysteresis_torque(c, d, ddot, sign)
    tp, dtp = preload_torque(c, d, sign)
    return ts + th + tp, dts + dth_dd + dtp, dth_dv


def _scalar_sign(x: float, sharpness: float) -> tuple[float, float]:
    """:func:`~hbtool.model.smooth.smooth_sign` on one float (same formula, no arrays)."""
    if sharpness == math.inf:
        return float((x > 0) - (x < 0)), 0.0
    u = sharpness * x
    e = math.exp(-2.0 * abs(u))
    inv = 1.0 / (1.0 + e)
    return math.copysign((1.0 - e) * inv, u), sharpness * 4.0 * e * inv * inv


class ScalarClutchLaw:
    """:func:`clutch_torque` of one damper on one (d1, d1dot) pair of floats.

    An ODE right-hand side evaluates the law at one state per call; there the array version
    spends nearly all its time creating arrays (measured on A-coast at 1000 r/min: 165 of the
    right-hand side's 230 us). This evaluates the same terms in the same order with floats,
    the switch angles and increments taken out of the damper once.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.model.clutch import ClutchDamper, ScalarClutchLaw, clutch_torque
    >>> c = ClutchDamper("X", stiffness=(10.0, 100.0), hysteresis=(1.0, 4.0),
    ...                  positive_angles=(0.1, 0.3), negative_angles=(-0.1, -0.3))
    >>> law = ScalarClutchLaw(c)
    >>> np.allclose(law(0.2, 1.0), [float(x) for x in clutch_torque(c, 0.2, 1.0)], rtol=1e-14)
    True
    """

    def __init__(self, c: ClutchDamper) -> None:
        self.s = float(c.sharpness)
        self.offset = float(c.preload_angle)
        phi_p, phi_n, dk_p, dk_n = c._switches()
        self.k0 = float(c.stiffness[0])
        self.elastic = [(float(a), float(b), float(kp), float(kn)) for a, b, kp, kn in zip(phi_p, phi_n, dk_p, dk_n)]
        h = [float(x) for x in c.hysteresis]
        self.h0, self.h_last = h[0], h[-1]
        self.paper = c.hysteresis_law == "paper"
        pa = [float(x) for x in c.positive_angles[:-1]]
        na = [-float(x) for x in c.negative_angles[:-1]]
        self.friction = [(pp, pn, h[j + 1] - h[j]) for j, (pp, pn) in enumerate(zip(pa, na)) if h[j + 1] - h[j]]
        self.tp, self.tn = float(c.preload_positive), float(c.preload_negative)

    def __call__(self, d1: float, d1dot: float) -> tuple[float, float, float]:
        s = self.s
        d = float(d1) - self.offset
        memo: dict[float, tuple[float, float]] = {}

        def sign(angle: float) -> tuple[float, float]:
            if angle not in memo:
                memo[angle] = _scalar_sign(d - angle, s)
            return memo[angle]

        t = self.k0 * d
        dt = self.k0
        for pp, pn, kp, kn in self.elastic:
            if kp:
                u = d - pp
                th, dth = sign(pp)
                t = t + 0.5 * kp * u * (th + 1.0)
                dt = dt + 0.5 * kp * ((th + 1.0) + u * dth)
            if kn:
                u = d + pn
                th, dth = sign(-pn)
                t = t - 0.5 * kn * u * (th - 1.0)
                dt = dt - 0.5 * kn * ((th - 1.0) + u * dth)
        sv, dsv = _scalar_sign(float(d1dot), s)
        if self.paper:
            th_ = 0.5 * self.h_last * sv
            dh_dv = 0.5 * self.h_last * dsv
            dh_dd = 0.0
            for pp, pn, dhj in self.friction:
                a, da = sign(pp)
                b, db = sign(-pn)
                q = 0.25 * dhj
                th_ = th_ + q * (a * (1.0 + sv) + b * (1.0 - sv))
                dh_dd = dh_dd + q * (da * (1.0 + sv) + db * (1.0 - sv))
                dh_dv = dh_dv + q * (a - b) * dsv
        else:
            band, dband = self.h0, 0.0
            for pp, pn, dhj in self.friction:
                a, da = _scalar_sign(d - pp, s)
                b, db = _scalar_sign(d + pn, s)
                band = band + dhj * (0.5 * (1.0 + a) + 0.5 * (1.0 - b))
                dband = dband + dhj * 0.5 * (da - db)
            th_, dh_dd, dh_dv = 0.5 * band * sv, 0.5 * dband * sv, 0.5 * band * dsv
        tpr = dtpr = 0.0
        if self.tp or self.tn:
            th, dth = sign(0.0)
            tpr = 0.5 * self.tp * (th + 1.0) + 0.5 * self.tn * (1.0 - th)
            dtpr = 0.5 * (self.tp - self.tn) * dth
        return t + th_ + tpr, dt + dh_dd + dtpr, dh_dv
