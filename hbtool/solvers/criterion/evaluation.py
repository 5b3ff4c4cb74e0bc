"""Numerical evaluation of the 5DOF criterion over parameter grids, and its boundaries.

Generic in the criterion's parameters: the inputs are the named 6DOF parameters (any source);
:mod:`hbtool.driveline.criterion` builds them from a driveline case.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from hbtool.exceptions import ModelError
from hbtool.solvers.criterion.derivation import SIX_DOF_PARAMETERS
from hbtool.solvers.criterion.functions import CriterionFunctions, criterion_functions

#: The parameters a study can vary: name -> (long name, units).
STUDY_PARAMETERS: Mapping[str, tuple[str, str]] = MappingProxyType(
    {
        "rpm": ("engine speed", "r/min"),
        "clutch_stiffness": ("effective clutch stiffness k_C", "N m/rad"),
        "drag_ratio": ("unloaded-gear drag torque / T_Du", "1"),
        "unloaded_inertia_ratio": ("unloaded-gear inertia / I_ou", "1"),
        "flywheel_inertia_ratio": ("flywheel inertia / I_f", "1"),
    }
)


@dataclass(frozen=True)
class CriterionOptions:
    """Options of the linear criterion (defaults: the paper's).

    Parameters
    ----------
    harmonics : int
        Number of engine firing harmonics used (the paper: 1). With more than one the
        extremes of d53(t) are sampled over one firing period.
    damping_ratio : float
        Modal damping ratio on every mode of the 5DOF relative model (the paper: 0, undamped).
    samples : int
        Time samples per firing period for the extremes when ``harmonics > 1``.

    Examples
    --------
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.criterion.evaluation import CriterionOptions
    >>> CriterionOptions()
    CriterionOptions(harmonics=1, damping_ratio=0.0, samples=512)
    >>> try:
    ...     CriterionOptions(damping_ratio=1.5)
    ... except ModelError as exc:
    ...     print(exc)
    criterion damping ratio must be in [0, 1), got 1.5
    """

    harmonics: int = 1
    damping_ratio: float = 0.0
    samples: int = 512

    def __post_init__(self) -> None:
        if not isinstance(self.harmonics, (int, np.integer)) or self.harmonics < 1:
            raise ModelError(f"criterion harmonics must be an integer >= 1, got {self.harmonics!r}")
        if not (math.isfinite(self.damping_ratio) and 0.0 <= self.damping_ratio < 1.0):
            raise ModelError(f"criterion damping ratio must be in [0, 1), got {self.damping_ratio!r}")
        if not isinstance(self.samples, (int, np.integer)) or self.samples < 8:
            raise ModelError(f"criterion samples must be an integer >= 8, got {self.samples!r}")


@dataclass(frozen=True, eq=False)
class CriterionInputs:
    """Numerical inputs of the 5DOF criterion.

    Parameters
    ----------
    values : mapping of str to array_like
        The 6DOF parameters (:data:`SIX_DOF_PARAMETERS`, units :data:`PARAMETER_UNITS`); arrays
        broadcast against each other and against ``firing_omega``.
    firing_omega : array_like
        Firing angular frequency w_p [rad/s].
    torque_harmonics : ndarray of complex, shape (H,)
        T~_i = T_pi exp(i phi_pi) [N m] of the harmonics used.
    half_backlash : float
        b/2 [m] of the unloaded pair.
    clutch_stiffness_source : str
        How ``values["k_C"]`` was chosen (stated in every output).
    firing_order : float
        Firings per engine revolution (w_p = 2 pi order rpm / 60); 2 for a 4-cylinder 4-stroke.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_inputs
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> inputs.shape(), inputs.half_backlash, inputs.firing_order, inputs.torque_harmonics.shape
    ((), 5e-05, 2.0, (5,))
    >>> grid = inputs.updated(k_C=[500.0, 1000.0, 2000.0])      # a grid of clutch stiffnesses
    >>> grid.shape(), len(grid.args())
    ((3,), 19)
    """

    values: Mapping[str, ArrayLike]
    firing_omega: ArrayLike
    torque_harmonics: NDArray[np.complex128]
    half_backlash: float
    clutch_stiffness_source: str = "given"
    firing_order: float = 2.0

    def __post_init__(self) -> None:
        missing = [n for n in SIX_DOF_PARAMETERS if n not in self.values]
        if missing:
            raise ModelError(f"criterion inputs miss {', '.join(missing)}")
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))
        object.__setattr__(self, "torque_harmonics", np.atleast_1d(np.asarray(self.torque_harmonics, complex)))

    def shape(self) -> tuple[int, ...]:
        """The broadcast shape of all array inputs."""
        return np.broadcast_shapes(*(np.shape(self.values[n]) for n in SIX_DOF_PARAMETERS), np.shape(self.firing_omega))

    def args(self) -> list[NDArray[np.float64]]:
        """The 6DOF parameters as float arrays in :data:`SIX_DOF_PARAMETERS` order."""
        return [np.asarray(self.values[n], dtype=float) for n in SIX_DOF_PARAMETERS]

    def updated(self, **values: ArrayLike) -> CriterionInputs:
        """A copy with some 6DOF parameters replaced."""
        unknown = set(values) - set(SIX_DOF_PARAMETERS)
        if unknown:
            raise ModelError(f"unknown criterion parameter(s) {', '.join(sorted(unknown))}")
        return replace(self, values={**self.values, **values})


@dataclass(frozen=True, eq=False)
class CriterionResult:
    """The criterion evaluated over a parameter grid (all arrays of the inputs' shape S).

    Attributes
    ----------
    d_mean : ndarray, shape S + (4,)
        d_M5 = (d51, d52, d53, d54) [rad, rad, m, rad], measured from the contact position.
    d_alt : ndarray of complex, shape S + (H, 4)
        d~_P5 of each harmonic used (complex amplitudes, same units as ``d_mean``).
    d53_mean : ndarray
        d_M53t = b/2 + (d_M5)_3 [m], the mean unloaded-mesh deflection from the backlash centre.
    d53_max, d53_min : ndarray
        |d53|max and |d53|min [m] (eqs. 51-52).
    half_backlash : float
        b/2 [m].
    clutch_torque_mean : ndarray
        Mean clutch torque [N m].

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_inputs
    >>> from hbtool.solvers.criterion.evaluation import evaluate_criterion
    >>> res = evaluate_criterion(criterion_inputs(load_vehicle().case("A", "wot", 1800.0)))
    >>> res.d_mean.shape, res.d_alt.shape, res.half_backlash
    ((4,), (1, 4), 5e-05)
    >>> round(float(res.margin) * 1e6, 3), bool(res.rattle)                # margin in um
    (-4.81, True)
    """

    d_mean: NDArray[np.float64]
    d_alt: NDArray[np.complex128]
    d53_mean: NDArray[np.float64]
    d53_max: NDArray[np.float64]
    d53_min: NDArray[np.float64]
    half_backlash: float
    clutch_torque_mean: NDArray[np.float64]

    @property
    def margin(self) -> NDArray[np.float64]:
        """|d53|min - b/2 [m]: > 0 means no impact is predicted, <= 0 rattle."""
        return self.d53_min - self.half_backlash

    @property
    def rattle(self) -> NDArray[np.bool_]:
        """True where the criterion predicts impacts on the unloaded pair."""
        return self.margin <= 0.0


def _stack(values: Sequence[Any], shape: tuple[int, ...], dtype=float) -> NDArray:
    """Entries returned by a lambdified function -> one array of shape ``shape + (n,)``."""
    out = np.empty(shape + (len(values),), dtype=dtype)
    for i, v in enumerate(values):
        out[..., i] = v
    return out


def _modal_response(
    fn: CriterionFunctions, args: list, omega: NDArray, shape: tuple[int, ...], zeta: float
) -> NDArray[np.complex128]:
    """Damped unit-torque response (K5* + i w C5* - w^2 I)^-1 t_force with modal C5*.

    K5* = G D with G = P5 M5^-1 P5^T symmetric and D = diag(element stiffness), so
    S = D^1/2 G D^1/2 is symmetric with the same eigenvalues; C5* = D^-1/2 Q diag(2 zeta w_r) Q^T D^1/2.
    """
    k = _stack(fn.k_star(*args), shape).reshape(shape + (4, 4))
    dk = _stack(fn.element_stiffness(*args), shape)
    b = _stack(fn.t_force(*args), shape)
    r = np.sqrt(dk)
    sym = k * r[..., :, None] / r[..., None, :]
    lam, qm = np.linalg.eigh(0.5 * (sym + np.swapaxes(sym, -1, -2)))
    wr = np.sqrt(np.clip(lam, 0.0, None))
    w = omega[..., None]
    h = 1.0 / (lam - w**2 + 2j * zeta * wr * w)
    y = np.einsum("...ji,...j->...i", qm, r * b)
    return np.einsum("...ij,...j->...i", qm, h * y) / r


def evaluate_criterion(inputs: CriterionInputs, options: CriterionOptions = CriterionOptions()) -> CriterionResult:
    """Evaluate the 5DOF criterion over the (broadcast) grid of ``inputs``.

    Parameters
    ----------
    inputs : CriterionInputs
    options : CriterionOptions

    Returns
    -------
    CriterionResult

    Raises
    ------
    ModelError
        If more harmonics are requested than the torque series has.

    Notes
    -----
    Undamped (the default), the unit-torque response is the generated rational function
    adj(K5* - w^2 I) b / det(K5* - w^2 I), evaluated at each harmonic i w_p. With damping the
    modal response of the same generated K5* is used.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_inputs
    >>> from hbtool.solvers.criterion.evaluation import evaluate_criterion, with_parameter
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> res = evaluate_criterion(with_parameter(inputs, "rpm", [1000.0, 1800.0, 3000.0]))
    >>> res.rattle.tolist(), res.d53_min.shape
    ([True, True, False], (3,))
    >>> bool(res.d53_max[1] - res.d53_mean[1] == res.d53_mean[1] - res.d53_min[1])   # one harmonic: symmetric
    True
    """
    fn = criterion_functions()
    nh = options.harmonics
    if nh > inputs.torque_harmonics.size:
        raise ModelError(f"{nh} harmonics requested but the torque series has {inputs.torque_harmonics.size}")
    shape = inputs.shape()
    args = inputs.args()
    d_mean = _stack(fn.d_mean(*args), shape)
    omega = np.broadcast_to(np.asarray(inputs.firing_omega, float), shape)
    d_alt = np.empty(shape + (nh, 4), dtype=complex)
    for i in range(nh):
        wi = (i + 1) * omega
        if options.damping_ratio > 0.0:
            unit = _modal_response(fn, args, wi, shape, options.damping_ratio)
        else:
            num = _stack(fn.d_alt_numerator(*args, wi), shape)
            unit = num / np.asarray(fn.d_alt_denominator(*args, wi))[..., None]
        d_alt[..., i, :] = unit * inputs.torque_harmonics[i]
    hb = float(inputs.half_backlash)
    d53_mean = hb + d_mean[..., 2]
    c = d_alt[..., :, 2]
    if nh == 1:
        hi = np.abs(c[..., 0])
        lo = -hi
    else:
        hi, lo = _extremes(c, options.samples)
    ct = np.broadcast_to(np.asarray(fn.clutch_torque_mean(*args), float), shape)
    return CriterionResult(d_mean, d_alt, d53_mean, d53_mean + hi, d53_mean + lo, hb, ct)


def _extremes(c: NDArray[np.complex128], samples: int) -> tuple[NDArray, NDArray]:
    """Max and min over one period of Re sum_k c_k exp(i k theta), sampled; c has shape S + (H,)."""
    theta = 2.0 * np.pi * np.arange(samples) / samples
    e = np.exp(1j * np.outer(np.arange(1, c.shape[-1] + 1), theta))
    flat = c.reshape(-1, c.shape[-1])
    hi = np.empty(flat.shape[0])
    lo = np.empty(flat.shape[0])
    # blocks keep the (points x samples) work array near 16 MB
    step = max(1, 2_000_000 // samples)
    for j in range(0, flat.shape[0], step):
        x = (flat[j : j + step] @ e).real
        hi[j : j + step] = x.max(axis=1)
        lo[j : j + step] = x.min(axis=1)
    return hi.reshape(c.shape[:-1]), lo.reshape(c.shape[:-1])


def check_parameter(parameter: str, values: ArrayLike) -> NDArray[np.float64]:
    """Validate study parameter values (name known; finite; > 0, or >= 0 for the drag multiple).

    Parameters
    ----------
    parameter : str
        Should be a key of :data:`STUDY_PARAMETERS`.
    values : array_like
        Values in the parameter's units.

    Returns
    -------
    ndarray
        The values as floats.

    Raises
    ------
    ModelError
        With a message naming the parameter and the offending value.

    Examples
    --------
    >>> from hbtool.exceptions import ModelError
    >>> from hbtool.solvers.criterion.evaluation import check_parameter
    >>> check_parameter("drag_ratio", [0.0, 2.0]).tolist()
    [0.0, 2.0]
    >>> try:
    ...     check_parameter("rpm", [-100.0])
    ... except ModelError as exc:
    ...     print(exc)
    rpm value must be > 0, got -100.0
    """
    if parameter not in STUDY_PARAMETERS:
        raise ModelError(f"unknown criterion parameter {parameter!r}; use one of {', '.join(STUDY_PARAMETERS)}")
    x = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ModelError(f"{parameter} values must be finite")
    if parameter == "drag_ratio":
        if np.any(x < 0):
            raise ModelError(f"drag_ratio is a multiple of T_Du and must be >= 0, got {float(x.min())!r}")
    elif np.any(x <= 0):
        what = "multiple" if parameter.endswith("_ratio") else "value"
        raise ModelError(f"{parameter} {what} must be > 0, got {float(x.min())!r}")
    return x


def with_parameter(inputs: CriterionInputs, parameter: str, values: ArrayLike) -> CriterionInputs:
    """``inputs`` with one study parameter set to ``values`` (an array: a grid).

    Parameters
    ----------
    inputs : CriterionInputs
        The base case; multiples apply to its values.
    parameter : str
        A key of :data:`STUDY_PARAMETERS`.
    values : array_like
        r/min, N m/rad, or multiples.

    Returns
    -------
    CriterionInputs

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.driveline.criterion import criterion_inputs
    >>> from hbtool.solvers.criterion.evaluation import with_parameter
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> np.round(with_parameter(inputs, "rpm", [900.0, 1800.0]).firing_omega, 4).tolist()   # 2 firings / rev
    [188.4956, 376.9911]
    >>> doubled = with_parameter(inputs, "unloaded_inertia_ratio", 2.0)
    >>> float(doubled.values["I_ou"]) / inputs.values["I_ou"]
    2.0
    """
    x = check_parameter(parameter, values)
    base = inputs.values
    if parameter == "rpm":
        return replace(inputs, firing_omega=2.0 * np.pi * inputs.firing_order * x / 60.0)
    if parameter == "clutch_stiffness":
        return inputs.updated(k_C=x)
    if parameter == "drag_ratio":
        return inputs.updated(T_Du=x * np.asarray(base["T_Du"]))
    if parameter == "unloaded_inertia_ratio":
        return inputs.updated(I_ou=x * np.asarray(base["I_ou"]))
    return inputs.updated(I_f=x * np.asarray(base["I_f"]))


def _sign_changes(y: NDArray) -> NDArray[np.intp]:
    """Indices i with y[i] and y[i+1] finite and of opposite (strict) sign, or y[i] == 0."""
    y = np.asarray(y, float)
    a, b = y[:-1], y[1:]
    ok = np.isfinite(a) & np.isfinite(b)
    return np.flatnonzero(ok & ((a == 0) | (np.sign(a) * np.sign(b) < 0)))


def find_roots(
    func: Callable[[float], float], grid: ArrayLike, values: ArrayLike | None = None, xtol: float = 1e-12
) -> list[float]:
    """Roots of a scalar function: bracket sign changes on a grid, refine with brentq.

    Parameters
    ----------
    func : callable
        Scalar function of the parameter.
    grid : array_like
        Ascending parameter grid.
    values : array_like, optional
        ``func`` on the grid (computed if not given, e.g. from a vectorised evaluation).
    xtol : float
        Relative tolerance on the root (times the bracket's scale).

    Returns
    -------
    list of float
        Ascending roots; roots between two grid points of equal sign are not found.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.criterion.evaluation import find_roots
    >>> roots = find_roots(np.cos, np.linspace(0.0, 6.0, 7))
    >>> np.round(roots, 10).tolist(), np.round([np.pi / 2, 3 * np.pi / 2], 10).tolist()
    ([1.5707963268, 4.7123889804], [1.5707963268, 4.7123889804])
    """
    x = np.asarray(grid, float)
    y = np.array([func(v) for v in x]) if values is None else np.asarray(values, float)
    roots = []
    for i in _sign_changes(y):
        if y[i] == 0:
            roots.append(float(x[i]))
            continue
        fa, fb = func(x[i]), func(x[i + 1])
        if fa == 0 or fb == 0:
            roots.append(float(x[i] if fa == 0 else x[i + 1]))
            continue
        if np.sign(fa) == np.sign(fb):
            # the grid values and a scalar re-evaluation differ in the last bits: a root that
            # close to a grid point is that grid point
            roots.append(float(x[i] if abs(fa) < abs(fb) else x[i + 1]))
            continue
        scale = max(abs(x[i]), abs(x[i + 1]))
        roots.append(float(brentq(func, x[i], x[i + 1], xtol=xtol * scale, rtol=4 * np.finfo(float).eps)))
    if y.size and y[-1] == 0:
        roots.append(float(x[-1]))
    return sorted(set(roots))


def margin_function(
    inputs: CriterionInputs, parameter: str, options: CriterionOptions
) -> Callable[[ArrayLike], NDArray]:
    def margin(v: ArrayLike) -> NDArray:
        return evaluate_criterion(with_parameter(inputs, parameter, v), options).margin

    return margin


def _critical_points(inputs: CriterionInputs, parameter: str, grid: NDArray, options: CriterionOptions) -> list[float]:
    """Resonances (det changes sign) and antiresonances of d~_P53 (numerator changes sign).

    The undamped margin is -inf at a resonance and jumps to d_M53 at an antiresonance; both
    can hide a rattle band or a no-rattle window between two grid points, so these parameter
    values are added to the grid before bracketing.
    """
    fn = criterion_functions()
    pts: list[float] = []
    for k in range(1, options.harmonics + 1):

        def parts(v: ArrayLike, k=k):
            inp = with_parameter(inputs, parameter, v)
            args = inp.args()
            w = k * np.broadcast_to(np.asarray(inp.firing_omega, float), inp.shape())
            num = np.broadcast_to(np.asarray(fn.d_alt_numerator(*args, w)[2], float), inp.shape())
            den = np.broadcast_to(np.asarray(fn.d_alt_denominator(*args, w), float), inp.shape())
            return num, den

        num, den = parts(grid)
        for which, y in ((1, den), (0, num)):

            def f(v: float, which=which) -> float:
                return float(parts(np.asarray(v))[which])

            pts += find_roots(f, grid, y)
    return pts


def criterion_boundaries(
    inputs: CriterionInputs, parameter: str, grid: ArrayLike, options: CriterionOptions = CriterionOptions()
) -> tuple[list[float], NDArray[np.float64]]:
    """Rattle / no-rattle boundaries over a parameter range (zeros of the margin).

    Parameters
    ----------
    inputs, parameter
        As for :func:`with_parameter`.
    grid : array_like
        Ascending parameter grid spanning the range.
    options : CriterionOptions

    Returns
    -------
    boundaries : list of float
        Parameter values where |d53|min = b/2, ascending.
    margin : ndarray
        The margin [m] on ``grid``.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.solvers.criterion.evaluation import criterion_boundaries
    >>> from hbtool.driveline.criterion import criterion_inputs
    >>> inputs = criterion_inputs(load_vehicle().case("A", "wot", 1800.0))
    >>> bounds, margin = criterion_boundaries(inputs, "rpm", np.linspace(600.0, 6000.0, 101))
    >>> [round(b, 1) for b in bounds], margin.shape
    ([962.6, 2400.8], (101,))
    """
    x = np.asarray(grid, float)
    margin_fn = margin_function(inputs, parameter, options)
    m = margin_fn(x)
    crit = [p for p in _critical_points(inputs, parameter, x, options) if x[0] < p < x[-1]]
    if not crit:
        return find_roots(lambda v: float(margin_fn(v)), x, m), m
    # a resonance is approached from both sides (margin -> -inf there); an antiresonance is a point
    eps = 1e-9 * (x[-1] - x[0])
    extra = []
    for p in crit:
        extra += [p - eps, p + eps, p]
    xa = np.unique(np.concatenate([x, np.clip(extra, x[0], x[-1])]))
    ma = margin_fn(xa)
    return find_roots(lambda v: float(margin_fn(v)), xa, ma), m


def rattle_regions(
    lo: float, hi: float, boundaries: Sequence[float], is_rattle: Callable[[float], bool]
) -> tuple[list[dict], list[dict]]:
    """Split [lo, hi] at the boundaries and classify each interval at its midpoint.

    Parameters
    ----------
    lo, hi : float
        The range.
    boundaries : sequence of float
        Ascending boundary values (those outside (lo, hi) are ignored).
    is_rattle : callable
        Parameter value -> whether the criterion predicts rattle there.

    Returns
    -------
    rattle, no_rattle : list of dict
        ``[{"from": a, "to": b}, ...]``; adjacent intervals of the same kind are merged.

    Examples
    --------
    >>> from hbtool.solvers.criterion.evaluation import rattle_regions
    >>> rattle, quiet = rattle_regions(0.0, 10.0, [3.0, 7.0, 12.0], lambda v: 3.0 < v < 7.0)
    >>> rattle, quiet
    ([{'from': 3.0, 'to': 7.0}], [{'from': 0.0, 'to': 3.0}, {'from': 7.0, 'to': 10.0}])
    """
    edges = [lo, *[b for b in boundaries if lo < b < hi], hi]
    rattle: list[dict] = []
    quiet: list[dict] = []
    last = None
    for a, b in zip(edges[:-1], edges[1:]):
        kind = bool(is_rattle(0.5 * (a + b)))
        target = rattle if kind else quiet
        if last is kind and target:
            target[-1]["to"] = float(b)
        else:
            target.append({"from": float(a), "to": float(b)})
        last = kind
    return rattle, quiet
